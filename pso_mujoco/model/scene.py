"""Build a scene: stage + gripper + one object, with the physics from params.py.

One definition serves every object and both motor backends: ``scene.xml`` is
the stage, ``gripper.xml`` is attached at ``gripper_frame`` and the object's
MJCF at the gripper's ``object_mount`` site, through ``MjSpec.attach``. The
numbers of :mod:`pso_mujoco.model.params` are then written into the spec.

**User objects.** ``SceneConfig.make(object="path/to/object.xml")`` (and
``Plant.make``) loads a user's own object MJCF through :func:`load_user_object`,
which validates it on load. The file follows ``models/objects/spring_pad.xml``:
its bodies are attached at the fixed jaw's face (the frame origin; the open
jaw's face is at x = 0.110 m and closes along −x to x = 0.010 m), and a geom (or
flex) touches the jaw pad (contype 1, conaffinity 2) when ``contype & 2`` or
``conaffinity & 1`` (spring_pad.xml: contype 2, conaffinity 1). Optional
``<custom><numeric name="stiffness" data="N/m"/><numeric name="damping" data="N·s/m"/>
<numeric name="max_compression" data="m"/></custom>`` declare what the object's
ObjectParams carry (stiffness and max_compression nan, damping 0 if not).

A user object carries its physics in its file: the scene sets nothing on it from
params.py (the built-in spring objects get their stiffness, damping, travel and pad
mass from there). The one exception is a *spring joint*, a slide joint, whose
stiffness or damping the file leaves at 0: the declared stiffness (and damping) is
applied to it. A spring joint with stiffness 0 and no declared stiffness, a declared
number that disagrees with the joint's own nonzero value, or a declaration that would
apply to several joints is a ValueError naming the file and the joint.
"""

from __future__ import annotations

import importlib.resources
import math
import os
import warnings
from dataclasses import dataclass

import mujoco

from pso_mujoco.model import callbacks, native
from pso_mujoco.model import screw as _screw
from pso_mujoco.model.params import (
    BACKLASH_SOLIMP,
    BACKLASH_SOLREF,
    CONTACT_MODELS,
    DEFAULT_DRIVE,
    DEFAULT_SIM,
    IDEAL_SCREW,
    IMPLICIT_CONTACT_INTEGRATOR,
    MAXWELL_NODE_MASS,
    MOTOR_BACKENDS,
    MOVING_MASS,
    NUT_MASS,
    OBJECTS,
    SPRING_PAD_MASS,
    STROKE,
    TABLE_I,
    CurrentLimit,
    DriveParams,
    MotorParams,
    ObjectParams,
    ScrewParams,
    SimParams,
    ThermalParams,
    _unknown_name_message,
    maxwell_arm,
    object_params,
    spring_joint,
    stall_heating_warning,
)

__all__ = [
    "GRIPPER",
    "MOTOR_BACKENDS",
    "OBJECT",
    "SceneConfig",
    "build_spec",
    "current_address",
    "jaw_contact_travel",
    "load_model",
    "load_user_object",
    "model_path",
    "object_geoms",
    "resolve_object",
    "standalone_mjcf",
    "standalone_mjcf_path",
    "write_standalone_mjcf",
    "set_jaw_travel",
]


#: Name prefixes of the attached parts (Menagerie style: "gripper/motor").
GRIPPER = "gripper/"
OBJECT = "object/"

_OBJECT_FILES = {"spring": "spring_pad.xml", "flex": "sponge.xml", "sls": "spring_pad.xml"}


#: Doubles of mjData.userdata every plant reserves by default (SceneConfig.userdata): room
#: for the in-step C controller's state (pso_mujoco.evaluate.native_control: one
#: simulation's controller, cycle and particle). MuJoCo's physics never reads userdata:
#: the trajectories are the same with any size (tests/test_native_control.py).
CONTROLLER_USERDATA = 96


