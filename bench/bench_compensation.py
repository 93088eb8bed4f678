"""Hardware in the loop, simulated: does the compensated table make the bike ride like its reference?

For each compensable effect of the vocabulary (alone, and two pairs), and for delay and tyre
slip (which no map inverts), a simulated bike with the effect concealed is recorded through the
bridge with the plain table (impulses at 2-5 m/s with matching off and on, sines at 4 m/s),
diagnosed, compensated, pushed and recorded again (:mod:`hil_compensation`). Prints per case and
speed the measured weave eigenvalue's relative error against reference + SIL with the plain and
with the compensated table, and whether the target holds (within 5 % at every speed, or the
error down by at least 80 %, whichever is looser). Not timed.

Run: ``.venv/bin/python bench/bench_compensation.py [--quick] [--loop-hz HZ] [CASE ...]`` (a few minutes per case;
``--quick``: three sine frequencies instead of five).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import hil_compensation as hil  # noqa: E402

#: name -> the simulated bike's --effects
CASES: dict[str, str] = {
    "viscous friction": "steer_viscous_friction=0.35",
    "Coulomb friction": "steer_coulomb_friction=0.2",
    "motor torque gain": "motor_torque_gain=0.85",
    "fork encoder scale": "fork_encoder_scale=0.82",
    "lean-rate gyro scale": "lean_rate_gyro_scale=1.15",
    "speed sensor": "speed_sensor_calibration.slope=1.066,speed_sensor_calibration.offset=-0.128",
    "parameter error IBxx": "parameter_error.IBxx=2.0",
    "pair: encoder + speed sensor": "fork_encoder_scale=0.82,speed_sensor_calibration.slope=1.066,speed_sensor_calibration.offset=-0.128",
    "pair: motor + viscous": "motor_torque_gain=0.85,steer_viscous_friction=0.3",
    "control delay": "control_delay=0.012",
    "tyre slip": "tire_lateral_slip.relaxation_length=0.05,tire_lateral_slip.cornering_stiffness=14",
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("cases", nargs="*", help=f"case names (default all): {', '.join(CASES)}")
    parser.add_argument("--quick", action="store_true", help="sines at 1, 2, 3 Hz only")
    parser.add_argument("--loop-hz", type=float, default=hil.LOOP_HZ,
                        help=f"the simulated bike's loop rate on the wall clock (default {hil.LOOP_HZ:g}; lower on a busy machine)")
    args = parser.parse_args(argv)
    names = args.cases or list(CASES)
    freqs = (1.0, 2.0, 3.0) if args.quick else hil.SINE_FREQUENCIES
    print("weave error |lambda - lambda_ref| / |lambda_ref| vs reference + SIL; raw: the recordings' 1 s weave fits; "
          "like for like: those fits less the estimator's own bias (as the diagnosis compares them)")
    print(f"{'case':32s} {'diagnosed':60s} {'speed':>5s} {'raw plain':>9s} {'raw comp':>9s} {'plain':>7s} {'comp':>7s}  ok")
    failures = 0
    for name in names:
        with tempfile.TemporaryDirectory() as tmp:
            try:
                r = hil.run_case(CASES[name], Path(tmp), sine_frequencies=freqs, loop_hz=args.loop_hz)
            except Exception as exc:  # one failing case must not hide the others
                print(f"{name:32s} FAILED: {type(exc).__name__}: {exc}", flush=True)
                failures += 1
                continue
        raw_plain, raw_comp = r.error("plain"), r.error("compensated")
        plain, comp = r.error("plain_debiased"), r.error("compensated_debiased")
        ok = r.passes()
        failures += not ok
        for i, v in enumerate(r.speeds):
            label = (name, r.diagnosed[:60]) if i == 0 else ("", "")
            hit = comp[v] <= max(0.05, 0.2 * plain[v])
            print(f"{label[0]:32s} {label[1]:60s} {v:5.1f} {100 * raw_plain[v]:8.1f}% {100 * raw_comp[v]:8.1f}% "
                  f"{100 * plain[v]:6.1f}% {100 * comp[v]:6.1f}%  {'yes' if hit else 'NO'}")
        print(f"{'':32s} compensation {r.compensation}; safety {'passed' if r.safety_passed else 'REFUSED'}; "
              f"pushed {r.pushed}; {r.seconds:.0f} s", flush=True)
        for note in r.notes:
            print(f"{'':32s} remains: {note}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
