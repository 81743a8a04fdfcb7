"""Every physical constant of the testbed, with its unit and its source.

This module is the one place where numbers that describe the physical plant
live. The MJCF files in ``models/`` describe geometry; the scene builder
(:mod:`pso_mujoco.model.scene`) writes the numbers below into the compiled model, so
nothing here is repeated in XML.

Pure Python: no mujoco import.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass

__all__ = [
    "DriveParams",
    "ENCODER_COUNTS_PER_REV",
    "JAW_END_MARGIN",
    "LOAD_CELL_RATING_N",
    "MAXWELL_NODE_MASS",
    "MotorParams",
    "OBJECTS",
    "OBJECT_KINDS",
    "OPEN_POSITION",
    "ObjectParams",
    "SPRING_FREE_PLAY",
    "SPRING_PAD_DAMPING_RATIO",
    "SPRING_PAD_MASS",
    "SimParams",
    "TABLE_I",
    "DEFAULT_DRIVE",
    "DEFAULT_SIM",
    "check_swap",
    "maxwell_arm",
    "MOTOR_BACKENDS",
    "MOTOR_CODES",
    "object_params",
    "spring_joint",
    # the lead screw (issue 14, item 2)
    "BACKLASH_SOLIMP",
    "BACKLASH_SOLREF",
    "IDEAL_SCREW",
    "MAX_BACKLASH",
    "NUT_MASS",
    "ScrewParams",
    "thread_back_efficiency_range",
    "thread_efficiencies",
]

#: The motor's two backends: the electrical dynamics in ``mjcb_act_dyn`` (``dyntype="user"``)
#: or MuJoCo's native ``<dcmotor>`` (docs/physics.md, "Physics").
MOTOR_BACKENDS = ("callback", "native")

#: Which code runs the callback backend's motor: C where it builds ("auto"), C or an error
#: ("c"), or the Python reference ("python"); the two are bit-identical
#: (docs/physics.md).
MOTOR_CODES = ("auto", "c", "python")


def _require_positive(argument: str, value: float, unit: str = "") -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        units = f" ({unit})" if unit else ""
        raise ValueError(f"{argument} must be finite and > 0{units}, got {value!r}")


def _unknown_name_message(argument: str, value: object, allowed) -> str:
    names = list(allowed)  # in the order given: the natural one (soft, nominal, hard...)
    close = difflib.get_close_matches(str(value), names, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return f"unknown {argument} {value!r}: expected one of {', '.join(names)}{hint}"


@dataclass(frozen=True)
class MotorParams:
    """Permanent-magnet DC motor, electrical and rotor constants."""

    resistance: float  # R, ohm
    inductance: float  # L, henry
    torque_constant: float  # Km, N·m/A
    back_emf_constant: float  # Kb, V·s/rad
    viscous_friction: float  # B, N·m·s/rad, on the rotor
    rotor_inertia: float  # J, kg·m²

    def __post_init__(self) -> None:
        for name in (
            "resistance",
            "inductance",
            "torque_constant",
            "back_emf_constant",
            "viscous_friction",
            "rotor_inertia",
        ):
            _require_positive(f"MotorParams.{name}", getattr(self, name))

    @property
    def electrical_time_constant(self) -> float:
        """L/R in seconds."""
        return self.inductance / self.resistance

    @property
    def speed_damping(self) -> float:
        """B·R + Km·Kb in V·N·m·s/(rad·A): the 'BR + Kb' term of the paper's eq. (1)."""
        return self.viscous_friction * self.resistance + (
            self.torque_constant * self.back_emf_constant
        )

    def no_load_speed(self, voltage: float) -> float:
        """Steady free-running rotor speed in rad/s: V·Km / (B·R + Km·Kb)."""
        return voltage * self.torque_constant / self.speed_damping

    def no_load_current(self, voltage: float) -> float:
        """Steady free-running current in A: B·ω/Km (the torque that balances B)."""
        return self.viscous_friction * self.no_load_speed(voltage) / self.torque_constant

    def stall_torque(self, voltage: float) -> float:
        """Torque at zero speed in N·m: Km·V/R."""
        return self.torque_constant * voltage / self.resistance


#: Table I of the paper (PMDC motor parameters).
TABLE_I = MotorParams(
    resistance=2.0,  # Ω, Table I
    inductance=0.030,  # H (30 mH), Table I
    torque_constant=0.1,  # N·m/A, Table I
    back_emf_constant=0.1,  # V·s/rad, Table I
    viscous_friction=0.2,  # N·m·s/rad, Table I
    rotor_inertia=2e-5,  # kg·m², Table I
)


@dataclass(frozen=True)
class DriveParams:
    """Lead screw and supply: the design choices argued in the physics section (docs/physics.md)."""

    lead: float  # m of carriage travel per screw revolution
    supply_voltage: float  # V, the bang-bang amplitude ±V and the drive's limit

    def __post_init__(self) -> None:
        _require_positive("DriveParams.lead", self.lead, "m")
        _require_positive("DriveParams.supply_voltage", self.supply_voltage, "V")

    @property
    def gear(self) -> float:
        """Screw transmission ratio in rad/m: rotor angle per metre of travel, 2π/lead."""
        return 2.0 * math.pi / self.lead

    def jaw_speed(self, motor: MotorParams) -> float:
        """No-load jaw speed in m/s at full voltage."""
        return motor.no_load_speed(self.supply_voltage) / self.gear

    def stall_force(self, motor: MotorParams) -> float:
        """Jaw force in N at zero speed and full voltage: Km·V/R·2π/lead."""
        return motor.stall_torque(self.supply_voltage) * self.gear


#: 50 mm lead, 24 V supply: 46.6 mm/s no-load, 151 N stall (docs/physics.md, "Physics").
DEFAULT_DRIVE = DriveParams(lead=0.050, supply_voltage=24.0)

