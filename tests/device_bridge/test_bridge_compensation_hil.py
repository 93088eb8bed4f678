"""Hardware in the loop, simulated and cheap: a concealed motor factor is found, compensated
through the bridge, and the bike's measured weave moves to its reference (bench/bench_compensation.py
runs every effect)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))


@pytest.mark.slow
def test_compensated_table_brings_the_weave_to_the_reference(tmp_path: Path) -> None:
    import hil_compensation as hil

    # 3 x real time (143 s of trials in about 50 s). Faster, a host starved of CPU (load 8 on 2
    # cores) reads the frames later than the bike sends them, so its pushes land late in the
    # trials: at 5 x the motor factor went unnamed under that load
    result = hil.run_case("motor_torque_gain=0.8", tmp_path, impulse_speeds=(3.0, 4.0), sine_frequencies=(1.0, 2.0), loop_hz=300.0)
    assert result.pushed and result.safety_passed
    assert result.compensation["motor_torque_gain"] == pytest.approx(0.8, abs=0.03)
    plain, comp = result.error("plain"), result.error("compensated")
    assert min(plain.values()) > 0.08  # the plain table misses the reference
    assert all(comp[v] <= max(0.05, 0.2 * plain[v]) for v in result.speeds)
    assert result.passes()