@dataclass(frozen=True)
class SceneConfig:
    """Everything that decides the compiled model."""

    object: ObjectParams
    motor: str = "callback"  # "callback" (mjcb_act_dyn) or "native" (<dcmotor>)
    motor_params: MotorParams = TABLE_I
    drive: DriveParams = DEFAULT_DRIVE
    sim: SimParams = DEFAULT_SIM
    # Doubles of mjData.userdata (<size nuserdata>): room for an in-step C controller's
    # state (pso_mujoco.evaluate.native_control). MuJoCo's physics never reads it. Every
    # plant reserves it unless told otherwise: however a plant is built (Plant.make or
    # Plant(SceneConfig...)), the C controller has its room; 0 is a deliberate choice.
    userdata: int = CONTROLLER_USERDATA
    # Issue 14's drive realism, off (None) by default: the model is then unchanged.
    current_limit: CurrentLimit | None = None  # the driver's |i| <= I_max
    thermal: ThermalParams | None = None  # motor heating: R(T) and the winding's temperature
    # The lead screw's friction and backlash (default: the ideal screw, the model unchanged;
    # README, "Lead-screw friction and backlash"): viscous friction is the nut joint's
    # damping, backlash splits the nut from the carriage (_split_nut), dry friction adds the
    # screw actuator and its load sensor (pso_mujoco.model.screw).
    screw: ScrewParams = IDEAL_SCREW
    # The rig's moving mass (kg) and stroke (m; issue 21's [rig]): the defaults leave
    # gripper.xml's 0.1 kg carriage and 0..0.100 m travel as they are.
    moving_mass: float = MOVING_MASS
    stroke: float = STROKE
    # Issue 23's jaw-object interface (params.CONTACT_MODELS), resolved on construction by
    # resolve_contact: None gives "implicit" (MuJoCo's discrete integrator) wherever the
    # scene allows it, else "soft" (the same contact under Euler).
    contact: str | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.userdata, int) and self.userdata >= 0):
            raise ValueError(f"userdata must be an int >= 0, got {self.userdata!r}")
        if self.motor not in MOTOR_BACKENDS:
            raise ValueError(_unknown_name_message("motor", self.motor, MOTOR_BACKENDS))
        if not isinstance(self.object, ObjectParams):
            raise TypeError(
                f"object must be an ObjectParams, got {type(self.object).__name__}"
            )
        _check_realism(self)
        if not isinstance(self.screw, ScrewParams):
            raise TypeError(f"screw must be a ScrewParams, got {type(self.screw).__name__}")
        if not (math.isfinite(self.moving_mass) and self.moving_mass > 0):
            raise ValueError(f"moving_mass must be finite and > 0 (kg), got "
                             f"{self.moving_mass!r}")
        if self.screw.backlash > 0 and not self.moving_mass > NUT_MASS:
            raise ValueError(f"moving_mass must exceed the nut's {NUT_MASS:g} kg with backlash "
                             f"(the nut and the carriage move apart), got {self.moving_mass!r}")
        if not (math.isfinite(self.stroke) and 0.015 <= self.stroke <= STROKE):
            raise ValueError(f"stroke must be in [0.015, {STROKE:g}] m, got {self.stroke!r}")
        object.__setattr__(self, "contact",
                           resolve_contact(self.contact, obj=self.object, screw=self.screw,
                                           sim=self.sim))

    @classmethod
    def make(cls, *, object: str | ObjectParams = "nominal", motor: str = "callback",
             motor_params: MotorParams = TABLE_I, drive: DriveParams = DEFAULT_DRIVE,
             sim: SimParams = DEFAULT_SIM, userdata: int = CONTROLLER_USERDATA,
             current_limit: CurrentLimit | float | None = None,
             thermal: ThermalParams | None = None,
             screw: ScrewParams = IDEAL_SCREW, moving_mass: float = MOVING_MASS,
             stroke: float = STROKE, contact: str | None = None) -> SceneConfig:
        """A config from an object name, a user object's MJCF path (or ObjectParams).
        ``current_limit``: a CurrentLimit or its I_max in A. ``contact``: the jaw-object
        interface, "implicit" or "soft" (params.CONTACT_MODELS; None: resolve_contact's rule)."""
        obj = resolve_object(object)
        if isinstance(current_limit, (int, float)) and not isinstance(current_limit, bool):
            current_limit = CurrentLimit(float(current_limit))
        return cls(object=obj, motor=motor, motor_params=motor_params, drive=drive, sim=sim,
                   userdata=userdata, current_limit=current_limit, thermal=thermal,
                   screw=screw, moving_mass=moving_mass, stroke=stroke, contact=contact)


def resolve_contact(contact: str | None, *, obj: ObjectParams, screw: ScrewParams,
                    sim: SimParams) -> str:
    """The jaw-object interface a scene runs (params.CONTACT_MODELS), by one rule.

    None: "implicit" (the contact under MuJoCo's discrete integrator, issue 23) unless the
    scene needs Euler: the sponge's flex (the discrete integrator does not take its edge
    stiffness and damping), screw thread friction (its exact stiction stops the jaw in
    Euler's effective mass M + h·D) or an integrator other than Euler named in ``sim``;
    those get "soft". A name asked for is checked against the same three conditions.
    """
    if contact is None:
        if obj.kind == "flex" or screw.thread_friction or sim.integrator != "euler":
            return "soft"
        return "implicit"
    if contact not in CONTACT_MODELS:
        raise ValueError(_unknown_name_message("contact", contact, CONTACT_MODELS))
    if contact == "implicit" and obj.kind == "flex":
        raise ValueError(f"contact='implicit' with the {obj.name!r} object is "
                         "refused: MuJoCo's discrete integrator does not support the flex "
                         "edge stiffness and damping its flexcomp uses (sponge.xml); use "
                         "contact='soft' with it")
    if contact == "implicit" and screw.thread_friction:
        raise ValueError("contact='implicit' with screw thread friction is refused: the "
                         "screw's exact stiction computes the stopping force in the Euler "
                         "integrator's effective mass M + h·D, which the discrete "
                         "integrator does not use; use contact='soft' with that screw")
    if contact == "implicit" and sim.integrator != "euler":
        raise ValueError(f"contact='implicit' runs MuJoCo's discrete integrator, so "
                         f"sim.integrator must be 'euler' (the base it replaces), got "
                         f"{sim.integrator!r}; use contact='soft' with that integrator")
    return contact