#: Load-cell rating of the paper's experiment: 15 kg (USB30 PARCELL) × 9.80665 m/s².
LOAD_CELL_RATING_N = 15.0 * 9.80665

#: Motor encoder (Bourns optical, 256 lines read in quadrature): counts per rotor revolution.
ENCODER_COUNTS_PER_REV = 1024

#: m: how far short of the carriage's end stop (0.100 m of travel, gripper.xml) the travel
#: guard stops the drive. At the 46.6 mm/s no-load speed the jaw coasts about 0.7 mm on the
#: decaying current once the drive is cut (L/R = 15 ms), and the in-step supervisor looks
#: every 10 ms (0.5 mm of travel): 5 mm leaves a margin of about 4.
JAW_END_MARGIN = 0.005

#: m of jaw travel a grip cycle opens to: a 5 mm gap before the spring objects' faces (the
#: jaw touches them at 10 mm of travel, :attr:`pso_mujoco.model.plant.Plant.contact_travel`).
OPEN_POSITION = 0.005


@dataclass(frozen=True)
class SimParams:
    """Integration settings (docs/physics.md, "Physics": why these)."""

    timestep: float  # s, physics step
    integrator: str  # MuJoCo integrator name

    def __post_init__(self) -> None:
        if not (math.isfinite(self.timestep) and self.timestep > 0):
            raise ValueError(
                f"SimParams.timestep must be finite and > 0 (s), got {self.timestep!r}"
            )


#: 0.5 ms steps: 30 per electrical time constant, two per 1 kHz control period. MuJoCo's
#: Euler integrator treats joint (and reflected screw) damping implicitly, which is what
#: the 0.1 ms mechanical pole needs; unlike implicitfast it adds no velocity derivative of
#: the native dcmotor's force, so the two motor backends integrate alike (docs/physics.md).
DEFAULT_SIM = SimParams(timestep=5e-4, integrator="euler")


OBJECT_KINDS = ("spring", "flex", "user", "sls")


@dataclass(frozen=True)
class ObjectParams:
    """A gripped object. Linear objects are a rigid pad on a spring.

    ``kind="user"`` is a user's own object MJCF at ``path`` (see
    :func:`pso_mujoco.model.scene.load_user_object`); its stiffness and max_compression
    are what the file declares, or nan where it declares nothing.

    ``kind="sls"`` is a viscoelastic pad, a standard linear solid (Zener): the spring
    pad's geometry, its spring ``stiffness`` the long-term stiffness K∞, in parallel with
    a Maxwell arm (a spring K1 in series with a dashpot c1), given as a user measures it:
    ``instantaneous_stiffness`` K0 = K∞ + K1 (> K∞) and ``relaxation_time`` τ = c1/K1, the
    time constant of a held squeeze's relaxation to K∞ (:func:`maxwell_arm`). ``damping``
    is the pad's own (parallel) damping, as on a spring pad. Both fields are 0 on the
    other kinds.
    """

    name: str
    kind: str  # "spring" (pad on a slide spring), "flex" (flexcomp), "user" (a user's MJCF)
    # or "sls" (viscoelastic pad; stiffness: the long-term K∞)
    stiffness: float  # N/m, spring rate of the object (flex: small-strain estimate; user: nan
    # if not declared)
    damping: float  # N·s/m, object's internal damping
    max_compression: float  # m, the spring bottoms out beyond this (rigid stop; user: nan if
    # not declared)
    description: str
    path: str = ""  # the object's MJCF file (user objects only)
    instantaneous_stiffness: float = 0.0  # N/m, K0 = K∞ + K1 of an "sls" object (else 0)
    relaxation_time: float = 0.0  # s, τ = c1/K1 of an "sls" object (else 0)

    def __post_init__(self) -> None:
        if self.kind not in OBJECT_KINDS:
            raise ValueError(
                f"ObjectParams.kind must be 'spring', 'flex', 'user' or 'sls', got {self.kind!r}")
        if self.kind == "user":
            if not (isinstance(self.path, str) and self.path):
                raise ValueError(f"ObjectParams.path: a user object needs its MJCF file, got "
                                 f"{self.path!r}")
            for name, unit in (("stiffness", "N/m"), ("max_compression", "m")):
                value = getattr(self, name)
                if not math.isnan(value):  # nan: not declared by the file
                    _require_positive(f"ObjectParams.{name}", value, unit)
        else:
            _require_positive("ObjectParams.stiffness", self.stiffness, "N/m")
            _require_positive("ObjectParams.max_compression", self.max_compression, "m")
        if not (math.isfinite(self.damping) and self.damping >= 0):
            raise ValueError(f"ObjectParams.damping must be finite and >= 0, got {self.damping!r}")
        if self.kind == "sls":
            _require_positive("ObjectParams.relaxation_time", self.relaxation_time, "s")
            _require_positive("ObjectParams.instantaneous_stiffness",
                              self.instantaneous_stiffness, "N/m")
            if not self.instantaneous_stiffness > self.stiffness:
                raise ValueError(
                    f"ObjectParams.instantaneous_stiffness (K0, {self.instantaneous_stiffness!r}"
                    f" N/m) must exceed the long-term stiffness (K∞, {self.stiffness!r} N/m) of "
                    "a viscoelastic object")
        elif (self.instantaneous_stiffness, self.relaxation_time) != (0.0, 0.0):
            raise ValueError(f"ObjectParams.instantaneous_stiffness and relaxation_time are for "
                             f"kind 'sls' only; a {self.kind} object leaves them 0")

    @property
    def rise_stiffness(self) -> float:
        """N/m: the stiffness that bounds how fast the force can rise at a given jaw speed
        (dF/dt <= K·v): the instantaneous K0 = K∞ + K1 of a viscoelastic ("sls") object,
        whose Maxwell arm is stiff to a fast squeeze, else ``stiffness``. The speed-limited
        floor and the load cell's plausibility bound use it."""
        return self.instantaneous_stiffness if self.kind == "sls" else self.stiffness


