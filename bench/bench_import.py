"""Import benchmark: RefBike's Teensy reader against pyarrow's CSV reader, and memory on a huge log.

Run: ``.venv/bin/python bench/bench_import.py [DATA_DIR] [--big-mb N]``.

1. Speed: ``read_teensy_log`` (checked, exact errors) and ``pyarrow.csv.read_csv`` (unchecked,
   types inferred) over all thesis logs, interleaved, best of 5 each; target ratio <= 1.3x.
2. Memory: a generated Teensy log of ``--big-mb`` MB (default 500; thesis rows repeated) in a
   temporary folder, checked by ``scan_recording`` (what an upload runs) in a fresh process; the
   peak resident memory it adds over the process after imports must stay under 100 MB. The same
   is printed for pyarrow's streaming reader. The file is deleted afterwards.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from refbike.trials.teensy_log import read_teensy_log

DEFAULT = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "sbw-thesis-2024"
RATIO_TARGET = 1.3
MEMORY_TARGET_MB = 100.0

# Run in a child, whose peak resident memory (VmHWM, reset after the imports through clear_refs)
# belongs to one pass only; ru_maxrss would start from the parent's.
_CHILD = r"""
import json, sys, time
import pyarrow as pa, pyarrow.csv as pacsv
from refbike.trials.reader import scan_recording
def status(key):
    with open("/proc/self/status") as fh:
        return next(int(l.split()[1]) / 1024 for l in fh if l.startswith(key + ":"))
path, which = sys.argv[1], sys.argv[2]
scan_recording(path.replace(".log", "-warm.log"))  # imports and pools warmed on a small file
for b in pacsv.open_csv(path.replace(".log", "-warm.log")):
    pass
base = status("VmRSS")
with open("/proc/self/clear_refs", "w") as fh:
    fh.write("5")  # reset VmHWM to the current resident size
t0 = time.perf_counter()
if which == "refbike":
    rows = scan_recording(path).n_rows
else:
    rows = sum(b.num_rows for b in pacsv.open_csv(path))
seconds = time.perf_counter() - t0
print(json.dumps({"rows": rows, "seconds": seconds, "base_mb": base, "peak_mb": status("VmHWM"),
                  "arrow_pool_peak_mb": pa.default_memory_pool().max_memory() / 1e6}))
"""


def _speed(files: list[Path], rounds: int = 5) -> dict[str, float]:
    import pyarrow.csv as pacsv

    readers = {"refbike": read_teensy_log, "pyarrow": pacsv.read_csv}
    best = {k: float("inf") for k in readers}
    for _ in range(rounds):  # interleaved, so both see the same machine load
        for key, fn in readers.items():
            t0 = time.perf_counter()
            for f in files:
                fn(f)
            best[key] = min(best[key], time.perf_counter() - t0)
    return best


def _big_log(files: list[Path], folder: Path, megabytes: float) -> Path:
    header, body = files[0].read_bytes().split(b"\n", 1)
    path = folder / "eigen_mm_sil6.5n2_10.8kph.log"
    (folder / "eigen_mm_sil6.5n2_10.8kph-warm.log").write_bytes(header + b"\n" + body)
    bodies = [f.read_bytes().split(b"\n", 1)[1].rstrip(b"\n") + b"\n" for f in files]  # some lack the last newline
    with open(path, "wb") as fh:
        fh.write(header + b"\n")
        written = 0
        while written < megabytes * 1e6:
            for b in bodies:
                fh.write(b)
                written += len(b)
    return path


def _child(path: Path, which: str) -> dict:
    run = subprocess.run([sys.executable, "-c", _CHILD, str(path), which], capture_output=True, text=True)
    if run.returncode:
        raise SystemExit(f"{which} pass failed: {run.stderr.strip().splitlines()[-1]}")
    return json.loads(run.stdout)


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("data", nargs="?", type=Path, default=DEFAULT)
    parser.add_argument("--big-mb", type=float, default=500.0, help="size of the generated log, MB (0 skips)")
    args = parser.parse_args(argv[1:])
    files = sorted(args.data.glob("*/*.log"))
    if not files:
        print(f"no .log files under {args.data}", file=sys.stderr)
        return 2
    size = sum(f.stat().st_size for f in files)
    best = _speed(files)
    ratio = best["refbike"] / best["pyarrow"]
    print(f"files: {len(files)}, {size / 1e6:.1f} MB")
    print(f"refbike read_teensy_log: {best['refbike']:.3f} s ({size / 1e6 / best['refbike']:.0f} MB/s)")
    print(f"pyarrow.csv.read_csv:    {best['pyarrow']:.3f} s ({size / 1e6 / best['pyarrow']:.0f} MB/s)")
    print(f"ratio refbike / pyarrow: {ratio:.2f}x (target <= {RATIO_TARGET}x)")
    ok = ratio <= RATIO_TARGET
    if args.big_mb > 0:
        with tempfile.TemporaryDirectory(prefix="refbike-bench-import-") as tmp:
            path = _big_log(files, Path(tmp), args.big_mb)
            print(f"generated log: {path.stat().st_size / 1e6:.0f} MB")
            for which in ("refbike", "pyarrow"):
                r = _child(path, which)
                grown = r["peak_mb"] - r["base_mb"]
                label = "refbike scan_recording" if which == "refbike" else "pyarrow open_csv (batches)"
                print(f"{label:27s}: {r['rows']} rows, {r['seconds']:.1f} s, peak RSS {r['peak_mb']:.0f} MB "
                      f"(+{grown:.0f} MB over {r['base_mb']:.0f} MB after imports; arrow pool peak "
                      f"{r['arrow_pool_peak_mb']:.0f} MB)")
                if which == "refbike":
                    ok = ok and grown < MEMORY_TARGET_MB
                    print(f"memory added by the scan: {grown:.0f} MB (target < {MEMORY_TARGET_MB:.0f} MB)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv))
