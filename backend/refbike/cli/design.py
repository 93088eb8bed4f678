"""``refbike design PARAMS --change ... --dependent ... --solve-at ...``: a matchable reference."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from refbike.cli import _args
from refbike.dynamics.feasibility import DEFAULT_PLANAR_TOLERANCE, check_feasibility, nearest_feasible
from refbike.dynamics.matching import RESIDUAL_SPEEDS, SPEED_CONDITIONS, solve_reference


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("design", help="solve the dependent parameters of a reference design")
    p.add_argument("params", help="the controlled bicycle's parameter set")
    p.add_argument("--change", required=True, help="NAME=VALUE[,...]: the designer's changes (SI units)")
    p.add_argument("--dependent", required=True, help="N1,N2,...: parameters solved for matchability")
    p.add_argument("--solve-at", required=True, help="a speed in m/s, each_speed or all_speeds")
    p.add_argument("--speeds", default=None, help="START:STOP:N grid for each_speed (default 0.5:8:76)")
    p.add_argument("--planar-tolerance", type=float, default=DEFAULT_PLANAR_TOLERANCE, help="wheel Iyy ~ 2 Ixx tolerance (default %(default)s)")
    p.add_argument("--nearest-feasible", action="store_true", help="find the nearest feasible matchable reference instead")
    p.add_argument("--free", default="", help="N1,N2,...: further parameters --nearest-feasible may move")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    plant = _args.parameter_file(args.params)
    changed = _args.assignments(args.change, "--change")
    dependent = _args.names(args.dependent, "--dependent")
    solve_at = _args.solve_at(args.solve_at)
    if args.nearest_feasible:
        free = _args.names(args.free, "--free") if args.free else []
        solved = nearest_feasible(plant, changed, dependent, solve_at, free=free, planar_tolerance=args.planar_tolerance)
    else:
        grid = _args.speed_range(args.speeds) if args.speeds else None
        solved = solve_reference(plant, changed, dependent, solve_at, speeds=grid)
    result: dict[str, Any] = {"solve_at": solve_at, "residual": solved.residual}
    if solved.varies_with_speed:
        assert solved.speeds is not None
        refs = [solved.plant.with_values({**changed, **{k: float(a[i]) for k, a in solved.per_speed.items()}}) for i in range(solved.speeds.size)]
        result["reference"] = [{"speed": float(v), "parameters": dict(r.values)} for v, r in zip(solved.speeds, refs)]
        result["dependent"] = {k: a.tolist() for k, a in solved.per_speed.items()}
        result["speeds"] = solved.speeds.tolist()
        violations: list[str] = []
        for v, ref in zip(solved.speeds, refs):
            violations += [f"at {v:g} m/s: {m}" for m in check_feasibility(ref, args.planar_tolerance).messages()]
    else:
        ref = solved.reference()
        result["reference"] = dict(ref.values)
        result["dependent"] = dict(solved.values)
        violations = check_feasibility(ref, args.planar_tolerance).messages()
    result["feasible"] = not violations
    result["violations"] = violations
    worst = np.max(np.abs(solved.residual_per_speed), axis=0)
    result["residual_by_condition"] = dict(zip(SPEED_CONDITIONS, worst.tolist()))
    result["residual_speeds"] = [float(RESIDUAL_SPEEDS[0]), float(RESIDUAL_SPEEDS[-1])]
    return result