#: m of free play a spring pad's joint has past its rest length (its range's upper end).
SPRING_FREE_PLAY = 0.002


def spring_joint(obj: ObjectParams) -> tuple[float, float, tuple[float, float]]:
    """A spring object's joint: (stiffness N/m, damping N·s/m, range (m, m)).

    The one definition the scene builder, :meth:`Plant.swap_object` and batch mode's
    per-simulation objects all write.
    """
    return obj.stiffness, obj.damping, (-obj.max_compression, SPRING_FREE_PLAY)


#: kg, the Maxwell arm's internal node of an "sls" object (between its spring K1 and its
#: dashpot c1; the ideal element has none). A slide joint needs a mass; MuJoCo's Euler step
#: treats the dashpot (joint damping) implicitly, so the node's fast mode c1/m (2.5e8 1/s on
#: the gel) is stable (at steps under 2τ). The node's only trace is m·s² in m·s² + c1·s + K1: it
#: shortens the relaxation time by m·K1/c1², 8e-9 on the gel (0.8 % even at 1 kg; the
#: Euler step's own error on it is −h/(2τ), −0.05 % at 0.5 ms). docs/physics.md, "Design choices";
#: tests/test_viscoelastic.py.
MAXWELL_NODE_MASS = 1e-6


def maxwell_arm(obj: ObjectParams) -> tuple[float, float]:
    """An "sls" object's Maxwell arm: (spring K1 = K0 − K∞ N/m, dashpot c1 = K1·τ N·s/m).

    Relations of the standard linear solid: a squeeze x0 held from t = 0 pushes back with
    F(t) = K∞·x0 + K1·x0·exp(−t/τ); a force F held from t = 0 creeps to F/K∞ with the time
    constant τ_creep = c1·(K∞ + K1)/(K∞·K1) = τ·K0/K∞ (from F/K0 at once).
    """
    if obj.kind != "sls":
        raise ValueError(f"maxwell_arm: {obj.name!r} is a {obj.kind} object, not an sls one")
    k1 = obj.instantaneous_stiffness - obj.stiffness
    return k1, k1 * obj.relaxation_time


def check_swap(current: ObjectParams, new: ObjectParams, *, what: str = "swap_object") -> None:
    """Raise ValueError unless ``new`` can replace ``current`` mid-run (both spring objects).

    The spring pads share one geometry, so a swap writes :func:`spring_joint` into the
    model; the sponge, viscoelastic (sls) and user objects have bodies of their own (make
    a new plant).
    """
    for obj in (current, new):
        if obj.kind != "spring":
            raise ValueError(
                f"{what}: {current.name!r} -> {new.name!r}: {obj.name!r} is a {obj.kind} "
                "object; only spring objects (soft, nominal, hard) can be swapped mid-run")


#: Mass of a spring object's rigid pad, kg (10 mm of polymer over 60 × 60 mm).
SPRING_PAD_MASS = 0.020


#: Damping ratio of a spring object's pad: overdamped, as foam is.
SPRING_PAD_DAMPING_RATIO = 2.0


def _pad_damping(stiffness: float) -> float:
    """c = 2·ζ·√(k·m_pad), N·s/m: the spring pad's damping."""
    return 2.0 * SPRING_PAD_DAMPING_RATIO * math.sqrt(stiffness * SPRING_PAD_MASS)


#: The objects a user can grip. soft → nominal is the paper's 200 ↔ 1000 N/m change (Sec. V).
#: Each spring object's damping makes its 20 g pad overdamped (ζ = 2), as foam is. A lightly
#: damped pad (ζ ≈ 0.1) rings at √(k/m_pad), and even a critically damped one (ζ = 1), jolted
#: by bang-bang switching, runs ahead of the jaw, loses contact and hits it again: load-cell
#: spikes of 2-4 N that a real compliant object does not give.
#: The gel's numbers are chosen, not a measured material: its instantaneous stiffness is
#: nominal's (the close is nominal's), and half of it relaxes with τ = 0.5 s, inside the grip
#: cycle's 1 s hold: a 10 N squeeze held still keeps 5.7 N after 1 s, so the force control
#: must keep closing through the hold (some 5 mm in 1 s). Its pad is damped as the others.
OBJECTS: dict[str, ObjectParams] = {
    obj.name: obj
    for obj in (
        ObjectParams(
            name="soft",
            kind="spring",
            stiffness=200.0,  # N/m, the paper's changed environment (Sec. V)
            damping=_pad_damping(200.0),  # N·s/m: ζ = 2 on the pad (see above)
            max_compression=0.080,  # m: 16 N at the stop, beyond the 10 N command
            description="linear spring pad, 200 N/m (paper, changed environment)",
        ),
        ObjectParams(
            name="nominal",
            kind="spring",
            stiffness=1000.0,  # N/m, the paper's nominal environment (Sec. V, eq. 6)
            damping=_pad_damping(1000.0),  # N·s/m
            max_compression=0.060,  # m: 60 N at the stop
            description="linear spring pad, 1000 N/m (paper, nominal environment)",
        ),
        ObjectParams(
            name="hard",
            kind="spring",
            stiffness=5000.0,  # N/m, five times nominal
            damping=_pad_damping(5000.0),  # N·s/m
            max_compression=0.040,  # m: 200 N at the stop, above the stall force
            description="linear spring pad, 5000 N/m",
        ),
        ObjectParams(
            name="sponge",
            kind="flex",
            stiffness=596.0,  # N/m, small-strain slope on 2..10 mm of squeeze, measured
            # (tests/test_sponge.py)
            damping=0.0,  # N·s/m; the foam's loss is joint frictionloss in sponge.xml
            max_compression=0.060,  # m, nominal usable squeeze
            description="deformable flexcomp sponge, stiffening with compression",
        ),
        ObjectParams(
            name="gel",
            kind="sls",
            stiffness=500.0,  # N/m, K∞: a held 10 N settles at 20 mm of squeeze
            instantaneous_stiffness=1000.0,  # N/m, K0 = K∞ + K1: nominal's, at first touch
            relaxation_time=0.5,  # s, τ: a held squeeze loses 63 % of its excess force in
            # 0.5 s, within the 1 s hold (a 10 N squeeze held still: 5.7 N after 1 s)
            damping=_pad_damping(1000.0),  # N·s/m: ζ = 2 on the pad at K0, as the pads
            max_compression=0.060,  # m: 30 N at the stop, relaxed
            description="viscoelastic pad (standard linear solid), 1000 N/m relaxing to "
                        "500 N/m, tau 0.5 s",
        ),
    )
}


