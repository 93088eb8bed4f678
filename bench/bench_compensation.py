"""Hardware in the loop, simulated: does the compensated table make the bike ride like its reference?

For each compensable effect of the vocabulary (alone, and two pairs), and for delay and tyre
slip (which no map inverts), a simulated bike with the effect concealed is recorded through the
bridge with the plain table (impulses at 2-5 m/s with matching off and on, sines at 4 m/s),
diagnosed, compensated, pushed and recorded again (:mod:`hil_compensation`). Prints per case and
speed the measured weave eigenvalue's relative error against reference + SIL with the plain and
with the compensated table, and whether the target holds (within 5 % at every speed, or the
error down by at least 80 %, whichever is looser). The measured weave is the mean of the
accepted one-second weave fits at that speed; after the diagnosis the plain table is recorded
again with ``--pushes`` pushes a speed (:data:`hil_compensation.MEASURE_SPACING` apart), as is the
compensated one, and per speed the line gives
how many fits were accepted of the windows fitted, their standard deviation and the standard
error of their mean (relative to the reference), so a miss by less than about two standard errors
is the fits' scatter rather than the table. Not timed.

Run: ``.venv/bin/python bench/bench_compensation.py [--quick] [--pushes N] [--diagnosis-pushes N] [--loop-hz HZ] [CASE ...]``
(a few minutes per case; ``--quick``: three sine frequencies instead of five; ``--pushes 0``: measure the
plain table on the diagnosed recordings and the compensated one with as many pushes, as the slow test does).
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
#: pushes per speed of the measured recordings by default: about as many accepted fits per speed
PUSHES = 6


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("cases", nargs="*", help=f"case names (default all): {', '.join(CASES)}")
    parser.add_argument("--quick", action="store_true", help="sines at 1, 2, 3 Hz only")
    parser.add_argument("--pushes", type=int, default=PUSHES,
                        help=f"pushes per speed of the measured recordings, plain and compensated (default {PUSHES}; "
                             f"0: the plain table measured on the diagnosed recordings)")
    parser.add_argument("--diagnosis-pushes", type=int, default=None,
                        help=f"pushes per impulse trial of the recordings diagnosed, {hil.MEASURE_SPACING:g} s apart "
                             f"(default {hil.PUSHES}, {hil.PUSH_SPACING:g} s apart, as the diagnosis was developed on)")
    parser.add_argument("--loop-hz", type=float, default=hil.LOOP_HZ,
                        help=f"the simulated bike's loop rate on the wall clock (default {hil.LOOP_HZ:g}; lower on a busy machine)")
    args = parser.parse_args(argv)
    names = args.cases or list(CASES)
    freqs = (1.0, 2.0, 3.0) if args.quick else hil.SINE_FREQUENCIES
    print("weave error |lambda - lambda_ref| / |lambda_ref| vs reference + SIL; raw: the mean of the recordings' accepted 1 s "
          "weave fits; like for like: those fits less the estimator's own bias (as the diagnosis compares them), judged; "
          "fits: accepted/fitted windows, sd: their standard deviation, se: the standard error of their mean (like for like, "
          "% of |lambda_ref|)")
    print(f"{'case':32s} {'diagnosed':60s} {'speed':>5s} {'raw plain':>9s} {'raw comp':>9s} {'plain':>7s} {'comp':>7s}  ok  "
          f"{'plain fits':>10s} {'sd':>5s} {'se':>5s}  {'comp fits':>9s} {'sd':>5s} {'se':>5s}")
    failures = 0
    for name in names:
        with tempfile.TemporaryDirectory() as tmp:
            try:
                r = hil.run_case(CASES[name], Path(tmp), sine_frequencies=freqs, loop_hz=args.loop_hz,
                                 pushes=args.diagnosis_pushes, measure_pushes=args.pushes or None)
            except Exception as exc:  # one failing case must not hide the others
                print(f"{name:32s} FAILED: {type(exc).__name__}: {exc}", flush=True)
                failures += 1
                continue
        raw_plain, raw_comp = r.error("plain"), r.error("compensated")
        plain, comp = r.error("plain_debiased"), r.error("compensated_debiased")
        sp, sc = r.scatter("plain_debiased"), r.scatter("compensated_debiased")
        ok = r.passes()
        failures += not ok
        for i, v in enumerate(r.speeds):
            label = (name, r.diagnosed[:60]) if i == 0 else ("", "")
            bound = max(0.05, 0.2 * plain[v])
            hit = comp[v] <= bound
            verdict = "yes" if hit else ("NO (within 2 se)" if comp[v] - bound < 2 * sc[v][2] else "NO")
            (n_p, sd_p, se_p), (n_c, sd_c, se_c) = sp[v], sc[v]
            fits_p = f"{n_p}/{r.windows['plain'].get(v, 0)}"
            fits_c = f"{n_c}/{r.windows['compensated'].get(v, 0)}"
            print(f"{label[0]:32s} {label[1]:60s} {v:5.1f} {100 * raw_plain[v]:8.1f}% {100 * raw_comp[v]:8.1f}% "
                  f"{100 * plain[v]:6.1f}% {100 * comp[v]:6.1f}%  {verdict:3s} {fits_p:>10s} {100 * sd_p:5.1f} {100 * se_p:5.1f}  "
                  f"{fits_c:>9s} {100 * sd_c:5.1f} {100 * se_c:5.1f}")
        print(f"{'':32s} compensation {r.compensation}; safety {'passed' if r.safety_passed else 'REFUSED'}; "
              f"pushed {r.pushed}; {r.pushes} pushes a speed measured; {r.seconds:.0f} s", flush=True)
        for note in r.notes:
            print(f"{'':32s} remains: {note}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
