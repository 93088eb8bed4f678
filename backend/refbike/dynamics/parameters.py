"""Benchmark parameter sets: names, units, validation, uncertainties, file formats.

A :class:`ParameterSet` holds the parameters of the linear Carvallo-Whipple model as defined by
Meijaard et al. (2007): SI units, ``lam`` (steer axis tilt from vertical) in radians, z axis down
(so centre-of-mass heights are negative). Parameter sets are immutable: every change returns a new
set, so a caller's data is never mutated behind its back.

Two file formats are read and written (I/O lives in the thin ``load``/``dump`` helpers, parsing in
pure functions):

- RefBike's JSON (``shared/spec/contracts.md`` section 1), with optional uncertainties given as a
  number (symmetric), ``[minus, plus]`` magnitudes, or a percentage string such as ``"20%"``;
- BicycleParameters' ``<Name>Benchmark.txt``: one ``name = value`` or ``name = value+/-std`` per line.
"""

from __future__ import annotations

import json
import math
import os
import re
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from refbike.dynamics.errors import ParameterError

__all__ = [
    "PARAMETER_NAMES",
    "REQUIRED_NAMES",
    "OPTIONAL_NAMES",
    "UNITS",
    "ParameterSet",
    "parse_uncertainty",
    "parameter_set_from_dict",
    "parameter_set_from_benchmark_txt",
    "load_parameter_set",
    "save_parameter_set",
    "atomic_write_text",
]

#: every parameter of the benchmark model, in the paper's order
PARAMETER_NAMES: tuple[str, ...] = (
    "w", "c", "lam", "g",
    "rR", "mR", "IRxx", "IRyy",
    "xB", "zB", "mB", "IBxx", "IBxz", "IByy", "IBzz",
    "xH", "zH", "mH", "IHxx", "IHxz", "IHyy", "IHzz",
    "rF", "mF", "IFxx", "IFyy",
)
#: parameters that do not enter the linear equations (only feasibility checks and drawings)
OPTIONAL_NAMES: frozenset[str] = frozenset({"IByy", "IHyy"})
REQUIRED_NAMES: tuple[str, ...] = tuple(n for n in PARAMETER_NAMES if n not in OPTIONAL_NAMES)

UNITS: Mapping[str, str] = MappingProxyType(
    {
        **{n: "m" for n in ("w", "c", "rR", "xB", "zB", "xH", "zH", "rF")},
        "lam": "rad",
        "g": "m/s^2",
        **{n: "kg" for n in ("mR", "mB", "mH", "mF")},
        **{n: "kg m^2" for n in PARAMETER_NAMES if n.startswith("I")},
    }
)

# Hard limits that only catch impossible values and unit mistakes (degrees for radians, grams for
# kilograms, millimetres for metres). Physical feasibility of a design is a separate, richer check
# (refbike.dynamics.feasibility); a reference design may be infeasible and still be loaded.
_LENGTH_LIMIT = 10.0  # m
_MASS_LIMIT = 1000.0  # kg
_INERTIA_LIMIT = 1000.0  # kg m^2


def _check_range(name: str, value: float) -> None:
    unit = UNITS[name]
    if not math.isfinite(value):
        raise ParameterError(name, f"must be a finite number, got {value!r}")
    if name == "lam":
        if not -math.pi / 2 < value < math.pi / 2:
            hint = " (it looks like degrees; give radians)" if abs(value) < 90 else ""
            raise ParameterError(name, f"{value} rad is outside (-pi/2, pi/2){hint}")
    elif name == "g":
        if not 0 < value < 30:
            raise ParameterError(name, f"{value} {unit} is outside (0, 30) {unit}")
    elif name in ("w", "rR", "rF"):
        if not 0 < value <= _LENGTH_LIMIT:
            raise ParameterError(name, f"{value} {unit} must be in (0, {_LENGTH_LIMIT}] {unit}")
    elif unit == "m":
        if abs(value) > _LENGTH_LIMIT:
            raise ParameterError(name, f"|{value}| {unit} exceeds {_LENGTH_LIMIT} {unit} (millimetres given for metres?)")
    elif unit == "kg":
        if not -_MASS_LIMIT <= value <= _MASS_LIMIT:
            raise ParameterError(name, f"|{value}| {unit} exceeds {_MASS_LIMIT} {unit}")
    elif abs(value) > _INERTIA_LIMIT:
        raise ParameterError(name, f"|{value}| {unit} exceeds {_INERTIA_LIMIT} {unit}")


def _as_float(name: str, raw: Any) -> float:
    if isinstance(raw, (int, float)) and not isinstance(raw, bool):
        return float(raw)
    if isinstance(raw, str):
        try:
            return float(raw)
        except ValueError:
            pass
    raise ParameterError(name, f"is not a number: {raw!r}")


