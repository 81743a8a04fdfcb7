"""The PMDC motor's electrical dynamics as a MuJoCo ``mjcb_act_dyn`` callback.

The motor actuator (``dyntype="user"``, built by :mod:`pso_mujoco.model.scene`) has
one activation, the armature current i in A, and the force ``Km·i`` (N·m on
the rotor, turned into jaw force by the screw's gear 2π/lead). Its derivative is

    L di/dt = V − R·i − Kb·ω

with V the control (terminal voltage) and ω the actuator velocity, which for a
screw transmission is the rotor speed in rad/s. R, L and Kb are read from the
actuator's ``dynprm`` (the scene writes Table I there).

MuJoCo integrates activations with forward Euler. The default update is "exact"
(params.DEFAULT_CURRENT_UPDATE, since issue 23). ``current_update="euler"``
returns the derivative above, so the current follows Euler's rule exactly as
the issue text reads. ``current_update="exact"`` returns the mean slope over the
step of the exact solution with V and ω held, (i_exact(t+h) − i)/h, which is
what MuJoCo's native ``<dcmotor>`` computes. The two differ by Euler's local
error, at most (h/τ_e)/(2e) of a current step, τ_e = L/R (0.6 % at h = 0.5 ms, as
the README says); the tests bound it at exactly that and show it halve with h.

**Motor heating** (off by default; docs/physics.md, "Motor drive realism"). The actuator then has
two activations: ``act[adr]`` the winding's temperature rise θ above ambient (K), as
MuJoCo's ``<dcmotor>`` keeps it, and ``act[adr + 1]`` the current (MuJoCo's force reads
the last activation). For user dynamics with more than one activation MuJoCo ignores the
callback's return value: the callback writes both ``act_dot`` itself. With
R(T) = R0·(1 + α (θ + T_amb − T0)):

    dθ/dt = (R(T)·i² − θ/R_th) / C_th                (the dcmotor's thermal equation)
    L di/dt = V − R(T)·i − Kb·ω                      (euler; exact: e^(−h R(T)/L) per step)

With a current limit as well, the callback keeps |i| <= I_max itself: MuJoCo's ``actrange``
would clamp the temperature too (it clamps all of an actuator's activations). It returns
the slope whose Euler update ``i + h·di/dt`` lands within ±I_max, to the last bit
(:func:`limited_rate`). The parameters come from ``biasprm``
(:data:`~pso_mujoco.model.native.BIAS_THERMAL`), read on entry.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator

import mujoco

from pso_mujoco.model import callbacks
from pso_mujoco.model.native import BIAS_CURRENT_LIMIT, BIAS_THERMAL
from pso_mujoco.model.params import DEFAULT_CURRENT_UPDATE

__all__ = ["CURRENT_UPDATES", "limited_rate", "motor_callback", "motor_actuators"]

CURRENT_UPDATES = ("euler", "exact")


def motor_actuators(model: mujoco.MjModel) -> list[int]:
    """Ids of the actuators this module drives: user dynamics with (R, L, Kb) in dynprm."""
    ids = []
    for i in range(model.nu):
        if model.actuator_dyntype[i] == mujoco.mjtDyn.mjDYN_USER and model.actuator_dynprm[
            i, :3
        ].min() > 0:
            ids.append(i)
    return ids


def _euler_handler(m: mujoco.MjModel, actuator: int):
    resistance, inductance, back_emf = (float(x) for x in m.actuator_dynprm[actuator, :3])
    act = int(m.actuator_actadr[actuator])

    def current_rate(_m: mujoco.MjModel, d: mujoco.MjData, _i: int) -> float:
        voltage = d.ctrl[actuator]
        return (voltage - resistance * d.act[act] - back_emf * d.actuator_velocity[actuator]) / (
            inductance
        )

    return current_rate


def _exact_handler(m: mujoco.MjModel, actuator: int):
    resistance, inductance, back_emf = (float(x) for x in m.actuator_dynprm[actuator, :3])
    act = int(m.actuator_actadr[actuator])
    h = float(m.opt.timestep)
    decay = math.exp(-h * resistance / inductance)

    def current_rate(_m: mujoco.MjModel, d: mujoco.MjData, _i: int) -> float:
        current = d.act[act]
        steady = (d.ctrl[actuator] - back_emf * d.actuator_velocity[actuator]) / resistance
        return (steady + (current - steady) * decay - current) / h

    return current_rate


def limited_rate(current: float, rate: float, limit: float, h: float) -> float:
    """The slope within ±``limit`` after MuJoCo's Euler update ``current + rate·h``.

    ``rate`` itself where the update stays within the limit; else the clamped slope
    (limit − current)/h, stepped an ulp towards the inside while the update, in MuJoCo's
    arithmetic, still overshoots: the current never exceeds the limit, not even by a bit
    (it may land an ulp or so below it, where rounding skips the limit itself).
    """
    if current + rate * h > limit:
        rate = (limit - current) / h
        while current + rate * h > limit:
            rate = math.nextafter(rate, -math.inf)
    elif current + rate * h < -limit:
        rate = (-limit - current) / h
        while current + rate * h < -limit:
            rate = math.nextafter(rate, math.inf)
    return rate


def _thermal_handler(m: mujoco.MjModel, actuator: int, exact: bool):
    """Motor heating: writes act_dot of the temperature rise and the current (see above)."""
    resistance0, inductance, back_emf = (float(x) for x in m.actuator_dynprm[actuator, :3])
    r_th, c_th, alpha, t0, t_amb = (
        float(x) for x in m.actuator_biasprm[actuator, BIAS_THERMAL:BIAS_THERMAL + 5])
    limit = float(m.actuator_biasprm[actuator, BIAS_CURRENT_LIMIT])
    if not (r_th > 0 and c_th > 0 and int(m.actuator_actnum[actuator]) == 2):
        raise ValueError(f"actuator {actuator}: motor heating needs two activations and "
                         f"R_th, C_th > 0 in biasprm, got actnum "
                         f"{int(m.actuator_actnum[actuator])}, R_th {r_th}, C_th {c_th}")
    rise_adr = int(m.actuator_actadr[actuator])
    current_adr = rise_adr + 1
    h = float(m.opt.timestep)

    def rates(m_: mujoco.MjModel, d: mujoco.MjData, _i: int) -> float:
        rise, current = d.act[rise_adr], d.act[current_adr]
        resistance = resistance0 * (1 + alpha * (rise + t_amb - t0))
        voltage, speed = d.ctrl[actuator], d.actuator_velocity[actuator]
        d.act_dot[rise_adr] = (resistance * current * current - rise / r_th) / c_th
        if exact:
            steady = (voltage - back_emf * speed) / resistance
            decay = math.exp(-h * resistance / inductance)
            rate = (steady + (current - steady) * decay - current) / h
        else:
            rate = (voltage - resistance * current - back_emf * speed) / inductance
        if limit > 0:
            rate = limited_rate(current, rate, limit, m_.opt.timestep)
        d.act_dot[current_adr] = rate
        return 0.0  # ignored by MuJoCo for actnum > 1: act_dot is written

    return rates


@contextlib.contextmanager
def motor_callback(model: mujoco.MjModel, *,
                   current_update: str = DEFAULT_CURRENT_UPDATE) -> Iterator[list[int]]:
    """Install the motor dynamics for ``model``'s motor actuators; yields their ids.

    Only the actuators of this model that :func:`motor_actuators` finds are
    handled, for every ``MjData`` of the model; any other user-type actuator,
    in this model or another, goes to the callback that was installed before
    (or gets 0). The timestep is read once, on entry.
    """
    if current_update not in CURRENT_UPDATES:
        from pso_mujoco.model.params import _unknown_name_message

        raise ValueError(_unknown_name_message("current_update", current_update, CURRENT_UPDATES))
    make = _euler_handler if current_update == "euler" else _exact_handler
    ids = motor_actuators(model)
    with contextlib.ExitStack() as stack:
        for actuator in ids:
            if model.actuator_actnum[actuator] == 2:  # motor heating
                handler = _thermal_handler(model, actuator, current_update == "exact")
            else:
                handler = make(model, actuator)
            stack.enter_context(callbacks.act_dyn_owner(model, actuator, handler))
        yield ids
