"""Argument parsers shared by the sub-commands; each raises CliError naming the argument."""

from __future__ import annotations

import numpy as np

from refbike.cli import CliError
from refbike.dynamics.parameters import ParameterSet, load_parameter_set


def speed_range(text: str) -> np.ndarray:
    """``START:STOP:N`` -> N speeds from START to STOP inclusive, m/s."""
    parts = text.split(":")
    try:
        start, stop, n = float(parts[0]), float(parts[1]), int(parts[2])
    except (IndexError, ValueError):
        raise CliError(f"--speeds: expected START:STOP:N such as 0:10:101, got {text!r}") from None
    if len(parts) != 3 or n < 1 or not stop >= start or not np.isfinite([start, stop]).all():
        raise CliError(f"--speeds: expected START:STOP:N with STOP >= START and N >= 1, got {text!r}")
    if n > 1 and stop == start:
        raise CliError(f"--speeds: START equals STOP but N is {n}")
    return np.linspace(start, stop, n)


def speed_list(text: str) -> np.ndarray:
    """``S1,S2,...`` -> speeds, m/s (must be positive)."""
    try:
        speeds = np.array([float(s) for s in text.split(",") if s.strip()])
    except ValueError:
        raise CliError(f"--speeds: expected comma-separated speeds in m/s, got {text!r}") from None
    if speeds.size == 0 or not np.all(np.isfinite(speeds)) or np.any(speeds <= 0):
        raise CliError(f"--speeds: give positive speeds in m/s, got {text!r}")
    return speeds


def assignments(text: str, option: str) -> dict[str, float]:
    """``NAME=VALUE[,NAME=VALUE...]`` -> dict."""
    out: dict[str, float] = {}
    for item in filter(None, (s.strip() for s in text.split(","))):
        name, sep, value = item.partition("=")
        if not sep:
            raise CliError(f"{option}: expected NAME=VALUE, got {item!r}")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise CliError(f"{option}: {name.strip()}: {value!r} is not a number") from None
    if not out:
        raise CliError(f"{option}: give at least one NAME=VALUE")
    return out


def names(text: str, option: str) -> list[str]:
    out = [s.strip() for s in text.split(",") if s.strip()]
    if not out:
        raise CliError(f"{option}: give at least one parameter name")
    return out


def solve_at(text: str) -> float | str:
    if text in ("each_speed", "all_speeds"):
        return text
    try:
        return float(text)
    except ValueError:
        raise CliError(f"--solve-at: expected a speed in m/s, each_speed or all_speeds, got {text!r}") from None


def parameter_file(path: str) -> ParameterSet:
    return load_parameter_set(path)
