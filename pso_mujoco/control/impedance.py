"""The paper's impedance law in the band, indirect (default) or direct (pure numpy).

The law is written once for floats and arrays alike: :class:`Impedance` builds its
scalar form (one plant, inside ``mjcb_control``) and its vectorised form (a swarm) on the
seam of :mod:`pso_mujoco.control.protocol`; the envelope around it (bang-bang, the
position servo, the safety cuts) is :mod:`pso_mujoco.control.controller`'s.

**Indirect impedance (paper, Sec. I and III; default)**. The outer loop is an
admittance that turns the force error into a jaw set-point offset x_r (m)::

    m ẍ_r + b ẋ_r + k x_r = e,        p_ref = p_anchor + x_r

integrated by backward Euler, which is stable for every (m, b, k) in the PSO
box (b/m reaches 1e5 1/s, far beyond what explicit Euler at 1 kHz survives)::

    v' = (m v + h (e − k x)) / (m + b h + k h²),   x' = x + h v'

The inner loop is a PD position servo on the encoder with velocity feed-forward::

    u = clip(Kp (N p_ref − θ) + Kd (N v_ref − ω̂), −V, V)

where ω̂ is the encoder's backward difference through a first-order low-pass
filter. At steady state the admittance leaves ``e = k x_r``: with the
environment's stiffness K_env the residual error is a fraction k/(k + K_env)
of the error at band entry, so the optimiser is free to trade k against speed.

**Bumpless entry.** Each time the error enters the band from bang-bang (or the
controller enters force mode), the admittance starts from the plant: anchor =
the measured travel, x_r = 0, v_ref = the measured jaw speed. The servo's first
output is then Kd·(N v_ref − ω̂) = 0: no position step and no velocity step is
asked of the jaw.

**Direct impedance (option, ``form="direct"``)**: eq. (2) read literally on
the force error, ``u = clip(m ë + b ė + k e, −V, V)`` (V, with m, b, k in V·s²/N,
V·s/N, V/N), derivatives from the filtered error.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from pso_mujoco.control.protocol import LawContext, ScalarLaw, Signals, VectorLaw, _check_params
from pso_mujoco.control.servo import _smoothing, servo_voltage
from pso_mujoco.control.types import IMPEDANCE_SPACE, ParameterSpace
from pso_mujoco.model.params import (
    _require_positive,
    _unknown_name_message,
)

__all__ = ["FORMS", "Impedance", "admittance_step", "direct_voltage"]

FORMS = ("indirect", "direct")


# --- the laws, written once for floats and arrays alike ------------------------------------
def admittance_step(m, b, k, offset, rate, error, h):
    """Backward-Euler step of m ẍ + b ẋ + k x = e: returns (x', ẋ')."""
    rate = (m * rate + h * (error - k * offset)) / (m + b * h + k * (h * h))
    return offset + h * rate, rate


def direct_voltage(m, b, k, error, error_rate, error_accel):
    """Eq. (2) read on the force error: m ë + b ė + k e, in V."""
    return k * error + b * error_rate + m * error_accel


@dataclass(frozen=True)
class Impedance:
    """The paper's impedance law in the band: ``form`` "indirect" (default) or "direct".

    Parameters (m, b, k) in :data:`~pso_mujoco.control.types.IMPEDANCE_SPACE`. The
    direct form's ė and ë come from the force error's backward differences through a
    first-order low-pass at ``error_cutoff``.
    """

    form: str = "indirect"  # "indirect" (admittance + servo) or "direct" (eq. 2 on e)
    error_cutoff: float = 100.0  # Hz, low-pass on the force error's derivatives (direct)
    parameters: ParameterSpace = IMPEDANCE_SPACE

    def __post_init__(self) -> None:
        if self.form not in FORMS:
            raise ValueError(_unknown_name_message("form", self.form, FORMS))
        _require_positive("Impedance.error_cutoff", self.error_cutoff, "Hz")

    def scalar(self, context: LawContext) -> ScalarLaw:
        if self.form == "indirect":
            return _ScalarIndirect(context)
        return _ScalarDirect(context, _smoothing(self.error_cutoff, context.period))

    def vector(self, context: LawContext, n: int) -> VectorLaw:
        return _VectorImpedance(context, n, form=self.form,
                                a_error=_smoothing(self.error_cutoff, context.period))


class _ScalarIndirect:
    """Admittance m ẍ_r + b ẋ_r + k x_r = e around the entry point, tracked by the servo."""

    __slots__ = ("ctx", "mass", "damping", "stiffness", "active", "anchor", "offset",
                 "offset_rate")

    def __init__(self, context: LawContext) -> None:
        self.ctx = context
        self.mass = self.damping = self.stiffness = 1.0
        self.reset()

    def set_params(self, values) -> None:
        self.mass, self.damping, self.stiffness = (
            float(v) for v in _check_params(values, 3, IMPEDANCE_SPACE.names))

    def reset(self) -> None:
        self.active = False
        self.anchor = self.offset = self.offset_rate = 0.0  # m, m, m/s

    def update(self, s: Signals, active: bool) -> float:
        if not active:
            self.active = False
            return 0.0
        ctx = self.ctx
        if not self.active:  # bumpless entry: start from the plant's position and speed
            self.anchor = s.angle / ctx.gear
            self.offset = 0.0
            self.offset_rate = s.speed / ctx.gear
            self.active = True
        self.offset, self.offset_rate = admittance_step(
            self.mass, self.damping, self.stiffness, self.offset, self.offset_rate, s.error,
            ctx.period)
        return servo_voltage(ctx.kp, ctx.kd, ctx.gear, self.anchor + self.offset,
                             self.offset_rate, s.angle, s.speed)

    def state(self) -> dict[str, float]:
        return {"anchor": self.anchor, "offset": self.offset, "offset_rate": self.offset_rate}


class _ScalarDirect:
    """u = m ë + b ė + k e on the filtered derivatives of the force error."""

    __slots__ = ("ctx", "a_error", "mass", "damping", "stiffness", "error", "error_rate",
                 "error_accel")

    def __init__(self, context: LawContext, a_error: float) -> None:
        self.ctx = context
        self.a_error = a_error
        self.mass = self.damping = self.stiffness = 1.0
        self.reset()

    set_params = _ScalarIndirect.set_params

    def reset(self) -> None:
        self.error = self.error_rate = self.error_accel = 0.0

    def update(self, s: Signals, active: bool) -> float:
        # The filters run every tick, so that they are settled when the band is entered.
        h, a = self.ctx.period, self.a_error
        error = s.error
        rate = (error - self.error) / h
        accel = (rate - self.error_rate) / h
        self.error_accel += a * (accel - self.error_accel)
        self.error_rate += a * (rate - self.error_rate)
        self.error = error
        if not active:
            return 0.0
        return direct_voltage(self.mass, self.damping, self.stiffness, error, self.error_rate,
                              self.error_accel)

    def state(self) -> dict[str, float]:
        return {"error": self.error, "error_rate": self.error_rate,
                "error_accel": self.error_accel}


class _VectorImpedance:
    """Both forms of :class:`Impedance` for n simulations (the reference implementation)."""

    _STATE = ("active", "anchor", "offset", "offset_rate", "error", "error_rate", "error_accel")

    def __init__(self, context: LawContext, n: int, *, form: str, a_error: float) -> None:
        self.ctx, self.n, self.form, self.a_error = context, n, form, a_error
        self.params = np.ones((n, 3))  # (m, b, k) per simulation
        z = np.zeros
        self.active = z(n, dtype=bool)
        self.anchor, self.offset, self.offset_rate = z(n), z(n), z(n)  # m, m, m/s
        self.error, self.error_rate, self.error_accel = z(n), z(n), z(n)  # e, filtered ė, ë

    def set_params(self, values) -> None:
        self.params[:] = _check_params(values, 3, IMPEDANCE_SPACE.names)

    def reset(self) -> None:
        for name in self._STATE:
            getattr(self, name)[:] = 0

    def update(self, s: Signals, active: np.ndarray) -> np.ndarray:
        ctx = self.ctx
        mass, damping, stiffness = self.params.T
        if self.form == "direct":
            h, a = ctx.period, self.a_error
            rate = (s.error - self.error) / h
            accel = (rate - self.error_rate) / h
            self.error_accel += a * (accel - self.error_accel)
            self.error_rate += a * (rate - self.error_rate)
            self.error[:] = s.error
            self.active[:] = active
            return direct_voltage(mass, damping, stiffness, s.error, self.error_rate,
                                  self.error_accel)
        entering = active & ~self.active  # bumpless entry
        if entering.any():
            self.anchor[entering] = s.angle[entering] / ctx.gear
            self.offset[entering] = 0.0
            self.offset_rate[entering] = s.speed[entering] / ctx.gear
        self.active[:] = active
        offset, offset_rate = admittance_step(mass, damping, stiffness, self.offset,
                                              self.offset_rate, s.error, ctx.period)
        self.offset[:] = np.where(active, offset, self.offset)
        self.offset_rate[:] = np.where(active, offset_rate, self.offset_rate)
        return servo_voltage(ctx.kp, ctx.kd, ctx.gear, self.anchor + self.offset,
                             self.offset_rate, s.angle, s.speed)

    def state(self) -> dict[str, np.ndarray]:
        state = {name: getattr(self, name).copy() for name in self._STATE}
        state["params"] = self.params.copy()
        return state

    def load_state(self, state: Mapping[str, np.ndarray]) -> None:
        for name, value in state.items():
            getattr(self, name)[:] = value
