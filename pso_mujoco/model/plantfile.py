"""A plant file: your own gripper's motor, drive, step, sensors and objects, in TOML.

One definition: :class:`PlantSpec`, a frozen description that resolves to the package's
:class:`~pso_mujoco.model.params.MotorParams`, :class:`~pso_mujoco.model.params.DriveParams`,
:class:`~pso_mujoco.model.params.SimParams` and
:class:`~pso_mujoco.model.params.ObjectParams`, and to the fields of
:class:`~pso_mujoco.control.sensors.SensorModel` (:data:`SENSOR_FIELDS`; this layer
cannot import the controller's). :func:`load_plant` reads a file and validates it once,
here: an unknown key (with "did you mean"), a wrong type, an unknown unit, a value out of
range or a missing required value is one ``ValueError`` line naming the file, the key and
what is allowed. ``PlantSpec()`` is the paper's plant, today's default, exactly.

Every dimensional value is a string with its unit, ``"30 mH"``, so that a datasheet's
number cannot be read in the wrong unit; :data:`UNITS` lists the units each quantity
takes. ``[motor]`` and ``[drive]`` are required, with every key they list but the
driver's current limit (``[drive] current_limit``) and motor heating (``[motor.thermal]``),
both off when left out; ``[simulation]``, ``[sensors]``, ``[screw]`` (the lead screw's
friction and backlash, :class:`~pso_mujoco.model.params.ScrewParams`), ``[servo]`` (the
inner servo's target or gains, :class:`~pso_mujoco.model.params.ServoParams`), ``[rig]``
(moving mass, stroke, load cell and safety factor, control rate, force command and band,
:class:`~pso_mujoco.model.params.RigParams`, the paper's by default) and
``[objects.NAME]`` are optional. :func:`plausibility` warns of valid but implausible plants;
:func:`format_key` writes a key as the reader reads it back (the one format definition).
docs/plant-file.md, "Your own gripper: the plant file", documents the format;
``examples/paper.toml`` is the default plant written out.

**The step rule.** The literal Euler current update needs 30 physics steps per electrical
time constant L/R (0.6 % error; docs/physics.md, "Design choices"), and the controller's 1 ms
period must be a whole number of steps. With no ``timestep`` the step is automatic: the
largest 1 ms / n (n whole) with at most L/R / 30, 0.5 ms for the paper's motor. A given
``timestep`` that breaks either rule is an error that says what is allowed.

Pure Python (``tomllib``, no mujoco): the command line reads a plant file before it
chooses MUJOCO_GL.
"""

from __future__ import annotations

import json
import math
import os
import re
import tomllib
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation

from pso_mujoco.model.params import (
    CONTACT_MODELS,
    DEFAULT_DRIVE,
    IDEAL_SCREW,
    MAX_BACKLASH,
    OBJECTS,
    PAPER_RIG,
    SPRING_CONTACT_TRAVEL,
    STROKE,
    TABLE_I,
    CurrentLimit,
    DriveParams,
    MotorParams,
    ObjectParams,
    RigParams,
    ScrewParams,
    ServoParams,
    SimParams,
    ThermalParams,
    _pad_damping,
    _unknown_name_message,
)

__all__ = [
    "CONTROL_PERIOD",
    "INTEGRATORS",
    "PlantSpec",
    "SENSOR_FIELDS",
    "STEPS_PER_ELECTRICAL_TIME_CONSTANT",
    "UNITS",
    "automatic_timestep",
    "MOTOR_KEYS",
    "format_key",
    "format_plant",
    "si_unit",
    "load_plant",
    "motor_value",
    "parse_plant",
    "plant_spec",
    "plausibility",
    "timestep_problem",
]

#: s, the controller's period (ControllerConfig.control_period, 1 kHz): the step divides it.
CONTROL_PERIOD = 1e-3

#: Physics steps per electrical time constant L/R the literal Euler current update needs
#: (0.6 % error on a current step; docs/physics.md, "Design choices").
STEPS_PER_ELECTRICAL_TIME_CONSTANT = 30

#: The integrators a plant file may name: MuJoCo's Euler (the default, docs/physics.md "Design
#: choices") and the two implicit ones. RK4 diverges on the reflected screw damping.
INTEGRATORS = ("euler", "implicitfast", "implicit")

#: The fields of SensorModel a plant file's [sensors] sets (tests check they are its fields).
SENSOR_FIELDS = ("force_noise", "force_cutoff", "encoder_counts")

#: m, the most a spring object may be squeezed: the jaw touches a spring pad at 10 mm of
#: travel and the carriage's end stop is at 100 mm.
MAX_SQUEEZE = 0.090

_EXACT = Decimal  # factors written as decimal strings convert exactly ("30 mH" -> 0.03)
_RPM = 2.0 * math.pi / 60.0  # rad/s per rpm

#: The units each quantity takes, with the factor to its SI unit (the first one listed).
UNITS: dict[str, dict[str, Decimal | float]] = {
    "resistance": {"ohm": _EXACT(1), "mohm": _EXACT("1e-3"), "kohm": _EXACT(1000)},
    "inductance": {"H": _EXACT(1), "mH": _EXACT("1e-3"), "uH": _EXACT("1e-6")},
    "torque_constant": {"N*m/A": _EXACT(1), "Nm/A": _EXACT(1), "mN*m/A": _EXACT("1e-3"),
                        "mNm/A": _EXACT("1e-3")},
    "back_emf_constant": {"V*s/rad": _EXACT(1), "V/(rad/s)": _EXACT(1),
                          "mV/rpm": 1e-3 / _RPM, "V/krpm": 1.0 / (1000.0 * _RPM)},
    "viscous_friction": {"N*m*s/rad": _EXACT(1), "N*m/(rad/s)": _EXACT(1),
                         "mN*m*s/rad": _EXACT("1e-3"), "uN*m*s/rad": _EXACT("1e-6")},
    "rotor_inertia": {"kg*m^2": _EXACT(1), "g*cm^2": _EXACT("1e-7")},
    "lead": {"m": _EXACT(1), "mm": _EXACT("1e-3"), "m/rev": _EXACT(1),
             "mm/rev": _EXACT("1e-3")},
    "voltage": {"V": _EXACT(1)},
    "current": {"A": _EXACT(1), "mA": _EXACT("1e-3")},
    "time": {"s": _EXACT(1), "ms": _EXACT("1e-3"), "us": _EXACT("1e-6")},
    "force": {"N": _EXACT(1), "mN": _EXACT("1e-3"), "kN": _EXACT(1000),
              "kgf": _EXACT("9.80665")},  # kgf: a load cell's rating in kg (standard g)
    "mass": {"kg": _EXACT(1), "g": _EXACT("1e-3")},
    "frequency": {"Hz": _EXACT(1), "kHz": _EXACT(1000)},
    "stiffness": {"N/m": _EXACT(1), "N/mm": _EXACT(1000)},
    "damping": {"N*s/m": _EXACT(1), "N*s/mm": _EXACT(1000)},
    "length": {"m": _EXACT(1), "mm": _EXACT("1e-3")},
    "backlash": {"m": _EXACT(1), "mm": _EXACT("1e-3"), "um": _EXACT("1e-6")},
    "angle": {"deg": math.pi / 180.0, "rad": _EXACT(1)},
    "fraction": {"%": _EXACT("0.01")},  # or a plain number: 0.35
    "angular_frequency": {"rad/s": _EXACT(1), "1/s": _EXACT(1), "Hz": 2.0 * math.pi,
                          "kHz": 2000.0 * math.pi},
    "servo_kp": {"V/rad": _EXACT(1), "mV/rad": _EXACT("1e-3")},
    "servo_kd": {"V*s/rad": _EXACT(1), "V/(rad/s)": _EXACT(1), "mV*s/rad": _EXACT("1e-3")},
}