def object_params(name: str) -> ObjectParams:
    """The object called ``name``, with a "did you mean" on a typo."""
    try:
        return OBJECTS[name]
    except KeyError:
        raise ValueError(_unknown_name_message("object", name, OBJECTS)) from None


# --- issue 14, item 2: the motor drive's hardware realism (both off by default) --------------
#: 1/K, the temperature coefficient of copper's resistance near room temperature (the
#: annealed-copper standard, IEC 60028: 0.00393 /K at 20 °C): the value for a copper winding.
COPPER_TEMPERATURE_COEFFICIENT = 0.00393


@dataclass(frozen=True)
class CurrentLimit:
    """A driver current limit: the drive holds the armature current within ±``current``.

    The callback backend clamps the current itself (MuJoCo's ``actrange`` on the current
    activation, or the callback with motor heating on); the native ``<dcmotor>`` has only a
    torque clamp, its ``saturation`` (docs/physics.md, "Motor drive realism").
    At stall the jaw force
    is ``N·Km·min(I_max, V/R)``, N = 2π/lead.
    """

    current: float  # I_max, A: |i| <= I_max (a datasheet's or a driver's setting)

    def __post_init__(self) -> None:
        _require_positive("CurrentLimit.current", self.current, "A")

    def stall_force(self, motor: MotorParams, drive: DriveParams) -> float:
        """Jaw force in N at zero speed and full voltage: N·Km·min(I_max, V/R)."""
        stall_current = min(self.current, drive.supply_voltage / motor.resistance)
        return drive.gear * motor.torque_constant * stall_current


@dataclass(frozen=True)
class ThermalParams:
    """Motor heating: the winding's resistance rises with its temperature T (°C).

        R(T) = R0·(1 + α (T − T0)),  C_th dT/dt = i² R(T) − (T − T_amb)/R_th

    with R0 the motor's resistance (MotorParams.resistance, at T0). MuJoCo's ``<dcmotor>``
    ``thermal`` model, whose state is the rise T − T_amb (docs/physics.md, "Motor drive realism").
    The values are the user's (a datasheet's winding-to-ambient thermal resistance and
    winding time constant); there is no default motor to take them from.
    """

    thermal_resistance: float  # R_th, K/W, winding to ambient
    thermal_capacitance: float  # C_th, J/K, the winding's heat capacity
    temperature_coefficient: float = COPPER_TEMPERATURE_COEFFICIENT  # α, 1/K, of R
    reference_temperature: float = 25.0  # T0, °C, where R = R0 (datasheets: 25 °C)
    ambient_temperature: float = 25.0  # T_amb, °C: the surroundings, and the start

    def __post_init__(self) -> None:
        _require_positive("ThermalParams.thermal_resistance", self.thermal_resistance, "K/W")
        _require_positive("ThermalParams.thermal_capacitance", self.thermal_capacitance, "J/K")
        alpha = self.temperature_coefficient
        if not (isinstance(alpha, (int, float)) and math.isfinite(alpha) and alpha >= 0):
            raise ValueError(f"ThermalParams.temperature_coefficient must be finite and >= 0 "
                             f"(1/K), got {alpha!r}")
        for name in ("reference_temperature", "ambient_temperature"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)
                    and value > -273.15):
                raise ValueError(f"ThermalParams.{name} must be finite and above absolute "
                                 f"zero (°C, > -273.15), got {value!r}")

    @property
    def time_constant(self) -> float:
        """R_th·C_th in s: the winding's thermal time constant with R held."""
        return self.thermal_resistance * self.thermal_capacitance

    def resistance(self, motor: MotorParams, temperature: float) -> float:
        """R(T) in Ω at winding temperature ``temperature`` (°C)."""
        return motor.resistance * (
            1.0 + self.temperature_coefficient * (temperature - self.reference_temperature))

    def constant_current_rise(self, motor: MotorParams, current: float, time: float,
                              start: float = 0.0) -> float:
        """K, T(t) − T_amb at a constant current, from the rise ``start`` at t = 0.

        The ODE is linear then: C_th dθ/dt = a − b θ, a = i² R(T_amb), b = 1/R_th − i² R0 α,
        so θ = θ_ss + (start − θ_ss) e^(−b t/C_th), θ_ss = a/b (b <= 0: thermal runaway,
        no steady state; the exponential holds all the same).
        """
        a = current**2 * self.resistance(motor, self.ambient_temperature)
        b = 1.0 / self.thermal_resistance - current**2 * motor.resistance * (
            self.temperature_coefficient)
        if b == 0.0:
            return start + a * time / self.thermal_capacitance
        return start + (a / b - start) * -math.expm1(-b * time / self.thermal_capacitance)


#: °C, the hottest a class-F winding's insulation is rated for (IEC 60085, thermal class
#: 155): the usual class of small industrial DC motors; a winding past it burns out.
INSULATION_CLASS_F = 155.0



