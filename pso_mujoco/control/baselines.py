"""Controller baselines beside the paper's impedance law: a PI force law and a time-optimal
switching reference (pure numpy, no mujoco).

Both are :class:`~pso_mujoco.control.protocol.ControlLaw` implementations: they act inside the
error band, and the envelope around them (bang-bang outside the band, the position servo
that opens the jaw, the clamp, the force limit, the non-finite cut) and the grip cycle stay
the same. Each has a scalar form (one plant, floats, inside ``mjcb_control``) and a
vectorised form (a swarm), which give the same outputs bit for bit
(``tests/test_baselines.py``).

**PI force** (:class:`PIForce`): ``u = kp e + ki ∫e dt`` inside the band, the integral
restarted at 0 on each entry into the band (bumpless: the envelope's last output was the
bang-bang's full voltage, and ``kp e`` at the band's edge is what a PI controller gives
there). Parameters :data:`PI_SPACE`: kp in V/N, ki in V/(N·s). The law
``tests/test_protocols.py`` writes as a user's, promoted here.

**Time-optimal switching** (:class:`TimeOptimal`): the reference that shows the physical
floor of the hold ISE. The derivation:

* The hold starts when the error enters the band, e0 = E_U = 2 N short of the command,
  with the jaw closing at (nearly) its top speed v_max (the bang-bang closed it at full
  voltage). The spring's force can rise no faster than K·v_max, so e(t) ≥ e0 − K v_max t
  and ∫e² dt ≥ e0³/(3 K v_max): the speed-limited floor
  (:func:`pso_mujoco.evaluate.metrics.speed_limited_floor`; soft 0.286, nominal 0.057, hard
  0.0114 N²·s at 24 V). The floor is reached by keeping the full voltage until the force
  is at the command and holding it exactly there from then on: the time-optimal control
  is bang-bang with one switch, then a servo.
* What the load cell reads is the spring and the pad's damper, F = K x + c ẋ (c/K = 40, 18
  and 8 ms on the soft, nominal and hard pads). At the switch, at speed v, the damper
  carries c·v of the command, and stopping there would drop it: the force stays at the
  command only if the jaw runs on to the travel p* where the spring alone holds it, along
  x(t) = p* − (p* − p) e^(−t/T) with T = c/K = (p* − p)/v (then K x + c ẋ stays F_cmd).
  The law measures K̂ as the slope of the load cell over the travel between 40 % of the
  command and the switch (at constant speed the damper's share cancels out of it), takes
  p* = p_c + F_cmd/K̂ from the contact travel p_c (the last travel at which the load cell
  read below ``contact_force``, 0.5 N), and T = (p* − p)/v from the speed at the switch
  (clamped to [1, 200] ms). The switch comes ``lead`` (s) of force rise early, e ≤ K̂ v
  lead, for the sampling's delay.
* Along that path a position servo (the envelope's Kp, Kd, with the path's speed fed
  forward) runs with the drive's own feed-forward: the static voltage R F/(N Km) that
  holds the force, and the voltage for the path's speed and deceleration,
  (V/v_max) ẋ_ref (1 − τ/T), with τ = (J R + B L)/(B R + Km Kb) = 14.7 ms the current's
  slow pole (:func:`~pso_mujoco.control.servo.inner_loop_gains`'s τ). On the hard pad the
  deceleration this asks for (K v/c ≈ 5.5 m/s²) is nearly the drive's most (full reverse,
  about 6 m/s² from top speed): that feed-forward saturates, the brake.
* An integral of the error walks p* on (p* += h e/(K̂ T_hold)), for the sponge's
  stiffening and the contact's compliance.

Measured on the MuJoCo plant with ideal sensors (``tests/test_baselines.py`` holds it to
a stated factor): ISE / floor 1.05 on the soft object (its spring pushes the screw back
and slows the jaw 7 % at 10 N, which the floor does not count), 1.01 on nominal, 1.08 on
hard (the brake's 10 ms), 1.11 on the sponge (whose floor uses its small-strain
stiffness). Parameters :data:`TIME_OPTIMAL_SPACE` (``lead``, ``hold``), given
(:data:`TIME_OPTIMAL_DEFAULT`), not tuned.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from pso_mujoco.control.protocol import LawContext, Signals, _check_params
from pso_mujoco.control.types import ParameterSpace
from pso_mujoco.model.params import TABLE_I, MotorParams, _require_positive

__all__ = [
    "PI_SPACE",
    "TIME_OPTIMAL_DEFAULT",
    "TIME_OPTIMAL_SPACE",
    "PIForce",
    "PIParams",
    "TimeOptimal",
    "TimeOptimalParams",
]


# --- PI force law --------------------------------------------------------------------------
@dataclass(frozen=True)
class PIParams:
    """PI force-law gains: kp in V/N, ki in V/(N·s)."""

    kp: float
    ki: float

    def __post_init__(self) -> None:
        for name in ("kp", "ki"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"PIParams.{name} must be finite and > 0, got {value!r}")

    @classmethod
    def from_array(cls, values) -> PIParams:
        kp, ki = (float(v) for v in values)
        return cls(kp=kp, ki=ki)

    def as_tuple(self) -> tuple[float, float]:
        return (self.kp, self.ki)


#: kp ∈ [0.01, 100] V/N (100 V/N: 0.24 N of error saturates the 24 V drive), ki ∈ [0.01, 1000]
#: V/(N·s).
PI_SPACE = ParameterSpace(names=("kp", "ki"), units=("V/N", "V/(N·s)"), lower=(0.01, 0.01),
                          upper=(100.0, 1000.0), type=PIParams)


class _ScalarPI:
    """u = kp e + ki ∫e dt inside the band; the integral starts at 0 on each entry."""

    __slots__ = ("h", "kp", "ki", "integral", "active")

    def __init__(self, context: LawContext) -> None:
        self.h = context.period
        self.kp = self.ki = 1.0
        self.reset()

    def set_params(self, values) -> None:
        self.kp, self.ki = (float(v) for v in _check_params(values, 2, PI_SPACE.names))

    def reset(self) -> None:
        self.integral = 0.0
        self.active = False

    def update(self, s: Signals, active: bool) -> float:
        if not active:
            self.active = False
            return 0.0
        if not self.active:
            self.integral = 0.0
            self.active = True
        self.integral += s.error * self.h
        return self.kp * s.error + self.ki * self.integral

    def state(self) -> dict[str, float]:
        return {"integral": self.integral}


class _VectorPI:
    def __init__(self, context: LawContext, n: int) -> None:
        self.h = context.period
        self.gains = np.ones((n, 2))
        self.integral = np.zeros(n)
        self.active = np.zeros(n, dtype=bool)

    def set_params(self, values) -> None:
        self.gains[:] = _check_params(values, 2, PI_SPACE.names)

    def reset(self) -> None:
        self.integral[:] = 0.0
        self.active[:] = False

    def update(self, s: Signals, active: np.ndarray) -> np.ndarray:
        self.integral[active & ~self.active] = 0.0
        self.active[:] = active
        self.integral += np.where(active, s.error * self.h, 0.0)
        return self.gains[:, 0] * s.error + self.gains[:, 1] * self.integral

    def state(self) -> dict[str, np.ndarray]:
        return {"integral": self.integral.copy(), "active": self.active.copy()}

    def load_state(self, state: Mapping[str, np.ndarray]) -> None:
        for name, value in state.items():
            getattr(self, name)[:] = value


@dataclass(frozen=True)
class PIForce:
    """The PI force law inside the band (module doc); parameters :data:`PI_SPACE`."""

    parameters: ParameterSpace = PI_SPACE

    def scalar(self, context: LawContext) -> _ScalarPI:
        return _ScalarPI(context)

    def vector(self, context: LawContext, n: int) -> _VectorPI:
        return _VectorPI(context, n)


# --- time-optimal switching ----------------------------------------------------------------
@dataclass(frozen=True)
class TimeOptimalParams:
    """The switching reference's settings: ``lead`` (s) of force rise kept in hand for the
    loop's delays at the switch, ``hold`` (s) the time constant of the hold's integral."""

    lead: float
    hold: float

    def __post_init__(self) -> None:
        for name in ("lead", "hold"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"TimeOptimalParams.{name} must be finite and > 0, got "
                                 f"{value!r}")

    @classmethod
    def from_array(cls, values) -> TimeOptimalParams:
        lead, hold = (float(v) for v in values)
        return cls(lead=lead, hold=hold)

    def as_tuple(self) -> tuple[float, float]:
        return (self.lead, self.hold)


TIME_OPTIMAL_SPACE = ParameterSpace(names=("lead", "hold"), units=("s", "s"),
                                    lower=(1e-4, 1e-3), upper=(0.05, 1.0),
                                    type=TimeOptimalParams)
#: The given settings: 0.5 ms of lead (half the 1 ms control period, the sample-and-hold's
#: mean delay; before issue 23 also the sensors' one physics step, which the default interface
#: no longer has; measured then, 0.5 ms gave ISE / floor 1.08 on the hard object, 1 ms 1.08,
#: 2.5 ms 1.34), a 50 ms hold integral (slower than the 60 rad/s servo it moves).
TIME_OPTIMAL_DEFAULT = TimeOptimalParams(lead=5e-4, hold=0.05)

_IDLE, _APPROACH, _TRACK = 0, 1, 2  # the switching law's phases
_ANCHOR = 0.4  # share of the command at which the stiffness's first point is taken
_MIN_TRAVEL = 1e-5  # m: below this no stiffness is taken (_STIFF instead)
_STIFF = 1e4  # N/m: the stiffness assumed without a measurement
_T_MIN, _T_MAX = 1e-3, 0.2  # s: the bounds of the measured pad time constant c/K


@dataclass(frozen=True)
class _Drive:
    """What the switching law derives once from the motor and the context."""

    h: float  # s
    gear: float  # rad/m
    kp: float  # V/rad
    kd: float  # V·s/rad
    voltage: float  # V
    volts_per_speed: float  # V per m/s of free jaw speed: V / v_max
    tau: float  # s, the current's slow pole
    hold_per_newton: float  # V/N, static voltage per newton of jaw force: R/(N Km)

    @classmethod
    def make(cls, context: LawContext, motor: MotorParams) -> _Drive:
        damping = motor.speed_damping
        top_speed = motor.no_load_speed(context.supply_voltage) / context.gear
        return cls(h=context.period, gear=context.gear, kp=context.kp, kd=context.kd,
                   voltage=context.supply_voltage,
                   volts_per_speed=context.supply_voltage / top_speed,
                   tau=(motor.rotor_inertia * motor.resistance
                        + motor.viscous_friction * motor.inductance) / damping,
                   hold_per_newton=motor.resistance / (context.gear * motor.torque_constant))


class _ScalarTimeOptimal:
    __slots__ = ("d", "contact_force", "lead", "hold", "phase", "contact_travel",
                 "anchor_travel", "anchor_force", "anchored", "stiffness", "target", "reference",
                 "smoothing", "time_constant")

    def __init__(self, drive: _Drive, contact_force: float) -> None:
        self.d = drive
        self.contact_force = contact_force
        self.lead, self.hold = TIME_OPTIMAL_DEFAULT.as_tuple()
        self.reset()

    def set_params(self, values) -> None:
        self.lead, self.hold = (float(v) for v in _check_params(values, 2,
                                                                TIME_OPTIMAL_SPACE.names))

    def reset(self) -> None:
        self.phase = _IDLE
        self.contact_travel = 0.0  # m, the last travel with the load cell below contact_force
        self.anchor_travel = self.anchor_force = 0.0  # m, N: the stiffness's first point
        self.anchored = False
        self.stiffness = _STIFF  # N/m, K̂
        self.target = self.reference = 0.0  # m: p*, and the trajectory p_ref toward it
        self.smoothing = self.time_constant = 1.0  # per tick, s: the trajectory's

    def update(self, s: Signals, active: bool) -> float:
        d = self.d
        travel = s.angle / d.gear
        force = s.force
        if force < self.contact_force:
            self.contact_travel = travel
            self.anchored = False
        elif not self.anchored and s.command > 0.0 and force >= _ANCHOR * s.command:
            self.anchor_travel, self.anchor_force, self.anchored = travel, force, True
        run = travel - self.anchor_travel
        if self.anchored and run > _MIN_TRAVEL:
            stiffness = (force - self.anchor_force) / run
            self.stiffness = stiffness if stiffness > 1.0 else 1.0
        else:
            self.stiffness = _STIFF
        if not active:
            self.phase = _IDLE
            return 0.0
        speed = s.speed / d.gear
        k = self.stiffness
        if self.phase == _IDLE:
            self.phase = _APPROACH
        if self.phase == _APPROACH:
            if s.error > k * speed * self.lead:
                return d.voltage
            # The switch: stop where the spring alone holds the command, along the path on
            # which spring and pad damping together keep it (time constant c/K).
            self.phase = _TRACK
            self.target = self.contact_travel + s.command / k
            ahead = self.target - travel
            constant = ahead / speed if speed > 0.0 else _T_MIN
            constant = _T_MIN if constant < _T_MIN else (_T_MAX if constant > _T_MAX else constant)
            self.time_constant = constant
            self.smoothing = d.h / (constant + d.h)
            self.reference = travel
        else:
            self.target += d.h * s.error / (k * self.hold)
        self.reference += self.smoothing * (self.target - self.reference)
        rate = (self.target - self.reference) / self.time_constant
        return (d.hold_per_newton * force
                + d.volts_per_speed * rate * (1.0 - d.tau / self.time_constant)
                + d.kp * (d.gear * self.reference - s.angle) + d.kd * (d.gear * rate - s.speed))

    def state(self) -> dict[str, float]:
        return {name: float(getattr(self, name)) for name in _VectorTimeOptimal._STATE}


class _VectorTimeOptimal:
    _STATE = ("phase", "contact_travel", "anchor_travel", "anchor_force", "anchored",
              "stiffness", "target", "reference", "smoothing", "time_constant")

    def __init__(self, drive: _Drive, contact_force: float, n: int) -> None:
        self.d = drive
        self.contact_force = contact_force
        self.params = np.tile(np.array(TIME_OPTIMAL_DEFAULT.as_tuple()), (n, 1))
        z = np.zeros
        self.phase = z(n, dtype=np.int8)
        self.anchored = z(n, dtype=bool)
        self.contact_travel, self.anchor_travel, self.anchor_force = z(n), z(n), z(n)
        self.stiffness, self.target, self.reference = np.full(n, _STIFF), z(n), z(n)
        self.smoothing, self.time_constant = np.ones(n), np.ones(n)

    def set_params(self, values) -> None:
        self.params[:] = _check_params(values, 2, TIME_OPTIMAL_SPACE.names)

    def reset(self) -> None:
        self.phase[:] = _IDLE
        self.anchored[:] = False
        for name in ("contact_travel", "anchor_travel", "anchor_force", "target", "reference"):
            getattr(self, name)[:] = 0.0
        self.stiffness[:] = _STIFF
        self.smoothing[:] = self.time_constant[:] = 1.0

    def update(self, s: Signals, active: np.ndarray) -> np.ndarray:
        d = self.d
        lead, hold = self.params.T
        travel = s.angle / d.gear
        force = np.broadcast_to(s.force, travel.shape)
        command = np.broadcast_to(s.command, travel.shape)
        below = force < self.contact_force
        self.contact_travel[:] = np.where(below, travel, self.contact_travel)
        anchor = ~below & ~self.anchored & (command > 0.0) & (force >= _ANCHOR * command)
        self.anchor_travel[:] = np.where(anchor, travel, self.anchor_travel)
        self.anchor_force[:] = np.where(anchor, force, self.anchor_force)
        self.anchored[:] = ~below & (self.anchored | anchor)
        run = travel - self.anchor_travel
        measured = self.anchored & (run > _MIN_TRAVEL)
        stiffness = (force - self.anchor_force) / np.where(measured, run, 1.0)
        self.stiffness[:] = np.where(measured, np.maximum(stiffness, 1.0), _STIFF)
        k = self.stiffness
        speed = s.speed / d.gear
        phase = np.where(active, np.where(self.phase == _IDLE, _APPROACH, self.phase), _IDLE)
        approach = phase == _APPROACH
        accelerate = approach & (s.error > k * speed * lead)
        switch = approach & ~accelerate
        tracking = (phase == _TRACK) & active
        target = np.where(switch, self.contact_travel + command / k, self.target)
        ahead = target - travel
        constant = np.where(speed > 0.0, ahead / np.where(speed > 0.0, speed, 1.0), _T_MIN)
        constant = np.minimum(np.maximum(constant, _T_MIN), _T_MAX)
        self.time_constant[:] = np.where(switch, constant, self.time_constant)
        self.smoothing[:] = np.where(switch, d.h / (constant + d.h), self.smoothing)
        self.reference[:] = np.where(switch, travel, self.reference)
        self.target[:] = np.where(tracking, target + d.h * s.error / (k * hold), target)
        follow = switch | tracking
        self.reference[:] = np.where(follow, self.reference
                                     + self.smoothing * (self.target - self.reference),
                                     self.reference)
        self.phase[:] = np.where(switch, _TRACK, phase)
        rate = (self.target - self.reference) / self.time_constant
        servo = (d.hold_per_newton * force
                 + d.volts_per_speed * rate * (1.0 - d.tau / self.time_constant)
                 + d.kp * (d.gear * self.reference - s.angle) + d.kd * (d.gear * rate - s.speed))
        return np.where(accelerate, d.voltage, np.where(follow, servo, 0.0))

    def state(self) -> dict[str, np.ndarray]:
        return {name: getattr(self, name).copy() for name in self._STATE}

    def load_state(self, state: Mapping[str, np.ndarray]) -> None:
        for name, value in state.items():
            getattr(self, name)[:] = value


@dataclass(frozen=True)
class TimeOptimal:
    """The time-optimal switching reference (module doc): full voltage, then a servo along
    the path that holds the force at the command, then the hold. ``motor`` gives the drive's
    top speed, its current's pole and the holding voltage; ``contact_force`` (N) is the
    reading below which the load cell counts as out of contact."""

    motor: MotorParams = TABLE_I
    contact_force: float = 0.5  # N
    parameters: ParameterSpace = TIME_OPTIMAL_SPACE

    def __post_init__(self) -> None:
        _require_positive("TimeOptimal.contact_force", self.contact_force, "N")

    def scalar(self, context: LawContext) -> _ScalarTimeOptimal:
        return _ScalarTimeOptimal(_Drive.make(context, self.motor), self.contact_force)

    def vector(self, context: LawContext, n: int) -> _VectorTimeOptimal:
        return _VectorTimeOptimal(_Drive.make(context, self.motor), self.contact_force, n)