@dataclass(frozen=True)
class _Key:
    """One key of a table: its quantity (a UNITS entry, "int", "str" or "choice"), the
    allowed range in SI (low exclusive unless ``zero``; ``high`` inclusive) and whether
    the table must give it."""

    quantity: str
    required: bool = True
    zero: bool = False  # 0 allowed (>= 0), else > 0
    high: float | None = None
    choices: tuple[str, ...] = ()
    low: float | None = None  # an exclusive lower bound in SI other than 0 (temperatures)


_MOTOR = {
    "resistance": _Key("resistance"),  # R
    "inductance": _Key("inductance"),  # L
    "torque_constant": _Key("torque_constant"),  # Km
    "back_emf_constant": _Key("back_emf_constant"),  # Kb
    "viscous_friction": _Key("viscous_friction"),  # B, on the rotor
    "rotor_inertia": _Key("rotor_inertia"),  # J
}
_DRIVE = {
    "lead": _Key("lead"),
    "supply_voltage": _Key("voltage"),
    "current_limit": _Key("current", required=False),  # I_max; left out: no limit
}
_SIMULATION = {
    "timestep": _Key("time", required=False),  # None: automatic (the step rule)
    "integrator": _Key("choice", required=False, choices=INTEGRATORS),
    # the jaw-object interface (params.CONTACT_MODELS); left out: scene.resolve_contact's rule
    "contact": _Key("choice", required=False, choices=CONTACT_MODELS),
}
_SENSORS = {
    "force_noise": _Key("force", required=False, zero=True),  # N rms
    "force_cutoff": _Key("frequency", required=False, zero=True),  # Hz, 0: no filter
    "encoder_counts": _Key("int", required=False, zero=True),  # per rev, 0: exact angle
}
#: The kinds of object a plant file's [objects.NAME] may be: a spring pad, or a viscoelastic
#: pad (a standard linear solid, ObjectParams kind "sls"; docs/physics.md, "Design choices").
OBJECT_FILE_KINDS = ("spring", "sls")

_OBJECT = {
    "kind": _Key("choice", required=False, choices=OBJECT_FILE_KINDS),  # default "spring"
    "stiffness": _Key("stiffness"),  # sls: the long-term K∞
    "max_compression": _Key("length", high=MAX_SQUEEZE),
    "damping": _Key("damping", required=False, zero=True),  # default: the pad's ζ = 2
    "instantaneous_stiffness": _Key("stiffness", required=False),  # sls only: K0 = K∞ + K1
    "relaxation_time": _Key("time", required=False),  # sls only: τ of a held squeeze
    "description": _Key("str", required=False),
}
_SLS_KEYS = ("instantaneous_stiffness", "relaxation_time")

#: The lead screw (ScrewParams): friction and backlash, each optional (omitted: ideal). The
#: thread's efficiencies come either as a datasheet gives them (efficiency with
#: back_efficiency) or from the thread (friction_coefficient with mean_diameter, the
#: [drive]'s lead and an optional thread_angle), not both.
_SCREW = {
    "coulomb_friction": _Key("force", required=False, zero=True),  # F_c, N at the nut
    "viscous_friction": _Key("damping", required=False, zero=True),  # b_s, N·s/m
    "efficiency": _Key("fraction", required=False),  # η_f, (0, 100 %]
    "back_efficiency": _Key("fraction", required=False),  # η_b <= 1, <= 0: self-locking
    "friction_coefficient": _Key("fraction", required=False, zero=True),  # μ of the thread
    "mean_diameter": _Key("length", required=False),  # d_m of the thread
    "thread_angle": _Key("angle", required=False, zero=True, high=math.pi),  # included
    "backlash": _Key("backlash", required=False, zero=True, high=MAX_BACKLASH),  # δ
}
#: The inner position servo (ServoParams): a target placed on the full-order model, or the
#: gains as given (docs/controller.md, "Inner-loop gains"); left out: the automatic design.
_SERVO = {
    "bandwidth": _Key("angular_frequency", required=False),  # ωn of the placed pair
    "damping_ratio": _Key("number", required=False),  # ζ, in (0, 1)
    "kp": _Key("servo_kp", required=False),  # V/rad
    "kd": _Key("servo_kd", required=False, low=-math.inf),  # V·s/rad, may be < 0
}
#: The rest of the rig (RigParams); every key optional, the paper's rig by default.
_RIG = {
    "moving_mass": _Key("mass", required=False),  # kg: carriage, nut and moving jaw
    "stroke": _Key("length", required=False, high=STROKE),  # m, to the end stop
    "load_cell_rating": _Key("force", required=False),  # N
    "safety_factor": _Key("factor", required=False),  # >= 1: force limit = rating / factor
    "control_rate": _Key("frequency", required=False),  # Hz
    "force_command": _Key("force", required=False),  # N
    "force_band": _Key("force", required=False),  # N, ±
}
_TABLES = {"motor": _MOTOR, "drive": _DRIVE, "simulation": _SIMULATION,
           "sensors": _SENSORS, "screw": _SCREW, "servo": _SERVO, "rig": _RIG,
           "objects": None}
