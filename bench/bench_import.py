"""Import benchmark: RefBike's Teensy reader against pyarrow's CSV reader on the thesis logs.

Run: ``.venv/bin/python bench/bench_import.py [DATA_DIR]`` (needs the ``bench`` extra for pyarrow).
Prints wall time of each reader over all recordings (best of 3), their ratio (target <= 2x) and
the peak traced memory of one pass of each.
"""

from __future__ import annotations

import sys
import time
import tracemalloc
from pathlib import Path

from refbike.trials.teensy_log import read_teensy_log

DEFAULT = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "sbw-thesis-2024"


def _time(fn, files, repeats=3):
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        for f in files:
            fn(f)
        best = min(best, time.perf_counter() - t0)
    return best


def _peak(fn, files):
    tracemalloc.start()
    for f in files:
        fn(f)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak


def main(argv: list[str]) -> int:
    data = Path(argv[1]) if len(argv) > 1 else DEFAULT
    files = sorted(data.glob("*/*.log"))
    if not files:
        print(f"no .log files under {data}", file=sys.stderr)
        return 2
    size = sum(f.stat().st_size for f in files)
    import pyarrow.csv as pacsv

    ours = _time(read_teensy_log, files)
    theirs = _time(pacsv.read_csv, files)
    peak_ours = _peak(read_teensy_log, files)
    peak_arrow = _peak(lambda f: pacsv.read_csv(f), files)  # pyarrow allocates outside tracemalloc's view
    print(f"files: {len(files)}, {size / 1e6:.1f} MB")
    print(f"refbike read_teensy_log: {ours:.3f} s ({size / 1e6 / ours:.0f} MB/s)")
    print(f"pyarrow.csv.read_csv:    {theirs:.3f} s ({size / 1e6 / theirs:.0f} MB/s)")
    print(f"ratio refbike / pyarrow: {ours / theirs:.2f}x (target <= 2x)")
    print(f"peak traced memory per pass: refbike {peak_ours / 1e6:.1f} MB (largest file "
          f"{max(f.stat().st_size for f in files) / 1e6:.1f} MB), pyarrow {peak_arrow / 1e6:.1f} MB (Python-side only)")
    return 0 if ours / theirs <= 2.0 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