def stall_heating(thermal: ThermalParams, motor: MotorParams, drive: DriveParams,
                  current_limit: CurrentLimit | None = None) -> tuple[float, float, float]:
    """(stall current A, loop gain I²·R0·α·R_th, steady rise K) of a winding held at a
    full-voltage stall.

    At the stall current I = min(I_max, V/R(T_amb)) a constant current heats without bound
    when I²·R0·α·R_th >= 1 (``ThermalParams.constant_current_rise``'s b <= 0). With a voltage
    drive the current falls as R(T) rises, so the stall settles where θ/R_th = I(T)²·R(T),
    I(T) = min(I_max, V/R(T)) (bisection to the last bit; one root: the left side rises, the
    right side falls once the voltage limits the current).
    """
    volts = drive.supply_voltage
    limit = math.inf if current_limit is None else current_limit.current
    start = min(limit, volts / thermal.resistance(motor, thermal.ambient_temperature))
    loop_gain = start**2 * motor.resistance * thermal.temperature_coefficient * (
        thermal.thermal_resistance)

    def excess(rise: float) -> float:  # W: heating less cooling at the rise θ
        resistance = thermal.resistance(motor, thermal.ambient_temperature + rise)
        if resistance <= 0:
            return -math.inf
        current = min(limit, volts / resistance)
        return current**2 * resistance - rise / thermal.thermal_resistance

    low, high = 0.0, 1.0
    while excess(high) > 0 and high < 1e7:
        high *= 2.0
    for _ in range(200):
        middle = 0.5 * (low + high)
        low, high = (middle, high) if excess(middle) > 0 else (low, middle)
    return start, loop_gain, 0.5 * (low + high)


def stall_heating_warning(thermal: ThermalParams, motor: MotorParams, drive: DriveParams,
                          current_limit: CurrentLimit | None = None,
                          insulation: float = INSULATION_CLASS_F) -> str | None:
    """One line if the winding, held at a full-voltage stall, runs away (I²·R0·α·R_th >= 1
    at the stall current) or settles past the insulation class (issue 23, item 5); None
    otherwise (:func:`stall_heating`)."""
    start, loop_gain, rise = stall_heating(thermal, motor, drive, current_limit)
    volts = drive.supply_voltage
    winding = thermal.ambient_temperature + rise
    parts = []
    if loop_gain >= 1:
        parts.append(f"I²·R0·α·R_th = {loop_gain:.3g} >= 1 at the stall current {start:.3g} A "
                     "(a constant current there heats without bound)")
    if winding > insulation:
        parts.append(f"its steady state is +{rise:.3g} K ({winding:.4g} °C), past the "
                     f"{insulation:g} °C of its insulation class")
    if not parts:
        return None
    return (f"pso_mujoco: motor heating at a {volts:g} V stall (R_th {thermal.thermal_resistance:g}"
            f" K/W, α {thermal.temperature_coefficient:g} /K, R0 {motor.resistance:g} Ω): "
            + "; ".join(parts))


__all__ += ["COPPER_TEMPERATURE_COEFFICIENT", "CurrentLimit", "INSULATION_CLASS_F", "ThermalParams",
            "stall_heating", "stall_heating_warning"]


# --- the lead screw's friction and backlash (issue 14, item 2; off by default) ----------------
#: m: the widest backlash a plant may give. A dead zone wider than the 5 mm gap a grip cycle
#: opens to before the spring objects (OPEN_POSITION) is no longer a screw's play.
MAX_BACKLASH = 0.005

#: kg: the nut's share of the 0.1 kg moving mass (gripper.xml: "carriage block and nut"),
#: used only with backlash, where the nut and the carriage move apart. A brass nut of
#: 22 mm x 24 mm on the 12 mm screw, relieved around its flange, is about 30 g; the carriage
#: keeps the other 70 g, so the moving mass, and every closed form without backlash, is the
#: same.
NUT_MASS = 0.030

#: The backlash coupling's solver parameters (the nut-carriage tendon limit): solref 2 ms
#: (4 steps of 0.5 ms, like the carriage's end stop in gripper.xml) with solimp 0.999 gives
#: a static stiffness of 1.3e7 N/m on the paper's plant (measured: 11 um at 150 N, against
#: the 0.2 mm of a typical dead zone; 0.99 would give 1.4e6 N/m, 0.1 mm at 150 N).
BACKLASH_SOLREF = (0.002, 1.0)
BACKLASH_SOLIMP = (0.999, 0.999, 0.001, 0.5, 2.0)


def thread_efficiencies(lead: float, mean_diameter: float, friction_coefficient: float,
                        thread_angle: float = 0.0) -> tuple[float, float]:
    """(forward, back-drive) efficiency of a sliding power screw, the textbook closed forms.

    Lead angle λ: tan λ = lead / (π d_m). Friction angle φ = atan μ', where a thread of
    included angle 2α (0 square, 29° Acme, 30° metric trapezoidal; radians here) presses
    its flanks harder: μ' = μ / cos α_n, tan α_n = tan α cos λ. Then

        η_f = tan λ / tan(λ + φ)      (the motor drives the load)
        η_b = tan(λ − φ) / tan λ      (the load drives the motor; <= 0: self-locking)

    (Shigley's Mechanical Engineering Design, "Power screws".) ValueError if λ + φ >= 90°:
    such a screw cannot be driven at all.
    """
    _require_positive("lead", lead, "m")
    _require_positive("mean_diameter", mean_diameter, "m")
    if not (math.isfinite(friction_coefficient) and friction_coefficient >= 0):
        raise ValueError(f"friction_coefficient must be finite and >= 0, got "
                         f"{friction_coefficient!r}")
    if not (math.isfinite(thread_angle) and 0 <= thread_angle < math.pi):
        raise ValueError(f"thread_angle must be in [0, pi) rad (the included angle), got "
                         f"{thread_angle!r}")
    lead_angle = math.atan(lead / (math.pi * mean_diameter))
    flank = math.atan(math.tan(thread_angle / 2) * math.cos(lead_angle))
    friction_angle = math.atan(friction_coefficient / math.cos(flank))
    if lead_angle + friction_angle >= math.pi / 2:
        raise ValueError(
            f"a lead angle of {math.degrees(lead_angle):.3g} deg and a friction angle of "
            f"{math.degrees(friction_angle):.3g} deg add up to 90 deg or more: the screw "
            "cannot be driven")
    return (math.tan(lead_angle) / math.tan(lead_angle + friction_angle),
            math.tan(lead_angle - friction_angle) / math.tan(lead_angle))