_TOP = (*_TABLES, "description")
#: The motor's keys, in the file's order (MotorParams' fields): what identification fits.
MOTOR_KEYS = tuple(_MOTOR)
_REQUIRED_TABLES = ("motor", "drive")

_NUMBER = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")
_OBJECT_NAME = re.compile(r"^[a-z][a-z0-9_]*$")


def _normal_unit(text: str) -> str:
    """A unit as :data:`UNITS` spells it: · and spaces as *, ² as ^2, Ω as ohm, µ as u."""
    for old, new in (("·", "*"), ("⋅", "*"), ("²", "^2"), ("Ω", "ohm"), ("µ", "u"),
                     ("μ", "u"), ("**2", "^2"), ("°C", "degC")):
        text = text.replace(old, new)
    return re.sub(r"\s*\*\s*|\s+", "*", text.strip())


def automatic_timestep(motor: MotorParams, control_period: float = CONTROL_PERIOD) -> float:
    """s, the step rule's step: the largest control_period / n (n whole) that gives at
    least 30 steps per electrical time constant L/R (0.5 ms for Table I's 15 ms)."""
    needed = STEPS_PER_ELECTRICAL_TIME_CONSTANT * control_period / motor.electrical_time_constant
    return control_period / max(1, math.ceil(needed - 1e-9))


def timestep_problem(timestep: float, motor: MotorParams,
                     control_period: float = CONTROL_PERIOD) -> str | None:
    """Why ``timestep`` breaks the step rule for ``motor`` (None: it does not)."""
    tau = motor.electrical_time_constant
    ratio = control_period / timestep
    automatic = automatic_timestep(motor, control_period)
    hint = (f"omit the key for the automatic step, {_si(automatic, 's')} = "
            f"{_si(control_period, 's')}/{round(control_period / automatic)}")
    if not (abs(ratio - round(ratio)) <= 1e-9 * ratio and round(ratio) >= 1):
        return (f"{_si(timestep, 's')} does not divide the {_si(control_period, 's')} control "
                f"period into whole steps: give {_si(control_period, 's')}/n, or {hint}")
    per_tau = tau / timestep
    if per_tau < STEPS_PER_ELECTRICAL_TIME_CONSTANT * (1 - 1e-9):
        return (f"{_si(timestep, 's')} is {per_tau:.3g} steps per electrical time constant "
                f"L/R = {_si(tau, 's')}; the step rule needs at least "
                f"{STEPS_PER_ELECTRICAL_TIME_CONSTANT}, a step of at most "
                f"{_si(tau / STEPS_PER_ELECTRICAL_TIME_CONSTANT, 's')}: {hint}")
    return None


def _si(value: float, unit: str) -> str:
    """A short readable quantity: 0.0005 s -> '0.5 ms'."""
    for scale, prefix, least in ((1.0, "", 1.0), (1e-3, "m", 1e-4), (1e-6, "u", 0.0)):
        if abs(value) >= least:
            return f"{value / scale:.4g} {prefix}{unit}"
    return f"{value:g} {unit}"  # pragma: no cover - the last least is 0


@dataclass(frozen=True)
class PlantSpec:
    """A gripper's plant: motor, drive, simulation step, sensors and extra spring objects.

    ``PlantSpec()`` is the paper's plant (:data:`~pso_mujoco.model.params.TABLE_I`, the
    50 mm lead at 24 V, the 0.5 ms Euler step, ideal sensors), exactly. ``sim=None``
    takes the automatic step (:func:`automatic_timestep`); a given one must keep the step
    rule (:func:`timestep_problem`). ``sensors``: (name, value) pairs of
    :data:`SENSOR_FIELDS` the plant sets (empty: the plant says nothing about its
    sensors). ``objects``: spring (or viscoelastic "sls") objects of the plant's own, by
    name, in addition to the built-in ones. ``source``: the file it was read from ("" if
    built in Python).
    """

    motor: MotorParams = TABLE_I
    drive: DriveParams = DEFAULT_DRIVE
    sim: SimParams | None = None
    sensors: tuple[tuple[str, float | int], ...] = ()
    objects: tuple[ObjectParams, ...] = ()
    source: str = ""
    description: str = ""
    current_limit: CurrentLimit | None = None  # [drive] current_limit; None: no limit
    thermal: ThermalParams | None = None  # [motor.thermal]; None: no heating
    screw: ScrewParams = IDEAL_SCREW  # the lead screw's friction and backlash ([screw])
    servo: ServoParams | None = None  # [servo]; None: the automatic design
    contact: str | None = None  # [simulation] contact; None: scene.resolve_contact's rule
    rig: RigParams = PAPER_RIG  # [rig]: moving mass, stroke, load cell, rate, command, band
    _objects: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name, kind in (("motor", MotorParams), ("drive", DriveParams),
                           ("screw", ScrewParams), ("rig", RigParams)):
            if not isinstance(getattr(self, name), kind):
                raise TypeError(f"PlantSpec.{name} must be a {kind.__name__}, "
                                f"got {type(getattr(self, name)).__name__}")
        for name, kind in (("current_limit", CurrentLimit), ("thermal", ThermalParams),
                           ("servo", ServoParams)):
            if getattr(self, name) is not None and not isinstance(getattr(self, name), kind):
                raise TypeError(f"PlantSpec.{name} must be a {kind.__name__} or None, "
                                f"got {type(getattr(self, name)).__name__}")
        period = self.rig.control_period
        if self.sim is None:
            object.__setattr__(self, "sim", SimParams(
                timestep=automatic_timestep(self.motor, period), integrator="euler"))
        elif not isinstance(self.sim, SimParams):
            raise TypeError(f"PlantSpec.sim must be a SimParams or None, got "
                            f"{type(self.sim).__name__}")
        else:
            problem = timestep_problem(self.sim.timestep, self.motor, period)
            if problem:
                raise ValueError(f"PlantSpec.sim.timestep: {problem}")
        if self.contact is not None:  # the flex and friction cases wait for the scene's object
            if self.contact not in CONTACT_MODELS:
                raise ValueError(_unknown_name_message("PlantSpec.contact", self.contact,
                                                       CONTACT_MODELS))
            if self.contact == "implicit" and self.sim.integrator != "euler":
                raise ValueError(f"PlantSpec.contact 'implicit' runs MuJoCo's discrete "
                                 f"integrator: the integrator must be 'euler', got "
                                 f"{self.sim.integrator!r}")
        object.__setattr__(self, "sensors", tuple((str(k), v) for k, v in self.sensors))
        for name, _ in self.sensors:
            if name not in SENSOR_FIELDS:
                raise ValueError(_unknown_name_message("PlantSpec sensor field", name,
                                                       SENSOR_FIELDS))
        object.__setattr__(self, "objects", tuple(self.objects))
        objects = {}
        for obj in self.objects:
            if not (isinstance(obj, ObjectParams) and obj.kind in OBJECT_FILE_KINDS):
                raise ValueError(f"PlantSpec.objects: {obj!r} is not a spring or sls "
                                 "ObjectParams (a plant file's objects are spring or "
                                 "viscoelastic pads)")
            if obj.name in OBJECTS or obj.name in objects:
                raise ValueError(f"PlantSpec.objects: the name {obj.name!r} is taken "
                                 f"(built in: {', '.join(OBJECTS)})")
            objects[obj.name] = obj
        object.__setattr__(self, "_objects", objects)

    @property
    def object_names(self) -> tuple[str, ...]:
        """The plant's own objects' names."""
        return tuple(self._objects)

    def object(self, name: str) -> ObjectParams | None:
        """The plant's own object called ``name`` (None: not one of them)."""
        return self._objects.get(name)

    def scene_options(self) -> dict:
        """Keyword options of SceneConfig.make / Plant.make / the evaluators for this plant
        (the drive realism's only where the plant turns it on)."""
        options = {"motor_params": self.motor, "drive": self.drive, "sim": self.sim,
                   "screw": self.screw}
        if self.contact is not None:
            options["contact"] = self.contact
        options.update(self.realism_options())
        options.update(self.rig_options())
        return options

    def rig_options(self) -> dict:
        """``moving_mass`` and ``stroke`` for SceneConfig.make, where the [rig] changes them
        (else empty: the scene as gripper.xml has it)."""
        return {name: getattr(self.rig, name) for name in ("moving_mass", "stroke")
                if getattr(self.rig, name) != getattr(PAPER_RIG, name)}

    def realism_options(self) -> dict:
        """``current_limit`` and ``thermal`` for SceneConfig.make, where set (else empty)."""
        return {name: getattr(self, name) for name in ("current_limit", "thermal")
                if getattr(self, name) is not None}

    def sensor_settings(self) -> dict:
        """The SensorModel fields this plant sets: ``SensorModel(**spec.sensor_settings())``."""
        return dict(self.sensors)

    def warnings(self) -> tuple[str, ...]:
        """Plausibility warnings (:func:`plausibility`): each names the numbers and the rule."""
        return plausibility(self)

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> PlantSpec:
        """:func:`load_plant`."""
        return load_plant(path)


