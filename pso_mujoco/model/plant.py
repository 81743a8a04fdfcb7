"""The gripper plant: a compiled scene, its data, and named readers of its state.

As dm_control's ``Physics``, :class:`Plant` only reads and writes named state
(contact force, jaw position, motor current...) and steps the simulation; the
controller lives elsewhere. ``with Plant.make(...) as plant:`` installs the
motor callback (callback backend) for exactly the ``with`` block.

**Which motor code.** ``motor_code="auto"`` (the default) runs the C callback
(:mod:`pso_mujoco.model.native`) where it builds, else the Python one
(:mod:`pso_mujoco.model.motor`, the reference; the two are bit-identical). It also takes
the Python path when a Python ``mjcb_act_dyn`` is installed already, which C cannot chain
to. ``"c"`` insists (an error where C cannot run), ``"python"`` forces the reference.
``plant.motor_code`` says which one runs (``None`` for the native ``<dcmotor>``), and
``plant.motor_code_reason`` why ``auto`` fell back (``None`` if it did not).

**The screw's friction** (a :class:`~pso_mujoco.model.params.ScrewParams` with thread
friction, ``SceneConfig.screw``) is two more callbacks, ``mjcb_act_bias`` and
``mjcb_sensor`` (:mod:`pso_mujoco.model.screw`, C twin :mod:`pso_mujoco.model.native.screw`),
with either motor backend. ``motor_code`` chooses its code the same way;
``plant.screw_code`` and ``plant.screw_code_reason`` say which runs (``None``: the screw
needs no callback).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import logging
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from pso_mujoco.model import callbacks, native
from pso_mujoco.model import motor as motor_module
from pso_mujoco.model import screw as screw_module
from pso_mujoco.model.native import screw as native_screw
from pso_mujoco.model.params import (
    DEFAULT_CURRENT_UPDATE,
    MOTOR_CODES,
    ObjectParams,
    check_swap,
    object_params,
    spring_joint,
)
from pso_mujoco.model.scene import (
    CONTROLLER_USERDATA,
    GRIPPER,
    OBJECT,
    SceneConfig,
    current_address,
    jaw_contact_travel,
    load_model,
    object_geoms,
)

__all__ = ["MOTOR_CODES", "Plant", "PlantNames", "contact_force_reference", "screw_quaternion"]


_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PlantNames:
    """Names of the elements the plant reads, as compiled (prefixed)."""

    motor: str = GRIPPER + "motor"
    carriage: str = GRIPPER + "carriage"
    screw: str = GRIPPER + "screw"
    jaw_pad: str = GRIPPER + "jaw_pad"
    load_cell: str = GRIPPER + "load_cell"
    encoder: str = GRIPPER + "encoder"
    object_spring: str = OBJECT + "spring"
    # With a non-ideal screw (SceneConfig.screw): the nut's joint (backlash only; else the
    # carriage is the nut), the backlash coupling's force, and the thread's load.
    nut: str = GRIPPER + "nut"
    backlash_force: str = GRIPPER + "backlash_force"
    screw_load: str = GRIPPER + "screw_load"


NAMES = PlantNames()



class Plant(callbacks.CallbackScope):
    """One simulation of the gripper and an object.

    Units: SI at the jaw (m, m/s, N), rad and rad/s at the rotor, A, V, s.
    ``jaw_position`` is the closing travel from fully open (m).
    """

    def __init__(self, config: SceneConfig, *, current_update: str = DEFAULT_CURRENT_UPDATE,
                 motor_code: str = "auto") -> None:
        if motor_code not in MOTOR_CODES:
            from pso_mujoco.model.params import _unknown_name_message

            raise ValueError(_unknown_name_message("motor_code", motor_code, MOTOR_CODES))
        self.config = config
        self.current_update = current_update
        self.motor_code_requested = motor_code
        self._built_code = self._choose_motor_code()
        self.motor_code, self.motor_code_reason = self._built_code
        self._built_screw_code = self._choose_code(config.screw.thread_friction,
                                                   native_screw.unavailable_reason)
        self.screw_code, self.screw_code_reason = self._built_screw_code
        self.model = load_model(config)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._motor = m.actuator(NAMES.motor).id
        self._act = current_address(m, self._motor)  # the last activation: the current
        # motor heating (config.thermal): the first activation, the rise above ambient
        self._rise = int(m.actuator_actadr[self._motor]) if config.thermal else -1
        carriage = m.joint(NAMES.carriage)
        self._qpos_jaw = int(carriage.qposadr[0])
        self._qvel_jaw = int(carriage.dofadr[0])
        self._jaw_range = tuple(float(x) for x in carriage.range)
        self._screw_mocap = int(m.body_mocapid[m.body(NAMES.screw).id])
        self._touch_adr = int(m.sensor_adr[m.sensor(NAMES.load_cell).id])
        self._encoder_adr = int(m.sensor_adr[m.sensor(NAMES.encoder).id])
        self._spring = (m.joint(NAMES.object_spring).id
                        if config.object.kind in ("spring", "sls") else -1)  # the pad's joint
        self._object_geoms, self._object_flexes = object_geoms(m)
        self._object_bits: dict | None = None  # saved contact bits while the object is removed

    @classmethod
    def make(cls, *, object: str | ObjectParams = "nominal", motor: str = "callback",
             current_update: str = DEFAULT_CURRENT_UPDATE, motor_code: str = "auto",
             userdata: int = CONTROLLER_USERDATA, **config) -> Plant:
        """A plant from an object name (or a user object's MJCF path) and keyword options of
        :class:`SceneConfig`. ``userdata``: doubles of mjData.userdata to reserve (room for
        the C controller, SceneConfig's default; 0: none, and an evaluator asked for "auto"
        runs Python and warns)."""
        return cls(SceneConfig.make(object=object, motor=motor, userdata=userdata, **config),
                   current_update=current_update, motor_code=motor_code)

    def _choose_motor_code(self) -> tuple[str | None, str | None]:
        """(code, why auto fell back) as far as the build decides; entering may still fall
        back, if a Python act_dyn callback is installed then."""
        return self._choose_code(self.config.motor == "callback", native.unavailable_reason)

    def _choose_code(self, needed: bool, unavailable_reason) -> tuple[str | None, str | None]:
        if not needed:
            return None, None
        if self.motor_code_requested == "python":
            return "python", None
        reason = unavailable_reason()  # builds the library on first use
        if reason is None:
            return "c", None
        if self.motor_code_requested == "c":
            raise native.NativeUnavailable(reason)
        return "python", reason

    # --- lifetime -----------------------------------------------------------------------
    def __enter__(self) -> Plant:
        if self.active:
            raise RuntimeError("this Plant is already entered")
        stack = contextlib.ExitStack()
        try:
            if self.config.motor == "callback":
                self._enter_motor(stack)
            if self.screw_code is not None:
                self._enter_screw(stack)
        except BaseException:
            stack.close()  # what was installed before the failure
            raise
        self._open(stack)
        mujoco.mj_forward(self.model, self.data)
        return self

    def _enter_motor(self, stack: contextlib.ExitStack) -> None:
        """Install the motor callback on ``stack``: C if chosen and it can chain, else Python."""
        self.motor_code, self.motor_code_reason = self._enter_code(
            stack, self._built_code, "motor callback",
            c=lambda: native.motor_callback(self.model, current_update=self.current_update),
            python=lambda: motor_module.motor_callback(self.model,
                                                       current_update=self.current_update))

    def _enter_screw(self, stack: contextlib.ExitStack) -> None:
        """Install the screw's friction callbacks on ``stack``: C if chosen and it can chain,
        else Python."""
        self.screw_code, self.screw_code_reason = self._enter_code(
            stack, self._built_screw_code, "screw callbacks",
            c=lambda: native_screw.screw_callback(self.model),
            python=lambda: screw_module.screw_callback(self.model))

    def _enter_code(self, stack: contextlib.ExitStack, built: tuple[str | None, str | None],
                    what: str, *, c, python) -> tuple[str, str | None]:
        """Enter ``c()`` where the build chose C and it can chain to what is installed, else
        ``python()`` (``motor_code="c"``: a CannotChain is raised instead); (code, why
        auto fell back)."""
        code, reason = built
        if code == "c":
            try:
                stack.enter_context(c())
                return code, reason
            except native.CannotChain as err:
                if self.motor_code_requested == "c":
                    raise
                code, reason = "python", str(err)
                _log.info("motor_code auto: the Python %s (%s)", what, err)
        stack.enter_context(python())
        return code, reason

    # --- stepping -----------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps with the voltage held."""
        if not self.active and (self.config.motor == "callback" or self.screw_code):
            raise RuntimeError("step() outside 'with plant:': the motor callback is not installed")
        mujoco.mj_step(self.model, self.data, nstep=n)

    def reset(self) -> None:
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)

    def reset_open(self) -> None:
        """Back to the reset state (jaw fully open, zero current, object at rest), keeping the
        simulation time, the model's changes (stiffness, removed object), mjData.userdata
        (an in-step C controller's state) and, with motor heating, the winding's
        temperature (a recovery does not cool the copper; a non-finite one starts at
        T_amb): the safe recovery from a non-finite state."""
        time, userdata = self.data.time, self.data.userdata.copy()
        rise = float(self.data.act[self._rise]) if self._rise >= 0 else 0.0
        mujoco.mj_resetData(self.model, self.data)
        self.data.time = time if math.isfinite(time) else 0.0
        self.data.userdata[:] = userdata
        if self._rise >= 0 and math.isfinite(rise):
            self.data.act[self._rise] = rise
        mujoco.mj_forward(self.model, self.data)

    @property
    def state_finite(self) -> bool:
        """Whether positions, velocities and currents are all finite."""
        d = self.data
        return bool(np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()
                    and np.isfinite(d.act).all())

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def gear(self) -> float:
        """rad/m, the screw as compiled: the motor actuator's gear (θ = gear · q)."""
        return float(self.model.actuator_gear[self._motor, 0])

    # --- named state --------------------------------------------------------------------
    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def voltage(self) -> float:
        """Terminal voltage command (V)."""
        return float(self.data.ctrl[self._motor])

    @voltage.setter
    def voltage(self, value: float) -> None:
        self.data.ctrl[self._motor] = value

    @property
    def current(self) -> float:
        """Armature current (A): the motor actuator's (last) activation. On the native
        backend with a current limit, the dcmotor's current, which its torque clamp does not
        limit (docs/physics.md, "Motor drive realism")."""
        return float(self.data.act[self._act])

    @property
    def winding_temperature(self) -> float:
        """Winding temperature (°C) with motor heating on: T_amb + the rise the motor's
        first activation holds (reset starts it at T_amb again; reset_open keeps it)."""
        if self._rise < 0:
            raise ValueError("winding_temperature: motor heating is off (SceneConfig.thermal "
                             "None; a plant file's [motor.thermal] turns it on)")
        return self.config.thermal.ambient_temperature + float(self.data.act[self._rise])

    @property
    def winding_resistance(self) -> float:
        """Winding resistance R(T) (Ω): R0·(1 + α (T − T0)) with heating on, else R0."""
        if self._rise < 0:
            return self.config.motor_params.resistance
        return self.config.thermal.resistance(self.config.motor_params,
                                              self.winding_temperature)

    @property
    def jaw_position(self) -> float:
        """Closing travel of the moving jaw from fully open (m)."""
        return float(self.data.qpos[self._qpos_jaw])

    @property
    def jaw_velocity(self) -> float:
        """Closing speed of the moving jaw (m/s)."""
        return float(self.data.qvel[self._qvel_jaw])

    @property
    def jaw_range(self) -> tuple[float, float]:
        """Travel limits of the carriage (m)."""
        return self._jaw_range

    @property
    def rotor_angle(self) -> float:
        """Motor encoder reading: rotor angle (rad) = gear·jaw_position."""
        return float(self.data.sensordata[self._encoder_adr])

    @property
    def rotor_speed(self) -> float:
        """Rotor speed (rad/s)."""
        return float(self.data.actuator_velocity[self._motor])

    @property
    def contact_force(self) -> float:
        """Load-cell reading: normal force of the jaw on the object (N), from the touch sensor."""
        return float(self.data.sensordata[self._touch_adr])

    @property
    def object_compression(self) -> float:
        """Squeeze of a spring (or sls) object's pad from its rest length (m); nan for other
        objects."""
        if self._spring < 0:
            return math.nan
        return -float(self.data.qpos[self.model.jnt_qposadr[self._spring]])

    @property
    def stiffness(self) -> float:
        """Current spring rate of a spring object (N/m)."""
        self._require_spring("stiffness")
        return float(self.model.jnt_stiffness[self._spring])

    # --- environment change while running ------------------------------------------------
    def set_stiffness(self, stiffness: float) -> None:
        """Change the spring object's stiffness (N/m) now, mid-run, without reloading."""
        self._require_spring("set_stiffness")
        if not (math.isfinite(stiffness) and stiffness > 0):
            raise ValueError(f"stiffness must be finite and > 0 (N/m), got {stiffness!r}")
        self.model.jnt_stiffness[self._spring] = stiffness

    def swap_object(self, object: str | ObjectParams) -> None:
        """Replace the spring object by another spring object (by name) mid-run.

        The linear objects share one geometry, so the swap writes stiffness,
        damping and travel into the model; the state carries on. Swapping to
        or from the flex sponge needs a new Plant (different bodies).
        """
        new = object if isinstance(object, ObjectParams) else object_params(object)
        check_swap(self.config.object, new)
        m = self.model
        stiffness, damping, travel = spring_joint(new)
        m.jnt_stiffness[self._spring] = stiffness
        m.dof_damping[m.jnt_dofadr[self._spring]] = damping
        m.jnt_range[self._spring] = travel
        self.config = dataclasses.replace(self.config, object=new)

    @functools.cached_property
    def contact_travel(self) -> float:
        """Closing travel (m) at which the jaw touches the object at rest (0.010 for the
        built-in objects), from MuJoCo's collision on the compiled model."""
        travel = jaw_contact_travel(self.model)
        if travel is None:  # user objects are checked on load: this is a built-in model bug
            raise RuntimeError(f"object {self.config.object.name!r}: the jaw cannot reach it")
        return travel

    @property
    def object_present(self) -> bool:
        """False while :meth:`set_object_present` has removed the object."""
        return self._object_bits is None

    def set_object_present(self, present: bool) -> None:
        """Remove the object (the jaw closes on nothing) or put it back.

        Removal zeroes the contype and conaffinity of the object's geoms and flexes
        that can touch the jaw, so no contact forms; the bodies stay (and a spring
        pad relaxes to its rest length). Restoring writes the saved bits back: do it
        with the jaw clear of the object (``jaw_position < contact_travel``).
        """
        m = self.model
        if not present and self._object_bits is None:
            _ = self.contact_travel  # measured (and cached) while the object is there
            self._object_bits = {
                "geom": [(g, int(m.geom_contype[g]), int(m.geom_conaffinity[g]))
                         for g in self._object_geoms],
                "flex": [(f, int(m.flex_contype[f]), int(m.flex_conaffinity[f]))
                         for f in self._object_flexes]}
            for g in self._object_geoms:
                m.geom_contype[g] = m.geom_conaffinity[g] = 0
            for f in self._object_flexes:
                m.flex_contype[f] = m.flex_conaffinity[f] = 0
        elif present and self._object_bits is not None:
            for g, contype, conaffinity in self._object_bits["geom"]:
                m.geom_contype[g], m.geom_conaffinity[g] = contype, conaffinity
            for f, contype, conaffinity in self._object_bits["flex"]:
                m.flex_contype[f], m.flex_conaffinity[f] = contype, conaffinity
            self._object_bits = None

    def _require_spring(self, what: str) -> None:
        if self.config.object.kind != "spring":  # an sls pad's joint is only its K∞
            raise ValueError(f"{what}: object {self.config.object.name!r} is not a spring object")

    # --- visuals ------------------------------------------------------------------------
    def sync_screw(self) -> None:
        """Turn the drawn lead screw to the rotor angle (call before rendering)."""
        self.data.mocap_quat[self._screw_mocap] = screw_quaternion(self.rotor_angle)


def screw_quaternion(angle: float) -> tuple[float, float, float, float]:
    """Orientation of the drawn screw at rotor angle ``angle`` (rad).

    Closing travel is along −x; a right-hand thread turns about −x as it advances.
    """
    return (math.cos(angle / 2), -math.sin(angle / 2), 0.0, 0.0)


def contact_force_reference(model: mujoco.MjModel, data: mujoco.MjData, geom: str) -> float:
    """Sum of the normal forces of the contacts that involve ``geom``, by mj_contactForce.

    The plain reference the load cell (touch sensor) is checked against.
    """
    gid = model.geom(geom).id
    total = 0.0
    wrench = np.zeros(6)
    for i in range(data.ncon):
        contact = data.contact[i]
        if gid in (contact.geom1, contact.geom2):
            mujoco.mj_contactForce(model, data, i, wrench)
            total += wrench[0]
    return total