def _check_realism(config: SceneConfig) -> None:
    """The drive-realism options' types, and the one combination that is refused."""
    for name, kind in (("current_limit", CurrentLimit), ("thermal", ThermalParams)):
        value = getattr(config, name)
        if value is not None and not isinstance(value, kind):
            raise TypeError(f"{name} must be a {kind.__name__} or None, got "
                            f"{type(value).__name__}")
    if config.thermal is not None:  # issue 23, item 5: a stall that burns the winding
        message = stall_heating_warning(config.thermal, config.motor_params, config.drive,
                                        config.current_limit)
        if message is not None:
            warnings.warn(message, RuntimeWarning, stacklevel=4)
    if config.motor == "native" and config.current_limit and config.thermal:
        raise ValueError("motor='native': current_limit with thermal is refused: the dcmotor's "
                         "saturation clamps the torque, not the current, so its thermal model "
                         "would heat the winding with the unlimited current; use "
                         "motor='callback' (which clamps the current itself)")


def current_address(model: mujoco.MjModel, actuator: int) -> int:
    """The act address of a motor actuator's current: its last activation.

    MuJoCo's force reads an actuator's last activation; with motor heating the motor has
    two (the temperature rise first, on both backends), else one.
    """
    return int(model.actuator_actadr[actuator] + model.actuator_actnum[actuator] - 1)


def model_path(name: str) -> str:
    """Absolute path of a file in models/, valid from any directory and from a wheel."""
    resource = importlib.resources.files("pso_mujoco.models").joinpath(name)
    if not resource.is_file():
        raise FileNotFoundError(f"no model file {name!r} in pso_mujoco.models")
    return str(resource)


def build_spec(config: SceneConfig, *, strict: bool = True) -> mujoco.MjSpec:
    """The scene's MjSpec, with the gripper and object attached and the physics set.

    ``strict=False`` (for :func:`load_user_object`'s own ordering of its checks) builds
    a user object whose spring joint has stiffness 0 and no declaration as it is.
    """
    spec = mujoco.MjSpec.from_file(model_path("scene.xml"))
    spec.option.timestep = config.sim.timestep
    spec.option.integrator = _integrator(config.sim.integrator)
    if config.contact == "implicit":  # issue 23: the contact solved in the integration metric
        spec.option.integrator = _integrator(IMPLICIT_CONTACT_INTEGRATOR)
    spec.nuserdata = config.userdata

    gripper = mujoco.MjSpec.from_file(model_path("gripper.xml"))
    _set_motor(gripper.actuator("motor"), config)
    if config.moving_mass != MOVING_MASS:  # the default leaves gripper.xml's 0.1 kg
        gripper.geom("carriage_block").mass = config.moving_mass
    if config.stroke != STROKE:
        gripper.joint("carriage").range = [0.0, config.stroke]
    if config.screw != IDEAL_SCREW:  # the ideal screw leaves gripper.xml as it is
        _set_screw(gripper, config.screw)
    spec.attach(gripper, prefix=GRIPPER, frame=spec.frame("gripper_frame"))

    if config.object.kind == "user":
        obj = mujoco.MjSpec.from_file(config.object.path)
        _apply_declared_spring(obj, config.object, f"object file {config.object.path!r}",
                               strict=strict)
    else:
        obj = mujoco.MjSpec.from_file(model_path("objects/" + _OBJECT_FILES[config.object.kind]))
    if config.object.kind in ("spring", "sls"):
        _set_spring(obj.joint("spring"), config.object)
        obj.geom("pad").mass = SPRING_PAD_MASS  # kg
    if config.object.kind == "sls":
        _add_maxwell_arm(obj, config.object)
    spec.attach(obj, prefix=OBJECT, site=spec.site(GRIPPER + "object_mount"))
    return spec


def load_model(config: SceneConfig, *, strict: bool = True) -> mujoco.MjModel:
    """Compile the scene. Safe while other simulations have callbacks installed."""
    spec = build_spec(config, strict=strict)
    with callbacks.suspended():
        return spec.compile()