#: Km and Kb may differ by this fraction before a warning (in SI they are one constant).
KM_KB_TOLERANCE = 0.10
#: A load cell's usual safe overload, as a fraction of its rating (datasheets: 150 %).
LOAD_CELL_SAFE_OVERLOAD = 1.5
#: m/s, the jaw speeds a gripper's lead screw sensibly gives at full supply.
JAW_SPEED_RANGE = (1e-3, 1.0)
#: A, the stall current V/R above which a drive with no current limit is implausible.
STALL_CURRENT_WARNING = 50.0
#: rad/s, the free rotor speed above which a DC motor's numbers are implausible (30000 rpm).
ROTOR_SPEED_WARNING = 30000 * _RPM
#: s, the physics step below which a run is slow (over 200 steps per 1 ms control period).
SLOW_STEP = 5e-6


def plausibility(spec: PlantSpec) -> tuple[str, ...]:
    """Warnings for a plant that is valid but probably not what its author meant. Each
    names the numbers and the rule:

    * Km and Kb differ by more than 10 % (in SI, N·m/A and V·s/rad, an ideal PMDC motor's
      two constants are one: a wrong but valid unit, V/krpm for V·s/rad, shows here);
    * the stall force exceeds the load cell's safe overload (150 % of its rating) times the
      safety factor;
    * the free jaw speed is outside 1 mm/s..1 m/s, the free rotor speed above 30000 rpm, or
      the stall current V/R above 50 A with no current limit;
    * the control period is longer than L/R (the current settles between two samples: the
      servo's design holds, but the drive's current is not controlled within a sample), or
      the step rule's step is below 5 us (a slow run).
    """
    m, d, rig = spec.motor, spec.drive, spec.rig
    out = []
    km, kb = m.torque_constant, m.back_emf_constant
    if abs(km - kb) > KM_KB_TOLERANCE * max(km, kb):
        out.append(f"motor: torque_constant Km = {km:.4g} N*m/A and back_emf_constant Kb = "
                   f"{kb:.4g} V*s/rad differ by {abs(km - kb) / max(km, kb):.0%}: in SI units "
                   f"they are one constant for a PMDC motor (rule: within "
                   f"{KM_KB_TOLERANCE:.0%}); check the units (1 V/krpm = 9.549 mV*s/rad)")
    stall = (spec.current_limit.stall_force(m, d) if spec.current_limit is not None
             else d.stall_force(m))
    overload = LOAD_CELL_SAFE_OVERLOAD * rig.load_cell_rating * rig.safety_factor
    if stall > overload:
        out.append(f"rig: the stall force N*Km*V/R = {stall:.4g} N exceeds the load cell's "
                   f"safe overload, {LOAD_CELL_SAFE_OVERLOAD:.0%} of its "
                   f"{rig.load_cell_rating:.4g} N rating times the safety factor "
                   f"{rig.safety_factor:g} = {overload:.4g} N: the force limit "
                   f"({rig.force_limit:.4g} N) is its only guard; a [drive] current_limit of "
                   f"{rig.force_limit / (d.gear * m.torque_constant):.3g} A would stall at the "
                   "limit")
    speed = d.jaw_speed(m)
    low, high = JAW_SPEED_RANGE
    if not low <= speed <= high:
        out.append(f"drive: the free jaw speed V*Km/(B*R + Km*Kb)/N = {speed * 1e3:.4g} mm/s "
                   f"is outside {low * 1e3:g} mm/s..{high * 1e3:g} mm/s (rule: what a "
                   f"gripper's lead screw sensibly gives); check the lead ({d.lead * 1e3:g} mm) "
                   "and the motor's constants")
    rotor = m.no_load_speed(d.supply_voltage)
    if rotor > ROTOR_SPEED_WARNING:
        out.append(f"motor: the free rotor speed V*Km/(B*R + Km*Kb) = {rotor / _RPM:.4g} rpm "
                   f"at {d.supply_voltage:g} V is above {ROTOR_SPEED_WARNING / _RPM:.0f} rpm "
                   "(rule: a DC motor's); check Km, Kb and B")
    stall_current = d.supply_voltage / m.resistance
    if spec.current_limit is None and stall_current > STALL_CURRENT_WARNING:
        out.append(f"drive: the stall current V/R = {stall_current:.4g} A with no current "
                   f"limit is above {STALL_CURRENT_WARNING:g} A (rule: a driver gives less): "
                   "set [drive] current_limit to your driver's")
    period = rig.control_period
    if period > m.electrical_time_constant:
        out.append(f"rig: the control period {_si(period, 's')} is longer than the electrical "
                   f"time constant L/R = {_si(m.electrical_time_constant, 's')} (rule: the "
                   "step of the sample-and-hold should not exceed the electrical pole's "
                   "time): the current settles between two samples")
    if spec.sim.timestep < SLOW_STEP:
        out.append(f"simulation: the step {_si(spec.sim.timestep, 's')} (30 per L/R = "
                   f"{_si(m.electrical_time_constant, 's')}) is below {_si(SLOW_STEP, 's')}: "
                   f"{round(period / spec.sim.timestep)} steps per control period, a slow run")
    return tuple(out)