def parse_uncertainty(name: str, raw: Any, value: float) -> tuple[float, float]:
    """Turn one uncertainty entry into ``(minus, plus)`` absolute magnitudes.

    Parameters
    ----------
    name : str
        Parameter name (for error messages).
    raw : float, [float, float] or str
        A symmetric magnitude, ``[minus, plus]`` magnitudes, or a percentage such as ``"20%"``.
    value : float
        The parameter's value, in its SI unit (for percentages).

    Returns
    -------
    tuple of float
        ``(minus, plus)``, both non-negative, in the parameter's unit.
    """
    where = f"uncertainty.{name}"
    if isinstance(raw, str):
        match = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*%\s*", raw)
        if not match:
            raise ParameterError(where, f"percentage must look like '20%', got {raw!r}")
        half = abs(value) * float(match.group(1)) / 100.0
        if not math.isfinite(half):
            raise ParameterError(where, f"percentage must be a finite number of per cent, got {raw!r}")
        return (half, half)
    if isinstance(raw, (list, tuple)):
        if len(raw) != 2:
            raise ParameterError(where, f"must be [minus, plus], got {len(raw)} numbers")
        minus, plus = (_as_float(where, r) for r in raw)
    else:
        minus = plus = _as_float(where, raw)
    if not (math.isfinite(minus) and math.isfinite(plus)) or minus < 0 or plus < 0:
        raise ParameterError(where, f"magnitudes must be finite and non-negative, got {raw!r}")
    return (minus, plus)


@dataclass(frozen=True)
class ParameterSet:
    """An immutable benchmark parameter set with optional uncertainties.

    Attributes
    ----------
    values : Mapping[str, float]
        Parameter values in SI units, keyed by the paper's names (``lam`` in rad).
    uncertainty : Mapping[str, tuple[float, float]]
        ``(minus, plus)`` absolute magnitudes for the parameters that have one.
    name : str
        A human-readable name.
    notes : str
        Free text.
    """

    values: Mapping[str, float]
    uncertainty: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    name: str = ""
    notes: str = ""

    def __post_init__(self) -> None:
        values: dict[str, float] = {}
        for key, raw in self.values.items():
            if key not in UNITS:
                raise ParameterError(key, f"is not a benchmark parameter (known: {', '.join(PARAMETER_NAMES)})")
            values[key] = _as_float(key, raw)
            _check_range(key, values[key])
        missing = [n for n in REQUIRED_NAMES if n not in values]
        if missing:
            raise ParameterError(missing[0], f"is missing (missing: {', '.join(missing)})")
        unc: dict[str, tuple[float, float]] = {}
        for key, pair in self.uncertainty.items():
            if key not in values:
                raise ParameterError(f"uncertainty.{key}", "has no value in parameters")
            unc[key] = parse_uncertainty(key, pair, values[key])
        ordered = {n: values[n] for n in PARAMETER_NAMES if n in values}
        object.__setattr__(self, "values", MappingProxyType(ordered))
        object.__setattr__(self, "uncertainty", MappingProxyType(unc))

    def __getitem__(self, name: str) -> float:
        try:
            return self.values[name]
        except KeyError:
            raise ParameterError(name, "is not in this parameter set") from None

    def __contains__(self, name: object) -> bool:
        return name in self.values

    def with_values(self, changes: Mapping[str, float], name: str | None = None) -> ParameterSet:
        """Return a copy with some values replaced (uncertainties are kept).

        Parameters
        ----------
        changes : Mapping[str, float]
            New values, SI units.
        name : str, optional
            Name of the new set; defaults to this set's name.
        """
        return ParameterSet(
            values={**self.values, **dict(changes)},
            uncertainty=dict(self.uncertainty),
            name=self.name if name is None else name,
            notes=self.notes,
        )

    def bounds(self, name: str) -> tuple[float, float]:
        """Lower and upper value of ``name`` from its uncertainty (the value twice if none)."""
        minus, plus = self.uncertainty.get(name, (0.0, 0.0))
        return (self[name] - minus, self[name] + plus)

    def to_dict(self) -> dict[str, Any]:
        """The contract's JSON document (uncertainties as ``[minus, plus]``, or a number when symmetric)."""
        unc = {k: (m if m == p else [m, p]) for k, (m, p) in self.uncertainty.items()}
        doc: dict[str, Any] = {"name": self.name, "parameters": dict(self.values)}
        if unc:
            doc["uncertainty"] = unc
        if self.notes:
            doc["notes"] = self.notes
        return doc

    def to_benchmark_txt(self) -> str:
        """BicycleParameters' ``<Name>Benchmark.txt`` text (symmetric uncertainty as ``+/-``)."""
        lines = []
        for key, value in self.values.items():
            if key in self.uncertainty:
                minus, plus = self.uncertainty[key]
                lines.append(f"{key} = {value!r}+/-{max(minus, plus)!r}")
            else:
                lines.append(f"{key} = {value!r}")
        return "\n".join(lines) + "\n"