#: The standalone scene committed beside the model files (models/scene_native.xml).
STANDALONE_MJCF = "scene_native.xml"


def standalone_mjcf(object: str | ObjectParams = "nominal") -> str:
    """The scene with the native motor as one self-contained MJCF text.

    What :func:`build_spec` builds for ``SceneConfig.make(object=object, motor="native")``,
    physics from params.py included, written by ``MjSpec.to_xml`` as authored (no
    compiled-only values; every number at full precision), so it compiles to the same
    model. It needs no Python callback: MuJoCo's own viewer opens it
    (``python -m mujoco.viewer --mjcf=models/scene_native.xml``), and the motor's
    control is the terminal voltage (V).
    """
    config = SceneConfig.make(object=object, motor="native", userdata=0)  # MuJoCo's alone
    spec = build_spec(config)
    # Authored form: default classes, <dcmotor>, xyaxes/zaxis and full-precision numbers
    # (the compiled form rounds to 6 digits, which moves the gear and the damping).
    spec.compiler.savecompiled = False
    spec.compiler.savecanonical = False
    xml = spec.to_xml()
    obj = config.object
    what = obj.path if obj.kind == "user" else f"{obj.name!r}, {obj.description}"
    header = (
        "<!--\n"
        "  GENERATED: do not edit. The scene of pso_mujoco with the native motor (MuJoCo's\n"
        f"  dcmotor) and the object {what},\n"
        "  written by pso_mujoco.model.scene.write_standalone_mjcf from models/scene.xml,\n"
        "  models/gripper.xml, the object's file and pso_mujoco/model/params.py, with\n"
        f"  MuJoCo {mujoco.__version__}. Regenerate it with\n"
        "      python -m pso_mujoco.model.scene\n"
        "  Open it in MuJoCo's viewer (the README gives the mujoco.viewer command line):\n"
        "      python -c \"import mujoco.viewer as v; "
        "v.launch_from_path('models/scene_native.xml')\"\n"
        "  The actuator's control is the motor's terminal voltage (V, within the supply).\n"
        "-->\n")
    return header + xml


def write_standalone_mjcf(path: str | os.PathLike, *,
                          object: str | ObjectParams = "nominal") -> str:
    """Write :func:`standalone_mjcf` to ``path`` (atomically); returns the path."""
    from pso_mujoco.atomic import atomic_output

    path = os.fspath(path)
    text = standalone_mjcf(object)
    with atomic_output(path) as tmp, open(tmp, "w") as handle:
        handle.write(text)
    return path


def standalone_mjcf_path() -> str:
    """Where the committed standalone scene lives: models/scene_native.xml."""
    return os.path.join(os.path.dirname(model_path("scene.xml")), STANDALONE_MJCF)


def _integrator(name: str) -> int:
    options = {"euler": mujoco.mjtIntegrator.mjINT_EULER,
               "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
               "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
               "rk4": mujoco.mjtIntegrator.mjINT_RK4,
               "discrete": mujoco.mjtIntegrator.mjINT_DISCRETE}
    try:
        return options[name.lower()]
    except KeyError:
        raise ValueError(_unknown_name_message("integrator", name, options)) from None


def _set_motor(actuator: mujoco.MjsActuator, config: SceneConfig) -> None:
    """Table I and the screw on the motor actuator, for either backend."""
    motor, drive = config.motor_params, config.drive
    actuator.gear[0] = drive.gear  # rad/m = 2π/lead
    actuator.armature = motor.rotor_inertia  # kg·m², reflected ×gear² by MuJoCo
    actuator.damping[0] = motor.viscous_friction  # N·m·s/rad, reflected ×gear²
    actuator.ctrlrange = [-drive.supply_voltage, drive.supply_voltage]  # V
    if config.motor == "native":
        realism = {}  # issue 14's drive realism: nothing unless asked (the default model)
        if config.current_limit is not None:  # a torque clamp: forcerange ±K·I_max
            realism["saturation"] = [0.0, config.current_limit.current, 0.0]
        if config.thermal is not None:
            heat = config.thermal  # (R_th, C_th, timeconst: from these two, α, T0, T_amb)
            realism["thermal"] = [heat.thermal_resistance, heat.thermal_capacitance, 0.0,
                                  heat.temperature_coefficient, heat.reference_temperature,
                                  heat.ambient_temperature]
        actuator.set_to_dcmotor(
            motorconst=[motor.torque_constant, motor.back_emf_constant],
            resistance=motor.resistance,
            inductance=[motor.inductance, 0.0],
            **realism,
        )
        return
    # Callback backend: force = Km·act, act = current; dynprm carries (R, L, Kb) to the
    # callback so the model, not a Python global, says what each actuator is, and the tag
    # that lets the C callback recognise its motors (MuJoCo reads no dynprm of user
    # dynamics: no physics changes; pso_mujoco.model.native).
    actuator.gainprm[0] = motor.torque_constant
    actuator.dynprm[:3] = [motor.resistance, motor.inductance, motor.back_emf_constant]
    actuator.dynprm[native.SLOT_TAG] = native.MOTOR_TAG
    _set_callback_realism(actuator, config)


