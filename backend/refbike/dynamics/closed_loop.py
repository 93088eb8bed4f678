"""Closed loops of plant and controller, and their frequency responses.

A :class:`ClosedLoop` is the plant (the *true* bicycle) with a controller whose gains may have
been designed from a different, nominal model and are scheduled on a speed that may differ from
the true one (``measured_speed``), exactly as on the bike. Its input is ``[T_phi, T_hand]``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from refbike.dynamics.controllers import Controller, ModelMatching, SilController, SilOnly
from refbike.dynamics.matching import SolvedReference
from refbike.dynamics.parameters import ParameterSet
from refbike.dynamics.whipple import state_space

__all__ = ["ClosedLoop", "off_loop", "on_loop", "reference_loop", "FrequencyResponse", "frequency_response"]

OUTPUTS: dict[str, int] = {"lean_rate": 2, "fork_angle": 1}


def _identity(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return v


@dataclass(frozen=True)
class ClosedLoop:
    """Plant + controller: ``x' = (A + b F_total) x + B [[1, 0], G] [T_phi, T_hand]``.

    Attributes
    ----------
    plant : ParameterSet or mapping
        The bicycle the controller acts on (values may be arrays for a batch).
    controller : Controller
    measured_speed : callable
        Maps true speed to the speed the gains are scheduled on (m/s -> m/s).
    """

    plant: ParameterSet | Mapping[str, Any]
    controller: Controller
    measured_speed: Callable[[NDArray[np.float64]], NDArray[np.float64]] = field(default=_identity)

    def matrices(self, speeds: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(A_cl (n, 4, 4), B_cl (n, 4, 2))`` at true speeds (m/s)."""
        v = np.asarray(speeds, dtype=float).reshape(-1)
        A, B = state_space(self.plant, v)
        F, G = self.controller.gains(self.measured_speed(v))
        b = B[..., :, 1:2]
        A_cl = A + b * F[..., None, :]
        mix = np.zeros(G.shape[:-1] + (2, 2))
        mix[..., 0, 0] = 1.0
        mix[..., 1, :] = G
        return A_cl, B @ mix

    def __call__(self, speeds: NDArray[np.float64]) -> NDArray[np.float64]:
        """State matrices only, so a loop is a :data:`refbike.dynamics.modes.System`."""
        return self.matrices(speeds)[0]


def off_loop(plant: ParameterSet, sil: SilController) -> ClosedLoop:
    """Matching off: plant + SIL."""
    return ClosedLoop(plant, SilOnly(sil))


def on_loop(plant: ParameterSet, reference: SolvedReference, sil: SilController, nominal: ParameterSet | None = None) -> ClosedLoop:
    """Matching on: plant + matching (designed from ``nominal``, default the plant) + SIL."""
    return ClosedLoop(plant, ModelMatching(nominal or plant, reference, sil))


@dataclass(frozen=True)
class _ReferencePlant:
    """The reference bicycle + SIL, as a loop (what matching on should behave like)."""

    reference: SolvedReference
    sil: SilController

    def matrices(self, speeds: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        v = np.asarray(speeds, dtype=float).reshape(-1)
        values = self.reference.reference_values(v)
        A, B = state_space(values, v)
        B = np.broadcast_to(B, (v.size, 4, 2))
        return A + B[..., :, 1:2] * self.sil.feedback(v)[..., None, :], B.copy()

    def __call__(self, speeds: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.matrices(speeds)[0]


def reference_loop(reference: SolvedReference, sil: SilController) -> _ReferencePlant:
    """Reference + SIL."""
    return _ReferencePlant(reference, sil)


@dataclass(frozen=True)
class FrequencyResponse:
    """Frequency response from hand torque to lean rate and fork angle at one speed.

    Attributes
    ----------
    frequencies_hz : ndarray, shape (m,)
    gain_db : dict of str to ndarray (m,)
        ``lean_rate`` (dB re 1 rad/s per N m) and ``fork_angle`` (dB re 1 rad per N m).
    phase_deg : dict of str to ndarray (m,)
        Phase, degrees, unwrapped.
    """

    frequencies_hz: NDArray[np.float64]
    gain_db: dict[str, NDArray[np.float64]]
    phase_deg: dict[str, NDArray[np.float64]]


def frequency_response(loop: ClosedLoop | _ReferencePlant, speed: float, frequencies_hz: ArrayLike) -> FrequencyResponse:
    """Bode data of a loop at one speed with python-control.

    Parameters
    ----------
    loop : ClosedLoop
    speed : float
        True speed, m/s.
    frequencies_hz : array_like
        Frequencies, Hz.
    """
    import control  # here, not at the top: python-control imports matplotlib, about 1 s of every start-up

    f = np.asarray(frequencies_hz, dtype=float).reshape(-1)
    A, B = loop.matrices(np.array([speed]))
    C = np.zeros((2, 4))
    C[0, OUTPUTS["lean_rate"]] = 1.0
    C[1, OUTPUTS["fork_angle"]] = 1.0
    sys = control.ss(A[0], B[0][:, 1:2], C, np.zeros((2, 1)))
    resp = control.frequency_response(sys, 2 * np.pi * f)
    mag = np.asarray(resp.magnitude).reshape(2, -1)
    phase = np.unwrap(np.asarray(resp.phase).reshape(2, -1), axis=-1)
    names = list(OUTPUTS)
    return FrequencyResponse(
        f,
        {n: 20 * np.log10(mag[i]) for i, n in enumerate(names)},
        {n: np.degrees(phase[i]) for i, n in enumerate(names)},
    )