def parameter_set_from_dict(doc: Mapping[str, Any], default_name: str = "") -> ParameterSet:
    """Build a :class:`ParameterSet` from the contract's JSON document.

    Raises
    ------
    ParameterError
        Naming the field at fault.
    """
    if not isinstance(doc, Mapping):
        raise ParameterError("(document)", "must be a JSON object with a 'parameters' object")
    unknown = set(doc) - {"name", "parameters", "uncertainty", "notes"}
    if unknown:
        raise ParameterError(sorted(unknown)[0], "is not a key of a parameter set (keys: name, parameters, uncertainty, notes)")
    params = doc.get("parameters")
    if not isinstance(params, Mapping):
        raise ParameterError("parameters", "must be an object of name: value")
    raw_unc = doc.get("uncertainty") or {}
    if not isinstance(raw_unc, Mapping):
        raise ParameterError("uncertainty", "must be an object of name: uncertainty")
    values = {k: _as_float(f"parameters.{k}", v) for k, v in params.items()}
    name = doc.get("name", default_name)
    notes = doc.get("notes", "")
    if not isinstance(name, str):
        raise ParameterError("name", "must be a string")
    if not isinstance(notes, str):
        raise ParameterError("notes", "must be a string")
    return ParameterSet(values=values, uncertainty=dict(raw_unc), name=name, notes=notes)


_TXT_LINE = re.compile(
    r"^\s*(?P<name>[A-Za-z]+)\s*=\s*(?P<value>[-+0-9.eE]+)\s*(?:\+/-\s*(?P<std>[-+0-9.eE]+))?\s*$"
)


def parameter_set_from_benchmark_txt(text: str, name: str = "") -> ParameterSet:
    """Parse BicycleParameters' ``<Name>Benchmark.txt``.

    Blank lines and lines starting with ``#`` are skipped. Errors name the line.
    """
    values: dict[str, float] = {}
    unc: dict[str, tuple[float, float]] = {}
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        match = _TXT_LINE.match(line)
        if not match:
            raise ParameterError(f"line {lineno}", f"expected 'name = value' or 'name = value+/-std', got {line.strip()!r}")
        key = match.group("name")
        if key not in UNITS:
            raise ParameterError(f"line {lineno}: {key}", "is not a benchmark parameter")
        if key in values:
            raise ParameterError(f"line {lineno}: {key}", "is given twice")
        try:
            values[key] = float(match.group("value"))
            if match.group("std") is not None:
                std = abs(float(match.group("std")))
                unc[key] = (std, std)
        except ValueError:
            raise ParameterError(f"line {lineno}: {key}", f"is not a number: {line.strip()!r}") from None
    return ParameterSet(values=values, uncertainty=unc, name=name)


def load_parameter_set(path: str | os.PathLike[str]) -> ParameterSet:
    """Read a parameter set from a JSON file or a BicycleParameters ``*Benchmark.txt`` file.

    Raises
    ------
    ParameterError
        With the file name and the field at fault.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParameterError(str(path), f"cannot be read: {exc.strerror or exc}") from None
    stem = path.stem[: -len("Benchmark")] if path.stem.endswith("Benchmark") else path.stem
    try:
        if path.suffix.lower() == ".json" or text.lstrip().startswith("{"):
            try:
                doc = json.loads(text)
            except json.JSONDecodeError as exc:
                raise ParameterError(f"line {exc.lineno} column {exc.colno}", f"is not valid JSON: {exc.msg}") from None
            return parameter_set_from_dict(doc, default_name=stem)
        return parameter_set_from_benchmark_txt(text, name=stem)
    except ParameterError as exc:
        raise ParameterError(f"{path}: {exc.field}", exc.reason) from None


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` so that readers see the old or the new file, never half of one."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_parameter_set(params: ParameterSet, path: str | os.PathLike[str]) -> None:
    """Write a parameter set atomically, as JSON or (for ``*.txt``) BicycleParameters text."""
    path = Path(path)
    if path.suffix.lower() == ".txt":
        atomic_write_text(path, params.to_benchmark_txt())
    else:
        atomic_write_text(path, json.dumps(params.to_dict(), indent=1) + "\n")