def thread_back_efficiency_range(forward: float) -> tuple[float, float]:
    """(lowest, highest) back-drive efficiency a sliding thread of forward efficiency
    ``forward`` can have: (2 − 1/η_f, 1/(2 − η_f)).

    From :func:`thread_efficiencies` with η_f fixed (tan(λ + φ) = tan λ/η_f): the lead angle
    λ → 0 gives η_b → 2 − 1/η_f, and λ → 90° (φ → 0 with it) gives η_b → 1/(2 − η_f); η_b
    moves monotonically between (issue 23, item 5). So η_f = 1 (no friction) forces η_b = 1,
    and a self-locking thread (η_b <= 0) has η_f <= 1/2 (< 1/2 at any real lead angle).
    """
    return 2.0 - 1.0 / forward, 1.0 / (2.0 - forward)


@dataclass(frozen=True)
class ScrewParams:
    """The lead screw's friction and backlash; the default is today's ideal screw.

    Forces are referred to the carriage (N at the nut). Coulomb friction F_c is the drag a
    drive must overcome to move the unloaded nut (breakaway); viscous friction b_s adds
    b_s·v. The efficiencies make the thread's friction grow with its axial load W: the
    motor advances a load with N·T = W/η_f, a load back-drives the motor only if W·η_b
    beats the drive's holding force, and η_b <= 0 is a self-locking screw: with the drive
    cut it holds any load. A datasheet gives η_f (often with "self-locking" or a back-drive
    efficiency), or the thread (lead, mean diameter, the nut's friction coefficient):
    :meth:`from_thread`. Backlash δ is a dead zone between nut and carriage: the carriage
    moves ±δ/2 about the nut and the nut transmits no force across it. docs/physics.md, "Lead-screw
    friction and backlash".
    """

    coulomb_friction: float = 0.0  # F_c, N at the nut (0: none)
    viscous_friction: float = 0.0  # b_s, N·s/m at the nut (0: none)
    forward_efficiency: float = 1.0  # η_f, in (0, 1] (1: no thread friction)
    back_efficiency: float = 1.0  # η_b, at most 1; <= 0: self-locking (1: no friction)
    backlash: float = 0.0  # δ, m: the dead zone's width (0: none)

    def __post_init__(self) -> None:
        for name, unit in (("coulomb_friction", "N"), ("viscous_friction", "N·s/m"),
                           ("backlash", "m")):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"ScrewParams.{name} must be finite and >= 0 ({unit}), "
                                 f"got {value!r}")
        if self.backlash > MAX_BACKLASH:
            raise ValueError(f"ScrewParams.backlash must be at most {MAX_BACKLASH} m, got "
                             f"{self.backlash!r}")
        forward, back = self.forward_efficiency, self.back_efficiency
        if not (isinstance(forward, (int, float)) and math.isfinite(forward)
                and 0 < forward <= 1):
            raise ValueError(f"ScrewParams.forward_efficiency must be in (0, 1], got "
                             f"{forward!r}")
        if not (isinstance(back, (int, float)) and math.isfinite(back) and back <= 1):
            raise ValueError(f"ScrewParams.back_efficiency must be finite and at most 1 "
                             f"(<= 0: self-locking), got {back!r}")
        low, high = thread_back_efficiency_range(forward)
        if not (low <= back <= high) or (back <= 0 and not forward < 0.5):
            raise ValueError(
                f"ScrewParams: forward_efficiency {forward!r} with back_efficiency {back!r} is "
                f"no sliding thread's: a thread of forward efficiency η_f has 2 − 1/η_f <= "
                f"η_b <= 1/(2 − η_f), here {low:.6g} .. {high:.6g} (a self-locking one, "
                "η_b <= 0, has η_f < 0.5; ScrewParams.from_thread gives both from the thread)")

    @classmethod
    def from_thread(cls, *, lead: float, mean_diameter: float, friction_coefficient: float,
                    thread_angle: float = 0.0, **others) -> ScrewParams:
        """A screw whose efficiencies follow from its thread (:func:`thread_efficiencies`);
        ``others``: the other fields."""
        forward, back = thread_efficiencies(lead, mean_diameter, friction_coefficient,
                                            thread_angle)
        return cls(forward_efficiency=forward, back_efficiency=back, **others)

    @property
    def friction_factors(self) -> tuple[float, float]:
        """(c_f, c_b) = (1/η_f − 1, 1 − η_b): the thread's friction per newton of axial load
        when the motor drives it and when the load back-drives it."""
        return 1.0 / self.forward_efficiency - 1.0, 1.0 - self.back_efficiency

    @property
    def self_locking(self) -> bool:
        """True if a load cannot back-drive the screw (η_b <= 0)."""
        return self.back_efficiency <= 0

    @property
    def thread_friction(self) -> bool:
        """Whether the screw has dry friction (Coulomb or load-dependent): the part the scene
        builds as a callback (pso_mujoco.model.screw)."""
        return (self.coulomb_friction > 0 or self.forward_efficiency < 1
                or self.back_efficiency < 1)

    def stall_force(self, motor: MotorParams, drive: DriveParams,
                    voltage: float | None = None) -> float:
        """N: the force the jaw holds against a rigid object at ``voltage`` (default the
        supply), η_f·(N·Km·V/R − F_c): the load the drive advances against at zero speed."""
        volts = drive.supply_voltage if voltage is None else voltage
        return self.forward_efficiency * (
            drive.gear * motor.stall_torque(volts) - self.coulomb_friction)

    def damping(self, motor: MotorParams, drive: DriveParams) -> float:
        """N·s/m at the jaw with the motor's terminals shorted (V = 0 through the driver):
        N²·(B + Km·Kb/R) + b_s."""
        return drive.gear ** 2 * (motor.viscous_friction + motor.torque_constant
                                  * motor.back_emf_constant / motor.resistance) \
            + self.viscous_friction