def _set_callback_realism(actuator: mujoco.MjsActuator, config: SceneConfig) -> None:
    """Issue 14's drive realism on the callback motor; nothing at all when both are off.

    Heating: a second activation (the temperature rise, first; the current stays last, where
    MuJoCo's force reads it) and its parameters in biasprm (native.BIAS_THERMAL; MuJoCo reads
    no biasprm with biastype "none"). The current limit: MuJoCo's activation clamp, actrange
    ±I_max; with heating the callback keeps it (biasprm[native.BIAS_CURRENT_LIMIT]), as
    actrange would clamp the temperature too.
    """
    limit, heat = config.current_limit, config.thermal
    if heat is not None:
        actuator.actdim = 2
        start = native.BIAS_THERMAL
        actuator.biasprm[start:start + 5] = [
            heat.thermal_resistance, heat.thermal_capacitance, heat.temperature_coefficient,
            heat.reference_temperature, heat.ambient_temperature]
        if limit is not None:
            actuator.biasprm[native.BIAS_CURRENT_LIMIT] = limit.current
    elif limit is not None:
        actuator.actlimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.actrange = [-limit.current, limit.current]  # A


# --- the lead screw's friction and backlash (issue 14, item 2) ---------------------------
#: Names (in gripper.xml's namespace) of what a non-ideal screw adds.
NUT, SCREW_FRICTION, SCREW_LOAD, BACKLASH, BACKLASH_FORCE = (
    "nut", "screw_friction", "screw_load", "backlash", "backlash_force")


def _set_screw(gripper: mujoco.MjSpec, screw: ScrewParams) -> None:
    """The screw's backlash, viscous and dry friction on the gripper's spec (README,
    "Lead-screw friction and backlash")."""
    nut = _split_nut(gripper, screw.backlash) if screw.backlash > 0 else "carriage"
    gripper.joint(nut).damping[0] = screw.viscous_friction  # b_s, N·s/m: implicit in Euler
    if not screw.thread_friction:
        return
    # The thread's dry friction: a user-bias actuator on the nut's DOF whose one activation
    # holds the thread's load, and the load sensor that stores it (pso_mujoco.model.screw).
    # Added after the motor: MuJoCo computes actuator forces in index order.
    forward, back = screw.friction_factors
    actuator = gripper.add_actuator(name=SCREW_FRICTION, target=nut)
    actuator.trntype = mujoco.mjtTrn.mjTRN_JOINT
    actuator.gear[0] = 1.0  # N at the nut
    actuator.dyntype = mujoco.mjtDyn.mjDYN_INTEGRATOR  # act: the load (rate set by the sensor)
    actuator.gaintype = mujoco.mjtGain.mjGAIN_FIXED
    actuator.gainprm[0] = 0.0  # no control
    actuator.biastype = mujoco.mjtBias.mjBIAS_USER
    actuator.biasprm[_screw.SLOT_TAG] = _screw.SCREW_TAG
    actuator.biasprm[_screw.SLOT_COULOMB] = screw.coulomb_friction  # F_c, N
    actuator.biasprm[_screw.SLOT_FORWARD] = forward  # c_f = 1/η_f − 1
    actuator.biasprm[_screw.SLOT_BACK] = back  # c_b = 1 − η_b
    gripper.add_sensor(name=SCREW_LOAD, type=mujoco.mjtSensor.mjSENS_USER,
                       objtype=mujoco.mjtObj.mjOBJ_ACTUATOR, objname=SCREW_FRICTION, dim=1,
                       needstage=mujoco.mjtStage.mjSTAGE_ACC,
                       datatype=mujoco.mjtDataType.mjDATATYPE_REAL)


