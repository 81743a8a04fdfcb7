"""The paper's hybrid force controller: bang-bang outside the error band, a law inside.

The envelope (:class:`HybridForceController`, its scalar fast path
:class:`ScalarHybridForceController`, their settings :class:`ControllerConfig`) around a
control law (:mod:`pso_mujoco.control.protocol`; the paper's :class:`~pso_mujoco.control.
impedance.Impedance` by default), and the named controllers (:data:`CONTROLLERS`).

Pure numpy, no mujoco: every law works on arrays of shape ``(n,)``, one entry
per simulation, so the same code drives one plant (n = 1, inside
``mjcb_control``) or a whole swarm (between ``mujoco.batch`` calls). All state
lives in preallocated arrays that are updated in place: a control tick
allocates nothing.

Signals, per control tick of period h (s):

* ``e = F_command − F_measured`` (N), the force error;
* ``θ``, the encoder angle (rad); the jaw travel is ``p = θ / N`` with N the
  screw gear (rad/m).

**Bang-bang (paper, Sec. IV)**, in the paper's order::

    IF e > E_U: u = +V   ELSE IF e < E_L: u = −V   ELSE: impedance

**Position mode.** Where ``force_mode`` is False the servo tracks
``position_target`` (m); the grip cycle uses it to open the jaw.

**Load-cell plausibility.** The plant bounds how fast the true force can climb: a
reading more than ``force_rate_bound`` (N per control period, :func:`force_rise_bound`)
(times the ticks since the last accepted one) above the ceiling, the highest reading
accepted since :meth:`~HybridForceController.reset`, is a glitch: the tick uses the last
accepted reading in its place, counts it (``glitches``) and cannot trip on it. At most
``glitch_hold`` readings in a row are held over; the next one is accepted as it is, so a
persistent rise is real and trips. Falls are never held: losing contact drops the true
force at once, and a held-over high reading could only push the controller away from
the object. The ceiling, not the last reading, is the reference, so that the return
after a fall (contact made again, a zero reading gone, the one-sample contact dropout
MuJoCo gives under bang-bang) is plausible too: the true force cannot climb past its
earlier peak faster than the plant allows. After :meth:`~HybridForceController.reset`
and :meth:`~HybridForceController.rearm` (the evaluators' object swap: the force steps
with the stiffness) the next ``glitch_hold`` readings are accepted as they are, the
ceiling their peak. A non-finite reading is never a glitch (it latches ``diverged``).

**Safety.** A measured force above ``force_limit`` cuts the drive (u = 0) and
latches ``tripped`` until :meth:`HybridForceController.clear_trip`. A non-finite
reading (force or angle: a broken sensor) or a non-finite output cuts the drive
too and latches ``diverged``: the tick goes on with the last finite reading in
its place, so the state stays finite, and the output is 0 V. The output is then
finite for every finite input, and for non-finite ones (tests/test_properties.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from pso_mujoco.control.baselines import TIME_OPTIMAL_DEFAULT, PIForce, TimeOptimal
from pso_mujoco.control.impedance import Impedance
from pso_mujoco.control.protocol import ControlLaw, LawContext, Signals
from pso_mujoco.control.servo import _smoothing, inner_loop_gains, servo_gains, servo_voltage
from pso_mujoco.control.types import NOMINAL_OPTIMUM, Params
from pso_mujoco.model.params import (
    DEFAULT_DRIVE,
    LOAD_CELL_RATING_N,
    MOVING_MASS,
    OBJECTS,
    TABLE_I,
    DriveParams,
    MotorParams,
    ObjectParams,
    ServoParams,
    _require_positive,
)

__all__ = [
    "CONTROLLERS",
    "ControllerConfig",
    "ControllerPreset",
    "FORCE_RISE_MARGIN",
    "GLITCH_HOLD",
    "HybridForceController",
    "ScalarHybridForceController",
    "bang_bang",
    "force_rise_bound",
    "plant_force_rise_bound",
]

_DEFAULT_KP, _DEFAULT_KD = inner_loop_gains()  # the paper's servo (control.servo)


# --- load-cell plausibility ----------------------------------------------------------------
#: The safety factor of :func:`force_rise_bound` on the plant's own rise.
FORCE_RISE_MARGIN = 2.0
#: Load-cell readings held over as glitches at most in a row (5 ms at 1 kHz): the next one
#: is accepted as it is. A single-sample spike (the spike fault's default) is one.
GLITCH_HOLD = 5


def force_rise_bound(stiffness: float, damping: float, jaw_speed: float, period: float,
                     margin: float = FORCE_RISE_MARGIN) -> float:
    """N: the most the true load-cell force can climb in one control period, times ``margin``.

    ``margin · (K·v·h + c·v)``: the spring (``stiffness`` K, N/m) squeezed at the no-load
    jaw speed v (m/s) for one period h (s), plus the pad's damper (``damping`` c, N·s/m)
    taking up the full jaw speed at once (the jaw striking the pad). The drive cannot close
    faster than v (the motor's poles are real: no overshoot of the no-load speed). At 24 V
    (v = 46.6 mm/s), h = 1 ms, margin 2:

    ========  ======  =========  =======  =======  ==========
    object    K N/m   c N·s/m    K·v·h N  c·v N    bound N
    ========  ======  =========  =======  =======  ==========
    soft      200     8.0        0.0093   0.373    0.764
    nominal   1000    17.9       0.0466   0.834    1.76
    hard      5000    40.0       0.233    1.864    4.19
    sponge    596     0          0.0278   0        0.0556
    ========  ======  =========  =======  =======  ==========

    Measured (tests/test_load_cell_plausibility.py), the true reading's largest climb
    above its running peak in ordinary grips is the jaw striking the pad: 0.80 N on soft
    (more than soft's own row: the 20 g pad brought to jaw speed through the 2 ms contact
    adds about m·v/τ = 0.47 N), 1.00 N nominal, 1.30 N hard, 0.34 N sponge. Hence
    :func:`plant_force_rise_bound` never goes below the hardest built-in object's row.
    (Over the *last* reading the climb reaches 10 N: under bang-bang MuJoCo's contact
    drops out for one sample and comes back; hence the check's reference is the peak.)
    On a plant whose gear is 1 (angle as position) K is in N/rad and v in rad/s.
    """
    for name, value, unit in (("stiffness", stiffness, "N/m"), ("damping", damping, "N·s/m")):
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"force_rise_bound: {name} must be finite and >= 0 ({unit}), "
                             f"got {value!r}")
    _require_positive("force_rise_bound: jaw_speed", jaw_speed, "m/s")
    _require_positive("force_rise_bound: period", period, "s")
    _require_positive("force_rise_bound: margin", margin)
    return margin * (stiffness * jaw_speed * period + damping * jaw_speed)


def plant_force_rise_bound(motor: MotorParams = TABLE_I, drive: DriveParams = DEFAULT_DRIVE,
                           *, period: float = 1e-3, objects: tuple[ObjectParams, ...] = (),
                           margin: float = FORCE_RISE_MARGIN) -> float:
    """N per control period: :func:`force_rise_bound` for the stiffest object a run can see.

    The largest over the built-in spring objects (hard: 4.19 N on the paper's gripper at
    1 ms) and ``objects`` (those that declare a stiffness: a user object without one, or
    the flex sponge at its small-strain estimate, never raise it), at ``drive``'s no-load
    jaw speed with ``motor``. The built-ins stay in, so that a swap to any of them, and the
    impact of the jaw on a light pad (:func:`force_rise_bound`), is covered.
    """
    speed = drive.jaw_speed(motor)
    candidates = [obj for obj in OBJECTS.values() if obj.kind == "spring"]
    candidates += [obj for obj in objects if math.isfinite(obj.rise_stiffness)]
    return max(force_rise_bound(obj.rise_stiffness, obj.damping, speed, period, margin)
               for obj in candidates)


@dataclass(frozen=True)
class ControllerConfig:
    """Settings of the hybrid controller's envelope (the paper's values where it gives them).

    The screw's gear is not here: it is the plant's (the compiled model's actuator gear),
    given to the controller by the evaluator that runs it.
    """

    control_period: float = 1e-3  # s: 1 kHz, 15 samples per electrical time constant
    supply_voltage: float = DEFAULT_DRIVE.supply_voltage  # V, bang-bang ±V and the clamp
    error_upper: float = 2.0  # N, E_U (paper, Sec. V)
    error_lower: float = -2.0  # N, E_L (paper, Sec. V)
    bang_bang: bool = True  # False: the pure-impedance baseline
    kp: float = _DEFAULT_KP  # V/rad, servo: 60 rad/s, ζ 0.8 (inner_loop_gains)
    kd: float = _DEFAULT_KD  # V·s/rad
    velocity_cutoff: float = 100.0  # Hz, low-pass on the encoder's difference
    force_limit: float = LOAD_CELL_RATING_N  # N, drive cut above this (load-cell rating)
    # N per control period: a reading this far above the highest accepted one (per tick
    # since the last accepted) is a glitch, held over (module docstring). None: the paper's
    # gripper's, plant_force_rise_bound() at this control_period (4.19 N at 1 ms: the hard
    # object); for_plant() derives it for a plant and its objects; inf: no check.
    force_rate_bound: float | None = None
    glitch_hold: int = GLITCH_HOLD  # readings held over at most in a row, then accepted

    def __post_init__(self) -> None:
        for name, unit in (("control_period", "s"), ("supply_voltage", "V"),
                           ("velocity_cutoff", "Hz"), ("force_limit", "N")):
            _require_positive(f"ControllerConfig.{name}", getattr(self, name), unit)
        if self.force_rate_bound is None:
            object.__setattr__(self, "force_rate_bound",
                               plant_force_rise_bound(period=self.control_period))
        bound = self.force_rate_bound
        if not (isinstance(bound, (int, float)) and not isinstance(bound, bool) and bound > 0):
            raise ValueError(f"ControllerConfig.force_rate_bound must be > 0 (N per control "
                             f"period; inf: no check), got {bound!r}")
        object.__setattr__(self, "force_rate_bound", float(bound))
        hold = self.glitch_hold
        if not (isinstance(hold, int) and not isinstance(hold, bool) and hold >= 1):
            raise ValueError(f"ControllerConfig.glitch_hold must be an int >= 1 (readings), "
                             f"got {hold!r}")
        if not (math.isfinite(self.kp) and self.kp >= 0):
            raise ValueError(f"ControllerConfig.kp must be finite and >= 0, got {self.kp!r}")
        # Kd < 0 is a servo that takes back some of the motor's own back-EMF damping
        # (pso_mujoco.control.servo): finite is all it needs.
        if not math.isfinite(self.kd):
            raise ValueError(f"ControllerConfig.kd must be finite, got {self.kd!r}")
        if not (math.isfinite(self.error_lower) and math.isfinite(self.error_upper)
                and self.error_lower < 0 < self.error_upper):
            raise ValueError(
                "ControllerConfig error band must satisfy error_lower < 0 < error_upper, got "
                f"error_lower={self.error_lower!r}, error_upper={self.error_upper!r}"
            )

    @classmethod
    def for_plant(cls, motor: MotorParams, drive: DriveParams, *,
                  objects: tuple[ObjectParams, ...] = (), servo: ServoParams | None = None,
                  moving_mass: float = MOVING_MASS, **settings) -> ControllerConfig:
        """The settings for a plant: servo gains from its motor and drive (:func:`servo_gains`;
        ``servo``: a plant file's [servo]), ±V from its drive, the load-cell plausibility
        bound from its jaw speed and the ``objects`` the run can see
        (:func:`plant_force_rise_bound`); ``settings``: any other field.
        ``for_plant(TABLE_I, DEFAULT_DRIVE)`` is ``ControllerConfig()``. A ValueError where
        the servo cannot be placed."""
        period = settings.get("control_period", cls.control_period)
        kp, kd = servo_gains(motor, drive, control_period=period, servo=servo,
                             moving_mass=moving_mass,
                             velocity_cutoff=settings.get("velocity_cutoff",
                                                          cls.velocity_cutoff))
        if settings.get("force_rate_bound") is None:
            settings["force_rate_bound"] = plant_force_rise_bound(
                motor, drive, period=period, objects=tuple(objects))
        return cls(kp=kp, kd=kd, supply_voltage=drive.supply_voltage, **settings)

    @classmethod
    def for_spec(cls, spec, *, objects: tuple[ObjectParams, ...] = (),
                 **settings) -> ControllerConfig:
        """:meth:`for_plant` for a plant file's whole rig (a
        :class:`~pso_mujoco.model.plantfile.PlantSpec`): its motor, drive and ``[servo]``,
        and its ``[rig]``'s control rate, force band, moving mass and force limit (the load
        cell's rating over its safety factor). ``for_spec(PlantSpec())`` is
        ``ControllerConfig()``; ``settings`` override any field."""
        rig = spec.rig
        base = dict(control_period=rig.control_period, force_limit=rig.force_limit,
                    error_upper=rig.force_band, error_lower=-rig.force_band)
        base.update(settings)
        return cls.for_plant(spec.motor, spec.drive, objects=objects, servo=spec.servo,
                             moving_mass=rig.moving_mass, **base)


def bang_bang(error: np.ndarray, *, lower: float, upper: float, voltage: float) -> np.ndarray:
    """The paper's bang-bang law, with 0 where the error is inside [lower, upper].

    IF error > upper: +V, ELSE IF error < lower: −V, ELSE (band): 0 here, the
    impedance controller's output in :class:`HybridForceController`.
    """
    error = np.asarray(error, dtype=float)
    return np.where(error > upper, voltage, np.where(error < lower, -voltage, 0.0))


_isfinite = math.isfinite  # bound once: the scalar tick is the in-step hot path



def _context(config: ControllerConfig, gear: float) -> LawContext:
    _require_positive("gear", gear, "rad/m")
    return LawContext(period=config.control_period, gear=float(gear), kp=config.kp,
                      kd=config.kd, supply_voltage=config.supply_voltage)


# --- the envelope ------------------------------------------------------------------------
class HybridForceController:
    """The hybrid controller for ``n`` simulations at once (arrays of shape (n,)).

    The reference implementation, and the one :mod:`pso_mujoco.evaluate.batch` steps.
    :class:`ScalarHybridForceController` is its fast path for one plant inside
    ``mjcb_control``; tests hold the two to the same outputs. ``gear`` (rad/m) is the
    plant's screw; ``law`` acts inside the band (default: the indirect impedance).
    """

    def __init__(self, *, gear: float, config: ControllerConfig = ControllerConfig(),
                 law: ControlLaw = Impedance(), n: int = 1) -> None:
        if not (isinstance(n, int) and n >= 1):
            raise ValueError(f"n (number of simulations) must be an int >= 1, got {n!r}")
        self.config = config
        self.gear = float(gear)
        self.n = n
        self.parameters = law.parameters
        self.law = law.vector(_context(config, gear), n)
        self._a_velocity = _smoothing(config.velocity_cutoff, config.control_period)
        z = np.zeros
        # Commands.
        self.force_mode = np.ones(n, dtype=bool)  # False: position servo to position_target
        self.position_target = z(n)  # m
        # State.
        self.in_band = z(n, dtype=bool)  # the law active (False: bang-bang or position)
        self.tripped = z(n, dtype=bool)
        self.diverged = z(n, dtype=bool)  # a non-finite reading or output: drive cut
        self.speed = z(n)  # rad/s, filtered encoder speed ω̂
        self.last_angle = z(n)  # rad
        self.error = z(n)  # N, the last force error
        self.voltage = z(n)  # V, the output
        # Load-cell plausibility (module docstring).
        self.accepted = z(n)  # N, the last accepted reading (the hold-over value)
        self.ceiling = np.full(n, np.nan)  # N, highest accepted since reset (nan: none yet)
        self.held = z(n, dtype=np.int64)  # readings held over in a row
        self.glitch = z(n, dtype=bool)  # this tick's reading was held over
        self.glitches = z(n, dtype=np.int64)  # readings held over since reset
        self.arming = np.full(n, config.glitch_hold, dtype=np.int64)  # readings still
        # accepted unchecked (after reset or rearm)
        self._signals = Signals(z(n))

    _STATE = ("force_mode", "position_target", "in_band", "tripped", "diverged", "speed",
              "last_angle", "error", "voltage", "accepted", "ceiling", "held", "glitch",
              "glitches", "arming")

    # --- setup -----------------------------------------------------------------------
    def set_params(self, values) -> None:
        """The law's parameters: shape (dims,) for every simulation, or (n, dims)."""
        self.law.set_params(values)

    def reset(self, angle) -> None:
        """Start from rest at encoder ``angle`` (rad): filters settled, no law state."""
        self.last_angle[:] = angle
        for array in (self.speed, self.error, self.voltage, self.accepted):
            array[:] = 0.0
        self.in_band[:] = False
        self.tripped[:] = False
        self.diverged[:] = False
        self.ceiling[:] = np.nan
        self.held[:] = 0
        self.glitch[:] = False
        self.glitches[:] = 0
        self.arming[:] = self.config.glitch_hold
        self.law.reset()

    def clear_trip(self) -> None:
        """Clear the force-limit trip and the divergence latch (the drive may run again)."""
        self.tripped[:] = False
        self.diverged[:] = False

    def rearm(self) -> None:
        """Accept the next ``glitch_hold`` load-cell readings as they are: the object was
        swapped (its force steps with the stiffness, faster than any plant climbs)."""
        self.arming[:] = self.config.glitch_hold
        self.held[:] = 0

    def state(self) -> dict[str, np.ndarray]:
        """Envelope and law state (copies): what :meth:`load_state` restores."""
        state = {name: getattr(self, name).copy() for name in self._STATE}
        state.update({f"law.{name}": value for name, value in self.law.state().items()})
        return state

    def load_state(self, state: Mapping[str, np.ndarray]) -> None:
        law = {}
        for name, value in state.items():
            if name.startswith("law."):
                law[name[4:]] = value
            else:
                getattr(self, name)[:] = value
        self.law.load_state(law)

    # --- one control tick --------------------------------------------------------------
    def update(self, force_command, force, angle) -> np.ndarray:
        """One tick: sampled force (N) and encoder angle (rad) in, voltage (V) out.

        Returns ``self.voltage`` (updated in place).
        """
        cfg, h = self.config, self.config.control_period
        angle = np.broadcast_to(np.asarray(angle, dtype=float), (self.n,))
        force = np.broadcast_to(np.asarray(force, dtype=float), (self.n,))
        finite_angle, finite_force = np.isfinite(angle), np.isfinite(force)
        if not (finite_angle.all() and finite_force.all()):
            # A broken reading: latch, and tick on the last finite values (state stays finite).
            self.diverged |= ~(finite_angle & finite_force)
            angle = np.where(finite_angle, angle, self.last_angle)
            force = np.where(finite_force, force, force_command - self.error)
        # Plausibility: a finite reading too far above the ceiling is held over (a nan
        # ceiling, nothing accepted yet, compares False: the reading is accepted).
        held, arming = self.held, self.arming
        glitch = ((force > self.ceiling + cfg.force_rate_bound * (held + 1))
                  & (held < cfg.glitch_hold) & (arming == 0) & finite_force)
        accept = finite_force & ~glitch
        self.glitch[:] = glitch
        if glitch.any():
            self.glitches += glitch
            force = np.where(glitch, self.accepted, force)
        held[:] = np.where(glitch, held + 1, np.where(accept, 0, held))
        arming[:] = np.where(accept & (arming > 0), arming - 1, arming)
        self.accepted[:] = np.where(accept, force, self.accepted)
        self.ceiling[:] = np.where(accept & ~(force <= self.ceiling), force, self.ceiling)
        # Encoder speed: backward difference through a low-pass filter.
        self.speed += self._a_velocity * ((angle - self.last_angle) / h - self.speed)
        self.last_angle[:] = angle
        error = force_command - force
        self.error[:] = error
        # Mode, in the paper's order: e > E_U → +V, else e < E_L → −V, else the law.
        above = error > cfg.error_upper
        below = error < cfg.error_lower
        band = self.force_mode & ~(above | below) if cfg.bang_bang else self.force_mode.copy()
        s = self._signals
        s.command, s.force, s.error, s.angle, s.speed = force_command, force, error, angle, \
            self.speed
        inside = self.law.update(s, band)
        self.in_band[:] = band
        position = servo_voltage(cfg.kp, cfg.kd, self.gear, self.position_target, 0.0, angle,
                                 self.speed)
        out = np.where(band, inside, position)
        if cfg.bang_bang:
            out = np.where(self.force_mode & above, cfg.supply_voltage, out)
            out = np.where(self.force_mode & below, -cfg.supply_voltage, out)
        np.clip(out, -cfg.supply_voltage, cfg.supply_voltage, out=self.voltage)
        # Safety: cut the drive above the force limit, or on a non-finite output (inf − inf
        # of extreme readings), and keep it cut.
        self.tripped |= force > cfg.force_limit
        self.diverged |= np.isnan(self.voltage)
        self.voltage[self.tripped | self.diverged] = 0.0
        return self.voltage


class ScalarHybridForceController:
    """:class:`HybridForceController` for one plant, on Python floats.

    The fast path inside ``mjcb_control``: a numpy call costs about a
    microsecond whatever the array's size, and a tick is some fifty of them;
    on floats the tick costs a few microseconds. Same laws (the functions
    above), same state, same outputs (tests/test_control.py).
    """

    __slots__ = ("config", "gear", "parameters", "law", "_a_velocity", "_signals",
                 "force_mode", "position_target", "in_band", "tripped", "diverged", "speed",
                 "last_angle", "error", "voltage", "accepted", "ceiling", "held", "glitch",
                 "glitches", "arming")

    def __init__(self, *, gear: float, config: ControllerConfig = ControllerConfig(),
                 law: ControlLaw = Impedance()) -> None:
        self.config = config
        self.gear = float(gear)
        self.parameters = law.parameters
        self.law = law.scalar(_context(config, gear))
        self._a_velocity = _smoothing(config.velocity_cutoff, config.control_period)
        self._signals = Signals()
        self.force_mode = True
        self.position_target = 0.0
        self.reset(0.0)

    def set_params(self, values) -> None:
        """The law's parameters, in the order of its ParameterSpace."""
        self.law.set_params(values)

    def reset(self, angle: float) -> None:
        self.last_angle = float(angle)
        self.speed = self.error = self.voltage = self.accepted = 0.0
        self.in_band = self.tripped = self.diverged = self.glitch = False
        self.ceiling = math.nan
        self.held = self.glitches = 0
        self.arming = self.config.glitch_hold
        self.law.reset()

    def clear_trip(self) -> None:
        """Clear the force-limit trip and the divergence latch (the drive may run again)."""
        self.tripped = self.diverged = False

    def rearm(self) -> None:
        """Accept the next ``glitch_hold`` readings as they are (see the vectorised form)."""
        self.arming = self.config.glitch_hold
        self.held = 0

    def update(self, force_command: float, force: float, angle: float) -> float:
        cfg = self.config
        h = cfg.control_period
        finite_force = _isfinite(force)
        if not (finite_force and _isfinite(angle)):
            # A broken reading: latch, and tick on the last finite values (state stays finite).
            self.diverged = True
            if not _isfinite(angle):
                angle = self.last_angle
            if not finite_force:
                force = force_command - self.error
        # Plausibility (as the vectorised reference; a nan ceiling compares False).
        self.glitch = False
        if finite_force:
            held = self.held
            if (force > self.ceiling + cfg.force_rate_bound * (held + 1)
                    and held < cfg.glitch_hold and not self.arming):
                self.glitch = True
                self.glitches += 1
                self.held = held + 1
                force = self.accepted
            else:
                self.held = 0
                self.accepted = force
                if not force <= self.ceiling:
                    self.ceiling = force
                if self.arming:
                    self.arming -= 1
        self.speed += self._a_velocity * ((angle - self.last_angle) / h - self.speed)
        self.last_angle = angle
        error = force_command - force
        self.error = error
        above = error > cfg.error_upper
        below = error < cfg.error_lower
        band = self.force_mode and not (cfg.bang_bang and (above or below))
        s = self._signals
        s.command = force_command
        s.force = force
        s.error = error
        s.angle = angle
        s.speed = self.speed
        inside = self.law.update(s, band)
        self.in_band = band
        if band:
            out = inside
        elif self.force_mode:  # bang-bang (band is False only through above or below)
            out = cfg.supply_voltage if above else -cfg.supply_voltage
        else:
            out = servo_voltage(cfg.kp, cfg.kd, self.gear, self.position_target, 0.0, angle,
                                self.speed)
        limit = cfg.supply_voltage
        out = limit if out > limit else (-limit if out < -limit else out)
        if force > cfg.force_limit:
            self.tripped = True
        if out != out:  # nan: inf − inf of extreme readings
            self.diverged = True
        if self.tripped or self.diverged:
            out = 0.0
        self.voltage = out
        return out


# --- the named controllers: the one registry of the job, the command lines and the studies ---
@dataclass(frozen=True)
class ControllerPreset:
    """A named controller: a law, with or without the bang-bang envelope, tuned or given.

    The one type of a controller everywhere (the job, ``grip.py --controller``, a study's
    grid): a preset of :data:`CONTROLLERS`, or a user's law made one by
    :func:`pso_mujoco.control.userlaw.resolve_controller`.
    """

    name: str
    law: ControlLaw
    bang_bang: bool  # the bang-bang envelope outside the error band
    tuned: bool  # False: the non-adaptive controller, its parameters given and never tuned
    description: str
    given: Params | None = None  # the parameters of a controller that is not tuned
    # The law on a plant with its own motor (None: ``law`` whatever the motor): the
    # time-optimal reference's feed-forward is the motor's (top speed, pole, holding volts).
    for_motor: Callable[[MotorParams], ControlLaw] | None = None
    # A user's law: its class, repr and source's hash (userlaw.law_identity), part of a
    # study run's key (None for the presets: their keys as before).
    identity: dict | None = None

    def __post_init__(self) -> None:
        if not self.tuned and self.given is None:
            raise ValueError(f"controller {self.name!r} is not tuned: give its parameters")

    def law_for(self, motor: MotorParams) -> ControlLaw:
        """The law to run on a plant with ``motor`` (``law`` itself on the paper's)."""
        if self.for_motor is None:
            return self.law
        return self.for_motor(motor)

    def as_dict(self) -> dict:
        """What identifies it in a study run's key: its law (repr), envelope, parameters."""
        out = {"name": self.name, "law": repr(self.law), "bang_bang": self.bang_bang,
               "tuned": self.tuned,
               "given": None if self.given is None else list(self.given.as_tuple())}
        if self.identity is not None:
            out["identity"] = self.identity
        return out


def _time_optimal(motor: MotorParams) -> ControlLaw:
    return TimeOptimal(motor=motor)


#: Every named controller, in its natural order: the job's and ``grip.py --controller``'s,
#: ``study.py --controllers``' and a study grid's.
#:
#: ==============  ===========================================================================
#: name            what
#: ==============  ===========================================================================
#: hybrid          bang-bang + the tuned impedance (the paper)
#: impedance       the tuned impedance without bang-bang
#: fixed           the hybrid with given (m, b, k) (the nominal optimum), never tuned
#: pi              bang-bang + a tuned PI force law (kp, ki)
#: time-optimal    bang-bang + the time-optimal switching reference, its settings given,
#:                 never tuned: the physical floor's witness
#: ==============  ===========================================================================
CONTROLLERS: dict[str, ControllerPreset] = {
    preset.name: preset for preset in (
        ControllerPreset(name="hybrid", law=Impedance(), bang_bang=True, tuned=True,
                         description="bang-bang + PSO-tuned impedance (the paper)"),
        ControllerPreset(name="impedance", law=Impedance(), bang_bang=False, tuned=True,
                         description="the same without bang-bang"),
        ControllerPreset(name="fixed", law=Impedance(), bang_bang=True, tuned=False,
                         given=NOMINAL_OPTIMUM,
                         description="no tuning: the hybrid controller with given (m, b, k)"),
        ControllerPreset(name="pi", law=PIForce(), bang_bang=True, tuned=True,
                         description="bang-bang + a tuned PI force law"),
        ControllerPreset(name="time-optimal", law=TimeOptimal(), bang_bang=True, tuned=False,
                         given=TIME_OPTIMAL_DEFAULT, for_motor=_time_optimal,
                         description="bang-bang + the time-optimal switching reference"),
    )
}