#: Today's ideal screw: no friction of its own, no backlash (the default of every scene).
IDEAL_SCREW = ScrewParams()


# --- issue 21: the servo a plant file may ask for, and the rig's moving mass ------------------
#: kg, the moving mass at the jaw: carriage block, nut and moving jaw (models/gripper.xml's
#: carriage_block). The servo design reflects it to the rotor as m/N²
#: (docs/controller.md, "Inner-loop
#: gains").
MOVING_MASS = 0.1


@dataclass(frozen=True)
class ServoParams:
    """What a plant file's ``[servo]`` asks of the inner position loop (None: automatic).

    Either a target, ``bandwidth`` ωn (rad/s) with ``damping_ratio`` ζ (either may be left
    to the automatic one), placed on the full-order model
    (:func:`pso_mujoco.control.servo.design_servo`), or the gains themselves, ``kp`` and
    ``kd``, used as given (their poles are computed and an unstable loop is refused).
    """

    bandwidth: float | None = None  # ωn, rad/s, of the placed dominant pair (None: automatic)
    damping_ratio: float | None = None  # ζ of that pair (None: 0.8)
    kp: float | None = None  # V/rad, with kd: gains as given
    kd: float | None = None  # V·s/rad (may be < 0: the motor damps more than ζ asks)

    def __post_init__(self) -> None:
        gains = (self.kp is None, self.kd is None)
        if gains[0] != gains[1]:
            raise ValueError("ServoParams: kp and kd go together (the gains as given)")
        if not gains[0] and (self.bandwidth is not None or self.damping_ratio is not None):
            raise ValueError("ServoParams: give the gains (kp, kd) or a target (bandwidth, "
                             "damping_ratio), not both")
        for name in ("bandwidth", "damping_ratio", "kp"):
            value = getattr(self, name)
            if value is not None:
                _require_positive(f"ServoParams.{name}", value)
        if self.kd is not None and not math.isfinite(self.kd):
            raise ValueError(f"ServoParams.kd must be finite, got {self.kd!r}")

    @property
    def gains_given(self) -> bool:
        return self.kp is not None


__all__ += ["MOVING_MASS", "ServoParams"]


#: m, the carriage's travel in models/gripper.xml (0..0.100 m; the end stop leaves the jaw
#: 10 mm from the fixed jaw): the longest stroke the scene's geometry has room for.
STROKE = 0.100

#: m of travel at which the jaw touches a spring pad (its face; scene: contact_travel).
SPRING_CONTACT_TRAVEL = 0.010


@dataclass(frozen=True)
class RigParams:
    """The rest of the rig a plant file's ``[rig]`` describes; the defaults are the paper's.

    The force limit follows from the load cell: ``load_cell_rating / safety_factor`` (the
    paper's rig trips at its 15 kg cell's rating: factor 1). The supply is the
    :class:`DriveParams`' (``[drive] supply_voltage``), not repeated here.
    """

    moving_mass: float = MOVING_MASS  # kg, carriage, nut and moving jaw
    stroke: float = STROKE  # m, the carriage's travel to its end stop
    load_cell_rating: float = 15.0 * 9.80665  # N, the paper's 15 kg USB30 PARCELL
    safety_factor: float = 1.0  # the force limit is the rating over this (>= 1)
    control_rate: float = 1000.0  # Hz, the controller's sample rate (sample-and-hold)
    force_command: float = 10.0  # N, the grip cycle's command (the paper's test)
    force_band: float = 2.0  # N, the bang-bang band ±E about the command (paper: E_U = 2 N)

    def __post_init__(self) -> None:
        for name, unit in (("moving_mass", "kg"), ("stroke", "m"), ("load_cell_rating", "N"),
                           ("control_rate", "Hz"), ("force_command", "N"),
                           ("force_band", "N")):
            _require_positive(f"RigParams.{name}", getattr(self, name), unit)
        if not (math.isfinite(self.safety_factor) and self.safety_factor >= 1.0):
            raise ValueError(f"RigParams.safety_factor must be finite and >= 1, got "
                             f"{self.safety_factor!r}")
        if not SPRING_CONTACT_TRAVEL + 0.005 <= self.stroke <= STROKE * (1 + 1e-12):
            raise ValueError(f"RigParams.stroke must be in [15 mm, {STROKE * 1e3:g} mm] (the "
                             f"objects' faces are at 10 mm of travel; the scene has room for "
                             f"{STROKE * 1e3:g} mm), got {self.stroke!r} m")
        if not self.force_band < self.force_command:
            raise ValueError(f"RigParams.force_band ({self.force_band!r} N) must be below the "
                             f"force_command ({self.force_command!r} N)")
        if not self.force_command < self.force_limit:
            raise ValueError(f"RigParams.force_command ({self.force_command!r} N) must be below "
                             f"the force limit, load_cell_rating/safety_factor = "
                             f"{self.force_limit:.4g} N")

    @property
    def force_limit(self) -> float:
        """N, the force at which the controller cuts the drive: the rating over the factor."""
        return self.load_cell_rating / self.safety_factor

    @property
    def control_period(self) -> float:
        """s, 1/control_rate."""
        return 1.0 / self.control_rate


#: The paper's rig: 0.1 kg moving, 100 mm stroke, 147 N load cell (factor 1), 1 kHz, 10 N ± 2 N.
PAPER_RIG = RigParams()

__all__ += ["PAPER_RIG", "RigParams", "SPRING_CONTACT_TRAVEL", "STROKE"]