def _split_nut(gripper: mujoco.MjSpec, backlash: float) -> str:
    """Backlash: the nut becomes a body of its own on a slide joint "nut", which the motor
    drives (rotor angle = gear · nut travel), and a tendon limit lets the carriage move
    ±backlash/2 about it; the carriage keeps its joint, end stops, jaw and load cell."""
    carriage = gripper.body("carriage")
    drawn = gripper.geom("nut")
    body = gripper.worldbody.add_body(name=NUT, pos=carriage.pos, childclass="gripper")
    body.add_joint(name=NUT, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[-1.0, 0.0, 0.0])
    geom = body.add_geom(type=drawn.type, size=drawn.size, pos=drawn.pos,
                         material=drawn.material, mass=NUT_MASS)  # kg
    geom.alt.type = mujoco.mjtOrientation.mjORIENTATION_ZAXIS  # as gripper.xml draws it
    geom.alt.zaxis = [1.0, 0.0, 0.0]
    gripper.delete(drawn)
    geom.name = "nut"
    block = gripper.geom("carriage_block")
    block.mass = block.mass - NUT_MASS  # kg: the moving mass stays 0.1 kg
    gripper.actuator("motor").target = NUT
    tendon = gripper.add_tendon(name=BACKLASH, limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                                range=[-backlash / 2, backlash / 2])  # m, carriage − nut
    tendon.solref_limit = list(BACKLASH_SOLREF)
    tendon.solimp_limit = list(BACKLASH_SOLIMP)
    tendon.wrap_joint("carriage", 1.0)
    tendon.wrap_joint(NUT, -1.0)
    gripper.add_sensor(name=BACKLASH_FORCE, type=mujoco.mjtSensor.mjSENS_TENDONLIMITFRC,
                       objtype=mujoco.mjtObj.mjOBJ_TENDON, objname=BACKLASH)
    return NUT


def set_jaw_travel(model: mujoco.MjModel, data: mujoco.MjData, travel: float) -> None:
    """Put the jaw at ``travel`` (m) of closing travel, and the nut with it (backlash)."""
    data.qpos[int(model.joint(GRIPPER + "carriage").qposadr[0])] = travel
    nut = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, GRIPPER + NUT)
    if nut >= 0:
        data.qpos[int(model.jnt_qposadr[nut])] = travel


def _set_spring(joint: mujoco.MjsJoint, obj: ObjectParams) -> None:
    stiffness, damping, travel = spring_joint(obj)
    joint.stiffness[0] = stiffness  # N/m
    joint.damping[0] = damping  # N·s/m
    joint.range = list(travel)  # m: the max compression, and free play past the rest length


def _add_maxwell_arm(spec: mujoco.MjSpec, obj: ObjectParams) -> None:
    """A viscoelastic pad's Maxwell arm, in parallel with its spring joint (K∞).

    A node body beside the pad, on a slide joint ``maxwell`` (position y, m, like the
    pad's x: −squeeze) with the dashpot c1 as joint damping, which MuJoCo's Euler step
    integrates implicitly; and a fixed tendon ``maxwell_spring``, length x − y, with the
    spring K1. The pad feels K∞·x + K1·(x − y); the node obeys m·ÿ = K1·(x − y) − c1·ẏ,
    with m = MAXWELL_NODE_MASS (the ideal element has none: params.py says what it
    costs). The node has no geom: the pad's contact is the spring pad's.
    """
    k1, c1 = maxwell_arm(obj)
    node = spec.body("object").add_body(name="maxwell")
    node.explicitinertial = True
    node.mass = MAXWELL_NODE_MASS  # kg
    node.inertia = [MAXWELL_NODE_MASS * 1e-6] * 3  # kg·m² (a 1 mm point: never turns)
    # Inside the pad (a slide joint does not care where; and MjSpec.to_xml drops an
    # inertial pos of 0, which the MJCF parser then refuses).
    node.ipos = [0.095, 0.0, 0.0]  # m
    joint = node.add_joint(name="maxwell", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0])
    joint.damping[0] = c1  # N·s/m, the dashpot
    tendon = spec.add_tendon(name="maxwell_spring")
    tendon.wrap_joint("spring", 1.0)
    tendon.wrap_joint("maxwell", -1.0)
    tendon.stiffness[0] = k1  # N/m
    tendon.springlength = [0.0, 0.0]  # m: unstretched with both at rest


# --- objects: names, user files, contact geometry ----------------------------------------
def resolve_object(object: str | ObjectParams) -> ObjectParams:
    """ObjectParams from a built-in name, a user object's MJCF path, or ObjectParams."""
    if isinstance(object, ObjectParams):
        return object
    if isinstance(object, str) and object not in OBJECTS and _looks_like_path(object):
        return load_user_object(object)
    return object_params(object)


def _looks_like_path(text: str) -> bool:
    return text.lower().endswith(".xml") or os.sep in text or os.path.exists(text)


