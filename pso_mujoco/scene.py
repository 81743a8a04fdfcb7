"""Build a scene: stage + gripper + one object, with the physics from params.py.

One definition serves every object and both motor backends: ``scene.xml`` is
the stage, ``gripper.xml`` is attached at ``gripper_frame`` and the object's
MJCF at the gripper's ``object_mount`` site, through ``MjSpec.attach``. The
numbers of :mod:`pso_mujoco.params` are then written into the spec.
"""

from __future__ import annotations

import importlib.resources
from dataclasses import dataclass

import mujoco

from pso_mujoco import callbacks
from pso_mujoco.params import (
    DEFAULT_DRIVE,
    DEFAULT_SIM,
    SPRING_PAD_MASS,
    TABLE_I,
    DriveParams,
    MotorParams,
    ObjectParams,
    SimParams,
    _unknown_name_message,
    object_params,
)

__all__ = [
    "GRIPPER",
    "MOTOR_BACKENDS",
    "OBJECT",
    "SceneConfig",
    "build_spec",
    "load_model",
    "model_path",
]

MOTOR_BACKENDS = ("callback", "native")

#: Name prefixes of the attached parts (Menagerie style: "gripper/motor").
GRIPPER = "gripper/"
OBJECT = "object/"

_OBJECT_FILES = {"spring": "spring_pad.xml", "flex": "sponge.xml"}


@dataclass(frozen=True)
class SceneConfig:
    """Everything that decides the compiled model."""

    object: ObjectParams
    motor: str = "callback"  # "callback" (mjcb_act_dyn) or "native" (<dcmotor>)
    motor_params: MotorParams = TABLE_I
    drive: DriveParams = DEFAULT_DRIVE
    sim: SimParams = DEFAULT_SIM

    def __post_init__(self) -> None:
        if self.motor not in MOTOR_BACKENDS:
            raise ValueError(_unknown_name_message("motor", self.motor, MOTOR_BACKENDS))
        if not isinstance(self.object, ObjectParams):
            raise TypeError(
                f"object must be an ObjectParams, got {type(self.object).__name__}"
            )

    @classmethod
    def make(cls, *, object: str | ObjectParams = "nominal", motor: str = "callback",
             motor_params: MotorParams = TABLE_I, drive: DriveParams = DEFAULT_DRIVE,
             sim: SimParams = DEFAULT_SIM) -> SceneConfig:
        """A config from an object name (or ObjectParams) and keyword options."""
        obj = object if isinstance(object, ObjectParams) else object_params(object)
        return cls(object=obj, motor=motor, motor_params=motor_params, drive=drive, sim=sim)


def model_path(name: str) -> str:
    """Absolute path of a file in models/, valid from any directory and from a wheel."""
    resource = importlib.resources.files("pso_mujoco.models").joinpath(name)
    if not resource.is_file():
        raise FileNotFoundError(f"no model file {name!r} in pso_mujoco.models")
    return str(resource)


def build_spec(config: SceneConfig) -> mujoco.MjSpec:
    """The scene's MjSpec, with the gripper and object attached and the physics set."""
    spec = mujoco.MjSpec.from_file(model_path("scene.xml"))
    spec.option.timestep = config.sim.timestep
    spec.option.integrator = _integrator(config.sim.integrator)

    gripper = mujoco.MjSpec.from_file(model_path("gripper.xml"))
    _set_motor(gripper.actuator("motor"), config)
    spec.attach(gripper, prefix=GRIPPER, frame=spec.frame("gripper_frame"))

    obj = mujoco.MjSpec.from_file(model_path("objects/" + _OBJECT_FILES[config.object.kind]))
    if config.object.kind == "spring":
        _set_spring(obj.joint("spring"), config.object)
        obj.geom("pad").mass = SPRING_PAD_MASS  # kg
    spec.attach(obj, prefix=OBJECT, site=spec.site(GRIPPER + "object_mount"))
    return spec


def load_model(config: SceneConfig) -> mujoco.MjModel:
    """Compile the scene. Safe while other simulations have callbacks installed."""
    spec = build_spec(config)
    with callbacks.suspended():
        return spec.compile()


def _integrator(name: str) -> int:
    options = {"euler": mujoco.mjtIntegrator.mjINT_EULER,
               "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
               "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
               "rk4": mujoco.mjtIntegrator.mjINT_RK4}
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
        actuator.set_to_dcmotor(
            motorconst=[motor.torque_constant, motor.back_emf_constant],
            resistance=motor.resistance,
            inductance=[motor.inductance, 0.0],
        )
        return
    # Callback backend: force = Km·act, act = current; dynprm carries (R, L, Kb) to the
    # callback so the model, not a Python global, says what each actuator is.
    actuator.gainprm[0] = motor.torque_constant
    actuator.dynprm[:3] = [motor.resistance, motor.inductance, motor.back_emf_constant]


def _set_spring(joint: mujoco.MjsJoint, obj: ObjectParams) -> None:
    joint.stiffness[0] = obj.stiffness  # N/m
    joint.damping[0] = obj.damping  # N·s/m
    joint.range = [-obj.max_compression, 0.002]  # m; 2 mm of free play past the rest length
