"""The law seam: what a control law is to the hybrid controller's envelope (pure: no mujoco).

**The law seam.** The controller is an *envelope* (the encoder speed filter, the
bang-bang outside the band, the position servo while not in force mode, the clamp to
±V and the safety cuts below) around a *control law* that acts inside the band. A law
implements :class:`ControlLaw`: its tunable :class:`~pso_mujoco.control.types.ParameterSpace`
and its scalar (:class:`ScalarLaw`, one plant inside ``mjcb_control``) and vectorised
(:class:`VectorLaw`, a swarm) forms, which read the tick's :class:`Signals` and return
a voltage. :class:`Impedance` (either form below) is the paper's; a user's law (a PI
force controller, say: ``tests/test_protocols.py``) gets the same envelope, grip
cycle, guards, force limit and metrics by implementing the same three members.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from pso_mujoco.control.types import ParameterSpace

__all__ = ["ControlLaw", "LawContext", "ScalarLaw", "Signals", "VectorLaw"]

@dataclass(frozen=True)
class LawContext:
    """What a law is told once, when the controller builds it."""

    period: float  # s, the control period h
    gear: float  # rad/m, encoder angle per metre of jaw travel (the plant's screw)
    kp: float  # V/rad, the inner position servo (shared with the envelope's position mode)
    kd: float  # V·s/rad
    supply_voltage: float  # V, the clamp the envelope applies to the law's output


class Signals:
    """One tick's signals, as the envelope hands them to the law (floats, or (n,) arrays).

    Updated in place every tick (no allocation): ``command`` and ``force`` (N, the
    sampled load cell), ``error`` = command − force (N), ``angle`` (rad, the sampled
    encoder) and ``speed`` (rad/s, the envelope's filtered encoder speed ω̂).
    """

    __slots__ = ("command", "force", "error", "angle", "speed")

    def __init__(self, value=0.0) -> None:
        self.command = self.force = self.error = self.angle = self.speed = value


class ScalarLaw(Protocol):
    """A law's one-plant form, on Python floats (inside ``mjcb_control``)."""

    def set_params(self, values: tuple[float, ...]) -> None:
        """The tunable parameters, in the order of the law's ParameterSpace."""

    def reset(self) -> None:
        """Start afresh: no state from earlier ticks (the envelope has reset too)."""

    def update(self, signals: Signals, active: bool) -> float:
        """Called every tick; returns the voltage (V), used where ``active`` (force mode,
        inside the band). Bumpless entry (``active`` turning on) is the law's to handle."""

    def state(self) -> dict[str, float]:
        """The law's state variables, by name (a copy)."""


class VectorLaw(Protocol):
    """A law's vectorised form: arrays of shape (n,), one entry per simulation."""

    def set_params(self, values: np.ndarray) -> None:
        """Parameters of shape (dims,) for every simulation or (n, dims), in space order."""

    def reset(self) -> None: ...

    def update(self, signals: Signals, active: np.ndarray) -> np.ndarray:
        """As :meth:`ScalarLaw.update`, elementwise; state changes only where active."""

    def state(self) -> dict[str, np.ndarray]: ...

    def load_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Set the state from :meth:`state` (of any n: it broadcasts)."""


class ControlLaw(Protocol):
    """A force-control law inside the error band: its parameters and its two forms.

    ``parameters`` is a :class:`~pso_mujoco.control.types.ParameterSpace` (names, units,
    bounds and the point type). The point type needs a classmethod ``from_array(values)``
    (one value per name, in the order of ``names``) and ``as_tuple()`` (the values back,
    in that order; the controller's ``set_params`` and the summary read it); a frozen
    dataclass whose fields are the names, with those two methods, is the usual form
    (``ImpedanceParams``, ``PIParams``). The space refuses a type without them when it is
    made.
    """

    parameters: ParameterSpace

    def scalar(self, context: LawContext) -> ScalarLaw: ...

    def vector(self, context: LawContext, n: int) -> VectorLaw: ...


def _check_params(values, dims: int, names: tuple[str, ...]):
    values = np.asarray(values, dtype=float)
    if values.shape[-1:] != (dims,) or not np.all(np.isfinite(values) & (values > 0)):
        raise ValueError(f"parameters {', '.join(names)} must be {dims} finite values > 0, "
                         f"got {values.tolist()!r}")
    return values
