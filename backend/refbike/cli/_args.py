"""Argument parsers shared by the sub-commands; each raises CliError naming the argument."""

from __future__ import annotations

import numpy as np

from refbike.cli import CliError
from refbike.dynamics.parameters import ParameterSet, load_parameter_set
from refbike.service.speed_grid import SpeedGridError, parse_grid


def speed_range(text: str) -> np.ndarray:
    """``START:STOP:N`` -> N speeds from START to STOP inclusive, m/s (the API's grammar)."""
    try:
        return parse_grid(text, form="range")
    except SpeedGridError as exc:
        raise CliError(f"--speeds: {exc}") from None


def speed_list(text: str) -> np.ndarray:
    """``S1,S2,...`` -> positive, increasing speeds, m/s (the API's grammar)."""
    try:
        return parse_grid(text, form="list", positive=True)
    except SpeedGridError as exc:
        raise CliError(f"--speeds: {exc}") from None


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