def plant_spec(plant: PlantSpec | str | os.PathLike | None) -> PlantSpec:
    """The one place a ``plant=`` argument becomes a PlantSpec, at the boundary
    (``pso_mujoco.grip``, ``env.load``): a plant file's path is read (:func:`load_plant`),
    a PlantSpec is itself, None is the paper's plant. Below the boundary every layer takes
    a PlantSpec only."""
    if plant is None:
        return PlantSpec()
    if isinstance(plant, PlantSpec):
        return plant
    if isinstance(plant, (str, os.PathLike)):
        return load_plant(plant)
    raise TypeError(f"plant must be a plant file's path, a PlantSpec or None, got "
                    f"{type(plant).__name__}")


def load_plant(path: str | os.PathLike) -> PlantSpec:
    """The plant file at ``path``, validated: a ValueError of one line on any problem."""
    name = os.fspath(path)
    try:
        with open(name, "rb") as handle:
            raw = handle.read()
    except OSError as error:
        raise ValueError(f"plant file {name}: cannot read it: {error.strerror or error}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"plant file {name}: not valid TOML: not UTF-8 text") from None
    return parse_plant(text, source=name)


def parse_plant(text: str, *, source: str) -> PlantSpec:
    """A plant file's text, validated as :func:`load_plant` does; ``source`` names it in
    errors and in ``PlantSpec.source`` (a study carries the text, not the path)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"plant file {source}: not valid TOML: {_line(error)}") from None
    return _Reader(source).spec(data)


def motor_value(key: str, text: str, *, where: str = "value") -> float:
    """A ``[motor]`` key's value in SI from text with its unit, ``"2e-5 kg*m^2"``: the plant
    file's rules; a ValueError of one line (prefixed ``where``) if it breaks them."""
    if key not in _MOTOR:
        raise ValueError(f"{where}: " + _unknown_name_message("motor key", key, _MOTOR))
    return _Reader("", prefix=where).value(key, _MOTOR[key], text)


def _line(error: Exception) -> str:
    return " ".join(str(error).split())


class _Reader:
    """Reads one file's tables; every message names the file and the key."""

    def __init__(self, path: str, prefix: str | None = None) -> None:
        self.path = path
        self.prefix = prefix or f"plant file {path}"

    def fail(self, key: str, problem: str) -> ValueError:
        return ValueError(f"{self.prefix}: {key}: {problem}")

    def spec(self, data: dict) -> PlantSpec:
        for key in data:
            if key not in _TOP:
                raise ValueError(f"plant file {self.path}: "
                                 + _unknown_name_message("table", key, _TOP))
        for key in _REQUIRED_TABLES:
            if key not in data:
                raise self.fail(f"[{key}]", f"missing: a plant file needs [motor] and [drive] "
                                f"([{key}]: {', '.join(self._expected(key))})")
        description = data.get("description", "")
        if not isinstance(description, str):
            raise self.fail("description", f"expected a string, got {_kind(description)}")
        motor = self.table("motor", data["motor"], _MOTOR_AND_THERMAL)
        thermal = self.thermal(motor.pop("thermal", None))
        drive = self.table("drive", data["drive"])
        current_limit = drive.pop("current_limit", None)
        motor_params = self.build("motor", MotorParams, motor)
        drive_params = self.build("drive", DriveParams, drive)
        rig = self.rig(data.get("rig", {}))
        simulation = self.table("simulation", data.get("simulation", {}))
        sim = None
        if "timestep" in simulation:
            problem = timestep_problem(simulation["timestep"], motor_params,
                                       rig.control_period)
            if problem:
                raise self.fail("simulation.timestep", problem)
            sim = SimParams(timestep=simulation["timestep"],
                            integrator=simulation.get("integrator", "euler"))
        elif "integrator" in simulation:
            sim = SimParams(timestep=automatic_timestep(motor_params, rig.control_period),
                            integrator=simulation["integrator"])
        if simulation.get("contact") == "implicit" and simulation.get("integrator",
                                                                      "euler") != "euler":
            raise self.fail("simulation.contact", f"'implicit' runs MuJoCo's discrete "
                            f"integrator in place of Euler, so it cannot go with integrator "
                            f"{simulation['integrator']!r}; use contact = \"soft\"")
        sensors = self.table("sensors", data.get("sensors", {}))
        screw = self.screw(data.get("screw", {}), drive_params)
        servo = self.servo(data["servo"]) if "servo" in data else None
        objects = self.objects(data.get("objects", {}))
        room = rig.stroke - SPRING_CONTACT_TRAVEL
        for obj in objects:
            if obj.max_compression > room * (1 + 1e-12):
                raise self.fail(f"objects.{obj.name}.max_compression", f"must be at most the "
                                f"stroke less the 10 mm to the objects' faces, "
                                f"{_si(room, 'm')}, got {_si(obj.max_compression, 'm')}")
        try:
            return PlantSpec(motor=motor_params, drive=drive_params, sim=sim,
                             sensors=tuple(sensors.items()), objects=objects,
                             source=self.path, description=description, screw=screw,
                             current_limit=None if current_limit is None
                             else CurrentLimit(current_limit), thermal=thermal, servo=servo,
                             rig=rig, contact=simulation.get("contact"))
        except ValueError as error:  # pragma: no cover - each case is caught above
            raise ValueError(f"plant file {self.path}: {error}") from None

    @staticmethod
    def _expected(table: str) -> list[str]:
        return [k for k, spec in _TABLES[table].items() if spec.required]

    def table(self, name: str, value, keys: dict | None = None) -> dict:
        """The table's values in SI, checked: unknown keys, types, units, ranges, required."""
        keys = _TABLES[name] if keys is None else keys
        if not isinstance(value, dict):
            raise self.fail(name, f"expected a table [{name}], got {_kind(value)}")
        allowed = [f"{name}.{k}" for k in keys]
        for key in value:
            if key not in keys:
                raise ValueError(f"plant file {self.path}: "
                                 + _unknown_name_message("key", f"{name}.{key}", allowed))
        out = {}
        for key, spec in keys.items():
            where = f"{name}.{key}"
            if key not in value:
                if spec.required:
                    raise self.fail(where, f"missing: [{name}] needs "
                                    f"{', '.join(k for k, s in keys.items() if s.required)}"
                                    + self._unit_text(spec))
                continue
            out[key] = self.value(where, spec, value[key])
        return out

    def screw(self, value, drive: DriveParams) -> ScrewParams:
        """[screw]: the lead screw's friction and backlash (omitted keys: ideal)."""
        got = self.table("screw", value)
        given = {key for key in got if key in ("efficiency", "back_efficiency")}
        thread = {key for key in got if key in ("friction_coefficient", "mean_diameter",
                                                 "thread_angle")}
        others = {name: got[name] for name in ("coulomb_friction", "viscous_friction",
                                               "backlash") if name in got}
        if given and thread:
            raise self.fail("screw", f"give the efficiencies (efficiency, back_efficiency) "
                            "or the thread (friction_coefficient, mean_diameter, "
                            f"thread_angle), not both: got {', '.join(sorted(given | thread))}")
        try:
            if given:
                if given != {"efficiency", "back_efficiency"}:
                    missing = ({"efficiency", "back_efficiency"} - given).pop()
                    raise self.fail(f"screw.{missing}", "missing: efficiency and "
                                    "back_efficiency go together (a self-locking screw's "
                                    'back_efficiency is <= 0, e.g. "0 %")')
                return ScrewParams(forward_efficiency=got["efficiency"],
                                   back_efficiency=got["back_efficiency"], **others)
            if thread:
                for key in ("friction_coefficient", "mean_diameter"):
                    if key not in thread:
                        raise self.fail(f"screw.{key}", "missing: the thread needs "
                                        "friction_coefficient and mean_diameter (and takes "
                                        "the [drive] lead; thread_angle is optional, 0 deg: "
                                        "square)")
                return ScrewParams.from_thread(
                    lead=drive.lead, mean_diameter=got["mean_diameter"],
                    friction_coefficient=got["friction_coefficient"],
                    thread_angle=got.get("thread_angle", 0.0), **others)
            return ScrewParams(**others)
        except ValueError as error:
            if str(error).startswith(self.prefix):
                raise
            raise self.fail("screw", str(error)) from None

    def rig(self, value) -> RigParams:
        """[rig]: the paper's rig where a key is left out."""
        got = self.table("rig", value)
        values = {name: got.get(name, getattr(PAPER_RIG, name))
                  for name in _RIG}
        if not values["force_band"] < values["force_command"]:
            raise self.fail("rig.force_band", f"must be below the force command "
                            f"({values['force_command']:g} N), got {values['force_band']:g} N")
        limit = values["load_cell_rating"] / values["safety_factor"]
        if not values["force_command"] < limit:
            raise self.fail("rig.force_command", f"must be below the force limit, "
                            f"load_cell_rating/safety_factor = {limit:.4g} N, got "
                            f"{values['force_command']:g} N")
        if not values["stroke"] >= SPRING_CONTACT_TRAVEL + 0.005:
            raise self.fail("rig.stroke", f"must be at least 15 mm (the objects' faces are "
                            f"at 10 mm of travel), got {_si(values['stroke'], 'm')}")
        if not 10.0 <= values["control_rate"] <= 100e3:
            raise self.fail("rig.control_rate", f"must be in [10 Hz, 100 kHz], got "
                            f"{values['control_rate']:g} Hz")
        return self.build("rig", RigParams, values)

    def servo(self, value) -> ServoParams:
        """[servo]: a target (bandwidth, damping_ratio) or the gains (kp with kd)."""
        got = self.table("servo", value)
        gains = [key for key in ("kp", "kd") if key in got]
        target = [key for key in ("bandwidth", "damping_ratio") if key in got]
        if gains and target:
            raise self.fail("servo", "give the gains (kp, kd) or a target (bandwidth, "
                            f"damping_ratio), not both: got {', '.join(gains + target)}")
        if len(gains) == 1:
            missing = ({"kp", "kd"} - set(gains)).pop()
            raise self.fail(f"servo.{missing}", "missing: kp and kd go together (the gains "
                            f"as given; this one in {_or(UNITS[_SERVO[missing].quantity])})")
        return self.build("servo", ServoParams, got)

    def _fraction(self, where: str, spec: _Key, raw):
        """A dimensionless value: a number (0.35) or a percentage string ("35 %")."""
        if isinstance(raw, bool) or not isinstance(raw, (int, float, str)):
            raise self.fail(where, f'expected a number or a percentage, e.g. 0.35 or "35 %", '
                            f"got {_kind(raw)}")
        if isinstance(raw, str):
            match = _NUMBER.match(raw)
            if not match or _normal_unit(match.group(2)) != "%":
                raise self.fail(where, f'expected a number or a percentage, e.g. 0.35 or '
                                f'"35 %", got {raw!r}')
            value = _to_si(match.group(1), UNITS["fraction"]["%"])
        else:
            value = float(raw)
        if not math.isfinite(value):
            raise self.fail(where, f"{raw!r} is not a finite number")
        if where.endswith("back_efficiency"):
            return value  # any finite value; ScrewParams keeps it at most 1
        low_ok = value >= 0 if spec.zero else value > 0
        high = 1.0 if where.endswith(".efficiency") else None
        if not low_ok or (high is not None and value > high):
            rule = (">= 0" if spec.zero else "> 0") + (" and at most 100 %" if high else "")
            raise self.fail(where, f"must be {rule}, got {raw!r}")
        return value

    def _unit_text(self, spec: _Key) -> str:
        if spec.quantity in UNITS:
            return f" (this one in {_or(UNITS[spec.quantity])})"
        return ""

    def thermal(self, table) -> ThermalParams | None:
        """[motor.thermal] as ThermalParams (None: no table, no heating); the ambient
        temperature defaults to the reference temperature."""
        if table is None:
            return None
        got = self.table("motor.thermal", table, _THERMAL)
        got.setdefault("ambient_temperature", got.get("reference_temperature", 25.0))
        return self.build("motor.thermal", ThermalParams, got)

    def value(self, where: str, spec: _Key, raw):
        if spec.quantity == "table":
            if not isinstance(raw, dict):
                raise self.fail(where, f"expected a table [{where}], got {_kind(raw)}")
            return raw
        if spec.quantity == "str":
            if not isinstance(raw, str):
                raise self.fail(where, f"expected a string, got {_kind(raw)}")
            return raw
        if spec.quantity == "choice":
            if not isinstance(raw, str):
                raise self.fail(where, f"expected one of {', '.join(spec.choices)} (a string), "
                                f"got {_kind(raw)}")
            if raw.lower() not in spec.choices:
                raise self.fail(where, _unknown_name_message("value", raw, spec.choices))
            return raw.lower()
        if spec.quantity == "fraction":
            return self._fraction(where, spec, raw)
        if spec.quantity == "factor":
            if isinstance(raw, bool) or not isinstance(raw, (int, float)):
                raise self.fail(where, f"expected a number, e.g. 1.5, got {_kind(raw)}")
            if not (math.isfinite(raw) and raw >= 1):
                raise self.fail(where, f"must be >= 1 (the force limit is the rating over "
                                f"it), got {raw!r}")
            return float(raw)
        if spec.quantity == "number":
            if isinstance(raw, bool) or not isinstance(raw, (int, float)):
                raise self.fail(where, f"expected a number, e.g. 0.8, got {_kind(raw)}")
            if not (math.isfinite(raw) and 0 < raw < 1):
                raise self.fail(where, f"must be in (0, 1) (a complex pair is placed), "
                                f"got {raw!r}")
            return float(raw)
        if spec.quantity == "int":
            if isinstance(raw, bool) or not isinstance(raw, int):
                raise self.fail(where, f"expected a whole number (counts per revolution), got "
                                f"{_kind(raw)}")
            if raw < 0:
                raise self.fail(where, f"must be >= 0 (0: exact), got {raw}")
            return raw
        units = UNITS[spec.quantity]
        example = f'"{1} {next(iter(units))}"'
        if not isinstance(raw, str):
            raise self.fail(where, f"expected a string with its unit, e.g. {example} "
                            f"(units: {', '.join(units)}), got {_kind(raw)}")
        match = _NUMBER.match(raw)
        if not match:
            raise self.fail(where, f"expected a number and its unit, e.g. {example}, "
                            f"got {raw!r}")
        number, unit = match.groups()
        if not unit:
            raise self.fail(where, f"{raw!r} has no unit: give one of {', '.join(units)}")
        unit = _normal_unit(unit)
        if unit not in units:
            message = _unknown_name_message("unit", unit, units)
            same_letters = [name for name in units if name.lower() == unit.lower()]
            if same_letters and "did you mean" not in message:
                message += f"; did you mean {same_letters[0]!r}? (units are case-sensitive)"
            raise self.fail(where, message)
        si = _to_si(number, units[unit])
        if not math.isfinite(si):
            raise self.fail(where, f"{raw!r} is not a finite number")
        low_ok = (si > spec.low if spec.low is not None
                  else si >= 0 if spec.zero else si > 0)
        high_ok = spec.high is None or si <= spec.high * (1 + 1e-12)
        if not (low_ok and high_ok):
            rule = (f"> {spec.low:g}" if spec.low is not None
                    else ">= 0" if spec.zero else "> 0")
            if spec.high is not None:
                rule += f" and at most {_si(spec.high, next(iter(units)))}"
            raise self.fail(where, f"must be {rule}, got {raw!r}")
        return si

    def build(self, name: str, kind, values: dict):
        try:
            return kind(**values)
        except ValueError as error:  # pragma: no cover - the ranges above are stricter
            raise self.fail(name, str(error)) from None

    def objects(self, value) -> tuple[ObjectParams, ...]:
        if not isinstance(value, dict):
            raise self.fail("objects", f"expected tables [objects.NAME], got {_kind(value)}")
        out = []
        for name, table in value.items():
            where = f"objects.{name}"
            if not _OBJECT_NAME.match(name):
                raise self.fail(where, "an object's name is lower-case letters, digits and _, "
                                "starting with a letter")
            if name in OBJECTS:
                raise self.fail(where, f"the name {name!r} is built in ({', '.join(OBJECTS)}): "
                                "give your object another name")
            if not isinstance(table, dict):
                raise self.fail(where, f"expected a table [objects.{name}], got "
                                f"{_kind(table)}")
            got = self.table(where, table, _OBJECT)
            stiffness = got["stiffness"]
            if got.get("kind", "spring") == "sls":
                out.append(self._sls_object(where, name, got))
                continue
            extra = [key for key in _SLS_KEYS if key in got]
            if extra:
                raise self.fail(f"{where}.{extra[0]}", "only for a viscoelastic object: add "
                                'kind = "sls" (or remove the key)')
            out.append(ObjectParams(
                name=name, kind="spring", stiffness=stiffness,
                damping=got.get("damping", _pad_damping(stiffness)),
                max_compression=got["max_compression"],
                description=got.get("description", f"spring pad, {stiffness:g} N/m "
                                                   f"({self.path})")))
        return tuple(out)

    def _sls_object(self, where: str, name: str, got: dict) -> ObjectParams:
        """A viscoelastic pad: stiffness is the long-term K∞, instantaneous_stiffness K0."""
        for key in _SLS_KEYS:
            if key not in got:
                raise self.fail(f"{where}.{key}", 'missing: kind = "sls" needs '
                                f"{' and '.join(_SLS_KEYS)} (this one in "
                                f"{_or(UNITS[_OBJECT[key].quantity])})")
        relaxed, instant = got["stiffness"], got["instantaneous_stiffness"]
        if not instant > relaxed:
            raise self.fail(f"{where}.instantaneous_stiffness", f"must exceed stiffness (the "
                            f"long-term stiffness, {relaxed:g} N/m), got {instant:g} N/m")
        tau = got["relaxation_time"]
        return ObjectParams(
            name=name, kind="sls", stiffness=relaxed, instantaneous_stiffness=instant,
            relaxation_time=tau, damping=got.get("damping", _pad_damping(instant)),
            max_compression=got["max_compression"],
            description=got.get("description", f"viscoelastic pad, {instant:g} N/m relaxing "
                                               f"to {relaxed:g} N/m, tau {tau:g} s "
                                               f"({self.path})"))


def _table_keys(table: str) -> dict:
    """The keys of ``table`` as the reader knows them ("motor", "motor.thermal",
    "objects.NAME", ...)."""
    if table == "motor.thermal":
        return _THERMAL
    if table.startswith("objects."):
        return _OBJECT
    if table not in _TABLES or _TABLES[table] is None:
        raise ValueError(_unknown_name_message("table", table, [*_TABLES, "motor.thermal",
                                                                "objects.NAME"]))
    return _TABLES[table]


def si_unit(table: str, key: str) -> str:
    """The SI unit a plant file writes ``table.key`` in: the first of :data:`UNITS` for its
    quantity (the reader's own definition)."""
    keys = _table_keys(table)
    if key not in keys:
        raise ValueError(_unknown_name_message("key", f"{table}.{key}",
                                               [f"{table}.{k}" for k in keys]))
    quantity = keys[key].quantity
    if quantity not in UNITS:
        raise ValueError(f"{table}.{key} has no unit (a {quantity})")
    return next(iter(UNITS[quantity]))


def format_key(table: str, key: str, value) -> str:
    """``key = ...``, the line the reader reads back as ``value`` exactly: a dimensional
    value in its SI unit (:func:`si_unit`, factor 1) with the float's repr, a number as its
    repr, a string quoted. The one format definition writers share with the reader
    (``scripts/identify.py`` writes its plant files with it)."""
    keys = _table_keys(table)
    if key not in keys:
        raise ValueError(_unknown_name_message("key", f"{table}.{key}",
                                               [f"{table}.{k}" for k in keys]))
    quantity = keys[key].quantity
    if quantity in UNITS and quantity != "fraction":
        return f'{key} = "{float(value)!r} {si_unit(table, key)}"'
    if quantity in ("number", "factor", "fraction"):
        return f"{key} = {float(value)!r}"
    if quantity == "int":
        return f"{key} = {int(value)}"
    return f"{key} = {json.dumps(str(value))}"  # str, choice: a TOML basic string


#: One line of a written table: (key, value, comment or None).
KeyLine = tuple[str, object, "str | None"]


def format_plant(tables: list[tuple[str, list[KeyLine]]], *, description: str = "",
                 comments: tuple[str, ...] = ()) -> str:
    """A whole plant file the reader reads back exactly: ``comments`` (a ``#`` line each),
    the ``description``, then each ``[table]`` with its keys (:func:`format_key`; a
    comment after the value where given). The one writer of the format (the reader's
    tables and keys: a table or key it does not know is a ValueError); ``scripts/identify.py``
    writes its plant files with it."""
    lines = [f"# {line}" for line in comments]
    if description:
        lines += ["", format_key_top("description", description)]
    for table, keys in tables:
        _table_keys(table)  # the reader's "unknown table" error, keys or none
        lines += ["", f"[{table}]"]
        for key, value, comment in keys:
            lines.append(format_key(table, key, value) + (f"  # {comment}" if comment else ""))
    return "\n".join(lines).lstrip("\n") + "\n"


def format_key_top(key: str, value: str) -> str:
    """A top-level key of a plant file (only ``description`` has one)."""
    if key != "description":
        raise ValueError(_unknown_name_message("key", key, ["description"]))
    return f"{key} = {json.dumps(str(value))}"


def _to_si(number: str, factor: Decimal | float) -> float:
    try:
        if isinstance(factor, Decimal):
            return float(Decimal(number) * factor)
        return float(number) * factor
    except (InvalidOperation, ValueError, OverflowError):  # pragma: no cover - regex-checked
        return math.nan


def _or(units: dict) -> str:
    names = list(units)
    return ", ".join(names[:-1]) + " or " + names[-1] if len(names) > 1 else names[0]


def _kind(value) -> str:
    kind = {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            dict: "a table", list: "an array"}.get(type(value), type(value).__name__)
    return f"{value!r} ({kind})"


# --- issue 14's drive realism: [drive] current_limit and [motor.thermal] --------------------
UNITS.update({
    "thermal_resistance": {"K/W": _EXACT(1)},
    "thermal_capacitance": {"J/K": _EXACT(1), "kJ/K": _EXACT(1000)},
    "temperature_coefficient": {"1/K": _EXACT(1), "%/K": _EXACT("0.01"), "ppm/K": _EXACT("1e-6")},
    "temperature": {"degC": _EXACT(1)},  # °C, as MuJoCo's dcmotor takes it ("°C" reads as degC)
})
_THERMAL = {
    "thermal_resistance": _Key("thermal_resistance"),  # R_th, winding to ambient
    "thermal_capacitance": _Key("thermal_capacitance"),  # C_th, the winding
    "temperature_coefficient": _Key("temperature_coefficient", required=False,
                                    zero=True),  # α; left out: copper's
    "reference_temperature": _Key("temperature", required=False, low=-273.15),  # T0 of R
    "ambient_temperature": _Key("temperature", required=False, low=-273.15),  # left out: T0
}
_MOTOR_AND_THERMAL = {**_MOTOR, "thermal": _Key("table", required=False)}