# --- issue 23: the jaw-object interface -----------------------------------------------------
#
# Measured (pso_mujoco.model.sweep, tests/test_contact_band.py; nominal, 0.5 ms step, the
# reading against the F/V of docs/physics.md):
# with MuJoCo's Euler integrator the jaw-object contact is
# the compliant element in the controller's band (10 Hz -5.2 %, 25 Hz -21.5 %/+13 deg, 50 Hz
# +10.7 %/+52 deg; a ±24 V relay through the hold throws the pad off the jaw). The cause is
# the integrator, not the contact's stiffness: Euler solves the constraint forces in the
# metric M but integrates the velocities in M + h·D, and at the jaw h·D = 0.5 ms x 3158 N·s/m
# = 1.58 kg against M = J·N² + m_c = 0.416 kg, so the jaw answers a contact force 4.8 times
# more sluggishly than the solver assumed. A near-hard contact (solimp 0.999) or a stiff
# spring behind the pad is worse under Euler (+20 % at 10 Hz: the mismatch bites harder).
# MuJoCo's "discrete" integrator (MuJoCo >= 3.14) solves the constraints in the metric it
# integrates in, M + h·D + h²·K; with it the same contact (gripper.xml's jaw_pad class,
# solref 2 ms, solimp 0.9-0.95) follows the transfer function with each mechanical s
# replaced by implicit Euler's backward difference within 1 %/0.5 deg from 1 to 50 Hz
# (sweep.backward_difference_force), and the continuous form within 2 %/3 deg to 25 Hz.

#: The jaw-object interface a scene can use: "implicit" (the default wherever MuJoCo's
#: discrete integrator supports the scene: the contact integrated by MuJoCo's "discrete"
#: integrator, which solves it in the integration metric M + h·D + h²·K) or "soft" (the
#: same contact integrated by Euler: rounds 1-2's plant, and the one for the sponge's flex,
#: screw thread friction and a plant file's named integrator; scene.resolve_contact).
CONTACT_MODELS = ("soft", "implicit")

#: The callback motor's current update over a step (pso_mujoco.model.motor): "exact", the
#: armature circuit's exact solution over the held voltage and back-EMF (zero-order hold),
#: is the default since issue 23: with the implicit contact it takes the load cell's
#: reading to 1.74 % at 25 Hz on nominal where "euler" (the literal forward-Euler update
#: of rounds 1-2, the one MuJoCo's dcmotor shares) leaves +3.2 % (scripts/contact_band.py).
DEFAULT_CURRENT_UPDATE = "exact"

#: MuJoCo integrator the "implicit" interface runs (mjtIntegrator.mjINT_DISCRETE, MuJoCo's
#: changelog 3.14.0: "the constraint solve and the implicit velocity update merge into one
#: operation, performed in the effective metric M + hD + h²K").
IMPLICIT_CONTACT_INTEGRATOR = "discrete"

#: N/m, the interface's static stiffness (force over penetration at a held stall, measured
#: at 10 and 100 N, scripts in the h-contact report): "soft" 5.2e5-5.4e5 on every spring
#: object (1 % of series compliance on hard); "implicit" 7.9e5 on nominal and 1.1e6 on hard
#: (0.45 % on hard: the -0.43 % every frequency of the hard sweep shows). A soft constraint's
#: stiffness scales with the effective mass it acts on, here in the discrete metric, which
#: holds the pad's h·c (mujoco issues 1165, 732): not a number to put into the model.
IMPLICIT_CONTACT_STIFFNESS = {"nominal": 7.9e5, "hard": 1.1e6}
SOFT_CONTACT_STIFFNESS = 5.2e5

#: A load cell of its own (not in any model; why not: below). The paper's cell is rated
#: 15 kg (LOAD_CELL_RATING_N, 147 N). A strain-gauge cell of that rating deflects of order
#: 0.1 mm at full scale: 147 N / 0.15 mm ≈ 1e6 N/m, the low end of issue 23's 1e6-1e7 N/m
#: (an assumed, typical figure, not a datasheet's). Its moving mass: the jaw pad with the
#: cell's loaded end, 70 x 70 x 5 mm of aluminium ≈ 30 g (kg). Its damping: structural,
#: ζ ≈ 0.02 (steel flexure; assumed). Natural frequency √(k/m)/2π with the loaded mass
#: (Interface Inc., "Load Cell 301 Guide": the loaded case): 712 Hz with the 20 g pad on it,
#: above the 0.5 ms step's 1 kHz Nyquist rate and far above the band, so no one-step
#: integrator represents its own dynamics here (measured with a slide joint between carriage
#: and jaw pad, its strain as the reading, discrete integrator, against the continuous closed
#: form with the cell in it: +4.6..6.6 % and -9..-13 deg at 50 Hz at ζ 0.05; and Euler needs
#: c >= k·h/2 = 250 N·s/m only to be stable); its in-band effect, a series
#: compliance of |Z_o|/k, is 0.6 % at 50 Hz on nominal, under the integration's own error.
LOAD_CELL_STIFFNESS = 1.0e6
LOAD_CELL_MOVING_MASS = 0.030
LOAD_CELL_DAMPING_RATIO = 0.02


def load_cell_natural_frequency(stiffness: float = LOAD_CELL_STIFFNESS,
                                mass: float = LOAD_CELL_MOVING_MASS + SPRING_PAD_MASS) -> float:
    """Hz, √(k/m)/2π: the load cell's own mode with the jaw pad and the object's pad on it."""
    return math.sqrt(stiffness / mass) / (2.0 * math.pi)


__all__ += ["CONTACT_MODELS", "IMPLICIT_CONTACT_INTEGRATOR", "IMPLICIT_CONTACT_STIFFNESS",
            "LOAD_CELL_DAMPING_RATIO", "LOAD_CELL_MOVING_MASS", "LOAD_CELL_STIFFNESS",
            "SOFT_CONTACT_STIFFNESS", "load_cell_natural_frequency"]