def load_user_object(path: str) -> ObjectParams:
    """Load and validate a user's object MJCF; ValueError naming the file and what is wrong.

    Checked: the file reads and parses as MJCF; its worldbody has a body to attach
    (and no loose geom, which attaching would drop); some geom or flex can touch the
    jaw pad; declared numerics are positive; the scene compiles with it; the jaw
    touches it within its travel and is clear of it when open.
    """
    if not isinstance(path, str) or not path:
        raise ValueError(f"object file must be a path to an MJCF file, got {path!r}")
    try:
        with open(path, "rb"):
            pass
    except OSError as error:
        raise ValueError(f"object file {path!r}: cannot read it: "
                         f"{error.strerror or error}") from None
    if not os.path.isfile(path):
        raise ValueError(f"object file {path!r}: cannot read it: not a regular file")
    absolute, shown = os.path.abspath(path), path
    where = f"object file {shown!r}"
    try:
        spec = mujoco.MjSpec.from_file(absolute)
    except ValueError as error:
        raise ValueError(f"{where}: malformed MJCF: {_one_line(error)}") from None
    _check_object_spec(spec, where)
    damping = _numeric(spec, "damping", "N·s/m", where)
    params = ObjectParams(
        name=os.path.splitext(os.path.basename(absolute))[0], kind="user",
        stiffness=_numeric(spec, "stiffness", "N/m", where),
        damping=0.0 if math.isnan(damping) else damping,
        max_compression=_numeric(spec, "max_compression", "m", where),
        description=f"user object {shown}", path=absolute)
    # Declarations that disagree with the joints: before compiling (they are the file's
    # own contradiction); an undeclared stiffness-0 spring: after (a file that does not
    # compile says so first).
    _apply_declared_spring(spec, params, where, strict=False)
    try:
        model = load_model(SceneConfig(object=params), strict=False)
    except ValueError as error:
        raise ValueError(f"{where}: does not compile in the scene: {_one_line(error)}") from None
    _apply_declared_spring(spec, params, where, strict=True)
    _check_reach(model, where)
    return params


def _one_line(error: Exception) -> str:
    return " ".join(str(error).split())


def _jaw_pad_bits() -> tuple[int, int]:
    """(contype, conaffinity) of the jaw pad, as gripper.xml declares them."""
    pad = mujoco.MjSpec.from_file(model_path("gripper.xml")).geom("jaw_pad")
    return int(pad.contype), int(pad.conaffinity)


def _check_object_spec(spec: mujoco.MjSpec, where: str) -> None:
    world = spec.worldbody
    if world.first_body() is None:
        raise ValueError(f"{where}: no <body> under <worldbody> to attach: the scene attaches "
                         "the object's bodies at the gripper's site object_mount (see "
                         "models/objects/spring_pad.xml)")
    loose = [geom.name or "(unnamed)" for geom in world.geoms]
    if loose:
        raise ValueError(f"{where}: geom {loose[0]!r} sits directly in <worldbody>, where "
                         "attaching drops it: put it inside a <body>")
    contype, conaffinity = _jaw_pad_bits()
    elements = [("geom", g) for g in spec.geoms] + [("flex", f) for f in spec.flexes]
    if not any((e.contype & conaffinity) or (contype & e.conaffinity) for _, e in elements):
        found = ", ".join(f"{kind} {e.name or '(unnamed)'!r} (contype {e.contype}, conaffinity "
                          f"{e.conaffinity})" for kind, e in elements[:4]) or "none"
        raise ValueError(
            f"{where}: no geom that can touch the jaw: the jaw pad has contype {contype} and "
            f"conaffinity {conaffinity}, so an object geom needs contype & {conaffinity} or "
            f"conaffinity & {contype} (spring_pad.xml: contype=\"2\" conaffinity=\"1\"); "
            f"found {found}")


def _numeric(spec: mujoco.MjSpec, name: str, unit: str, where: str) -> float:
    """A declared <numeric>, validated; nan if the file does not declare it."""
    found = [n for n in spec.numerics if n.name == name]
    if not found:
        return math.nan
    data = list(found[0].data)
    if len(data) != 1 or not (math.isfinite(data[0]) and data[0] > 0):
        raise ValueError(f"{where}: <numeric name={name!r}> must hold one finite number > 0 "
                         f"({unit}), got {data!r}")
    return float(data[0])


