"""Physical validity of a parameter set about to be saved as a bicycle.

:func:`refbike.dynamics.parameters.parameter_set_from_dict` reads any set the model can use,
reference designs included, whose solved values may be anything. A *bicycle* must be buildable:
its numbers are JSON numbers (``"85"`` is not 85), finite, its masses positive and its inertia
tensors positive definite; those are refused, naming the field. Values that are possible but
unusual (a trail of 0.5 m, a steer tilt in degrees range, principal moments that break the
triangle inequality) are returned as warnings shown beside the field.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from refbike.dynamics.errors import ParameterError
from refbike.dynamics.parameters import ParameterSet, parameter_set_from_dict

__all__ = ["FieldWarning", "check_physical"]


@dataclass(frozen=True)
class FieldWarning:
    """A merely unusual value: saved, but shown beside ``field`` with ``message``."""

    field: str
    message: str


_MASSES = ("mR", "mB", "mH", "mF")


def _json_number(field: str, raw: Any) -> float:
    """A JSON number as a float: strings ("85"), booleans and non-finite numbers are refused."""
    if isinstance(raw, bool) or not isinstance(raw, (int, float)):
        kind = "a string" if isinstance(raw, str) else type(raw).__name__
        raise ParameterError(field, f"must be a JSON number, got {kind} {raw!r}")
    value = float(raw)
    if not math.isfinite(value):
        raise ParameterError(field, f"must be a finite number, got {raw!r}")
    return value


def _strict_document(doc: Mapping[str, Any]) -> None:
    """Numbers as numbers: every parameter a finite JSON number, every uncertainty a finite
    number, a pair of them, or a percentage string."""
    params = doc.get("parameters")
    if isinstance(params, Mapping):
        for key, raw in params.items():
            _json_number(f"parameters.{key}", raw)
    unc = doc.get("uncertainty") or {}
    if isinstance(unc, Mapping):
        for key, raw in unc.items():
            if isinstance(raw, (list, tuple)):
                for i, part in enumerate(raw):
                    _json_number(f"uncertainty.{key}.{i}", part)
            elif not isinstance(raw, str):
                _json_number(f"uncertainty.{key}", raw)


def _inertia_checks(ps: ParameterSet) -> None:
    """Positive-definite inertia tensors (the wheels' diagonal, the frame's and the fork's xz block)."""
    for name in ("IRxx", "IRyy", "IFxx", "IFyy", "IBxx", "IBzz", "IHxx", "IHzz", "IByy", "IHyy"):
        if name in ps and ps[name] <= 0:
            raise ParameterError(f"parameters.{name}", f"{ps[name]} kg m^2 must be positive (an inertia tensor is positive definite)")
    for body in ("B", "H"):
        xx, xz, zz = ps[f"I{body}xx"], ps[f"I{body}xz"], ps[f"I{body}zz"]
        if xx * zz - xz * xz <= 0:
            raise ParameterError(f"parameters.I{body}xz", f"|I{body}xz| = {abs(xz)} kg m^2 makes the inertia tensor not positive "
                                                           f"definite: it must be below sqrt(I{body}xx I{body}zz) = {math.sqrt(xx * zz):.6g}")


def _principal_xz(xx: float, xz: float, zz: float) -> tuple[float, float]:
    mean, half = (xx + zz) / 2, math.hypot((xx - zz) / 2, xz)
    return mean - half, mean + half


def _unusual(ps: ParameterSet) -> list[FieldWarning]:
    out: list[FieldWarning] = []

    def warn(name: str, message: str) -> None:
        out.append(FieldWarning(f"parameters.{name}", message))

    for wheel in ("R", "F"):
        xx, yy = ps[f"I{wheel}xx"], ps[f"I{wheel}yy"]
        if yy > 2 * xx * (1 + 1e-9):
            warn(f"I{wheel}yy", f"above 2 I{wheel}xx = {2 * xx:.6g}: no rigid wheel has it (triangle inequality)")
    for body in ("B", "H"):
        if f"I{body}yy" in ps:
            a, b = _principal_xz(ps[f"I{body}xx"], ps[f"I{body}xz"], ps[f"I{body}zz"])
            yy = ps[f"I{body}yy"]
            moments = sorted((a, b, yy))
            if moments[2] > (moments[0] + moments[1]) * (1 + 1e-9):
                warn(f"I{body}yy", "the principal moments break the triangle inequality (no rigid body has them)")
    if not 0 <= ps["lam"] <= 0.6:
        warn("lam", f"{ps['lam']:.4g} rad: steer axis tilts are usually 0-0.6 rad (is it degrees, or tilted forward?)")
    if not 0 <= ps["c"] <= 0.3:
        warn("c", f"{ps['c']:.4g} m: trails are usually 0-0.3 m")
    for name in ("zB", "zH"):
        if ps[name] >= 0:
            warn(name, f"{ps[name]:.4g} m: z points down, so a centre of mass above the ground is negative")
    for name in ("rR", "rF"):
        if not 0.1 <= ps[name] <= 1.0:
            warn(name, f"{ps[name]:.4g} m: wheel radii are usually 0.1-1 m (millimetres given for metres?)")
    if not 5 <= ps["mB"] <= 250:
        warn("mB", f"{ps['mB']:.4g} kg: rear frame and rider usually weigh 5-250 kg")
    for name, (minus, plus) in ps.uncertainty.items():
        if max(minus, plus) > abs(ps[name]) and ps[name] != 0:
            out.append(FieldWarning(f"uncertainty.{name}", "larger than the value itself"))
    return out


def check_physical(doc: Mapping[str, Any]) -> tuple[ParameterSet, list[FieldWarning]]:
    """Validate a document about to be saved as a bicycle: refuse what no bicycle can have, return
    warnings for what is merely unusual.

    Stricter than :func:`parameter_set_from_dict` (which also reads reference designs, whose
    solved values may be anything): numbers must be JSON numbers, masses positive and inertia
    tensors positive definite.

    Returns
    -------
    (ParameterSet, list of FieldWarning)

    Raises
    ------
    ParameterError
        Naming the field at fault (``parameters.mB``, ``uncertainty.IBxx``).
    """
    if isinstance(doc, Mapping):
        _strict_document(doc)
    ps = parameter_set_from_dict(doc)
    for name in _MASSES:
        if ps[name] <= 0:
            raise ParameterError(f"parameters.{name}", f"{ps[name]} kg: a mass must be positive")
    _inertia_checks(ps)
    return ps, _unusual(ps)
