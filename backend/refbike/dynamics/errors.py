"""Typed exceptions of the dynamics core. Each names what is wrong so a user can fix it."""

from __future__ import annotations

__all__ = ["DynamicsError", "ParameterError", "MatchingInfeasible", "FeasibilityError"]


class DynamicsError(ValueError):
    """Base class of every error raised by :mod:`refbike.dynamics`."""


class ParameterError(DynamicsError):
    """A parameter set is malformed; ``field`` names the parameter, key or line at fault."""

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason


class MatchingInfeasible(DynamicsError):
    """The dependent parameters cannot satisfy the lean-row matching conditions.

    Attributes
    ----------
    failing : list of str
        The conditions that stay violated (``"K0_12"``, ...).
    suggestions : list of dict
        Dependent sets that can match, best first (see ``refbike.dynamics.matching``).
    """

    def __init__(self, message: str, failing: list[str], suggestions: list[dict] | None = None) -> None:
        super().__init__(message)
        self.failing = failing
        self.suggestions = suggestions or []


class FeasibilityError(DynamicsError):
    """No physically feasible matchable reference exists; ``constraint`` names the one at fault."""

    def __init__(self, message: str, constraint: str) -> None:
        super().__init__(message)
        self.constraint = constraint