def _apply_declared_spring(spec: mujoco.MjSpec, obj: ObjectParams, where: str, *,
                           strict: bool) -> None:
    """Write a user object's declared stiffness and damping onto its spring joint.

    The spring joints are the file's slide joints, less those of a flex's node or vertex
    bodies (a flexcomp's per-node joints: their stiffness is not the object's). A declared
    number goes to the one whose own value is 0 and must equal any nonzero value a spring
    joint sets itself. With
    ``strict``, a spring joint left at stiffness 0 with no declared stiffness is an error
    (it would be a spring of no stiffness: the pad just slides away from the jaw).
    """
    flex_bodies = {name for flex in spec.flexes
                   for name in (*flex.nodebody, *flex.vertbody)}
    slides = [j for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_SLIDE
              and j.parent.name not in flex_bodies]
    declared = {"stiffness": (obj.stiffness, "N/m"),
                "damping": (obj.damping if obj.damping > 0 else math.nan, "N·s/m")}
    for field, (value, unit) in declared.items():
        unset = [j for j in slides if getattr(j, field)[0] == 0]
        if math.isnan(value):
            if field == "stiffness" and unset and strict:
                raise ValueError(
                    f"{where}: joint {unset[0].name!r} has stiffness 0 and the file declares "
                    "none: set stiffness (N/m) on the joint or declare <numeric "
                    "name=\"stiffness\" data=\"...\"/> in <custom> (built-in objects get "
                    "theirs from pso_mujoco/model/params.py; see "
                    "models/objects/spring_pad.xml)")
            continue
        for joint in slides:
            own = float(getattr(joint, field)[0])
            if own != 0 and not math.isclose(own, value, rel_tol=1e-9):
                raise ValueError(
                    f"{where}: joint {joint.name!r} has {field} {own:g} {unit} but the file "
                    f"declares <numeric name={field!r}> {value:g} {unit}: make them agree, "
                    "or drop one")
        if len(unset) > 1:
            names = ", ".join(repr(j.name) for j in unset)
            raise ValueError(
                f"{where}: the declared {field} ({value:g} {unit}) would apply to {len(unset)} "
                f"slide joints with {field} 0 ({names}): set {field} on each joint")
        for joint in unset:
            getattr(joint, field)[0] = value


def _check_reach(model: mujoco.MjModel, where: str) -> None:
    low, high = (float(x) for x in model.joint(GRIPPER + "carriage").range)
    if _jaw_touches(model, mujoco.MjData(model), low):
        raise ValueError(f"{where}: the object overlaps the open jaw: keep it below x = "
                         "0.110 m in its frame (the open jaw's face)")
    if jaw_contact_travel(model) is None:
        raise ValueError(f"{where}: no geom within the jaw's reach: closing the jaw over its "
                         f"travel ({low:g}..{high:g} m) touches nothing; place the object "
                         "between the jaws (x from 0.010 to 0.110 m, y and z within the "
                         "70 x 70 mm pad around the frame origin)")


def object_geoms(model: mujoco.MjModel) -> tuple[list[int], list[int]]:
    """Ids of the object's geoms and flexes that can touch the jaw pad (by contype bits)."""
    pad = model.geom(GRIPPER + "jaw_pad").id
    contype, conaffinity = int(model.geom_contype[pad]), int(model.geom_conaffinity[pad])
    geoms = [g for g in range(model.ngeom)
             if model.geom(g).name.startswith(OBJECT) or _in_object(model, g)]
    touch = [g for g in geoms if (model.geom_contype[g] & conaffinity)
             or (contype & model.geom_conaffinity[g])]
    flexes = [f for f in range(model.nflex) if (model.flex_contype[f] & conaffinity)
              or (contype & model.flex_conaffinity[f])]
    return touch, flexes


def _in_object(model: mujoco.MjModel, geom: int) -> bool:
    body = int(model.geom_bodyid[geom])
    while body > 0:
        if model.body(body).name.startswith(OBJECT):
            return True
        body = int(model.body_parentid[body])
    return False


def _jaw_touches(model: mujoco.MjModel, data: mujoco.MjData, travel: float) -> bool:
    """Whether the jaw pad penetrates the object (at rest) with the jaw at ``travel`` (m)."""
    pad = model.geom(GRIPPER + "jaw_pad").id
    data.qpos[:] = model.qpos0
    data.qpos[int(model.joint(GRIPPER + "carriage").qposadr[0])] = travel
    mujoco.mj_fwdPosition(model, data)
    return any(pad in (c.geom1, c.geom2) and c.dist < 0 for c in data.contact[: data.ncon])


def jaw_contact_travel(model: mujoco.MjModel, *, resolution: float = 1e-7) -> float | None:
    """Closing travel (m) at which the jaw pad first touches the object at rest.

    MuJoCo's own collision (geoms and flexes alike): a scan of the travel in steps
    shorter than the pad's thickness (so that it sweeps every point it can reach),
    then bisection. None if the jaw touches nothing over its whole travel, the
    open travel if it touches the object already open.
    """
    data = mujoco.MjData(model)
    start, end = (float(x) for x in model.joint(GRIPPER + "carriage").range)
    thickness = 2.0 * float(model.geom_size[model.geom(GRIPPER + "jaw_pad").id, 0])  # m
    steps = max(2, math.ceil((end - start) / (0.5 * thickness)))
    low = start
    for index in range(steps + 1):
        high = start + (end - start) * index / steps
        if _jaw_touches(model, data, high):
            break
        low = high
    else:
        return None
    if high == start:
        return start
    while high - low > resolution:
        middle = 0.5 * (low + high)
        if _jaw_touches(model, data, middle):
            high = middle
        else:
            low = middle
    return high


if __name__ == "__main__":  # python -m pso_mujoco.model.scene: regenerate scene_native.xml
    print(write_standalone_mjcf(standalone_mjcf_path()))
