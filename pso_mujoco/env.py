"""The gripper as a dm_control environment: ``env = load(object=..., random=...)``.

:func:`load` returns a :class:`GripperEnvironment`, a
``dm_control.rl.control.Environment`` (and so a ``dm_env.Environment``), made of

* :class:`GripperPhysics`, a ``dm_control.mujoco.Physics`` around the very
  ``MjData`` of a :class:`~pso_mujoco.model.plant.Plant`, with the plant's named
  readers (contact force, jaw position and velocity, motor current, rotor angle);
* :class:`GripTask`, a ``dm_control.suite.base.Task``: the jaw starts open at a
  seeded random travel, the reward is a tolerance-shaped function of the force
  error, and the episode ends early (discount 0) if the load cell's rating is
  exceeded.

**Actions.** ``action="voltage"``: the motor's terminal voltage, bounded by
±supply (V). ``action="force"``: the force command (N, bounded by [0, load-cell
rating]) of the paper's hybrid controller, which runs inside the physics step
(``mjcb_control`` with sample-and-hold at its control period, through
:class:`~pso_mujoco.evaluate.online.InStepControl`) with fixed impedance (m, b, k).

**Stepping.** The environment steps with ``legacy_step=False``: one agent step
is ``mj_step(model, data, n)``, exactly what :meth:`Plant.step` does, so an
episode reproduces a Plant run step for step. (dm_control's default legacy step
ends each step with ``mj_step1``, which calls ``mjcb_control``: the controller
would tick before the agent's next command is set.) After a step the load cell
and encoder readings describe the start of the last physics step (0.5 ms ago),
as the in-step controller samples them; ``qpos``/``qvel``/``act`` are current.
In force mode an agent step is a whole number of controller periods, so every
step and every episode starts on a controller tick (stepping ``env.physics``
directly by other counts shifts that phase).

**Callbacks.** The motor's ``mjcb_act_dyn`` (callback backend) and, in force
mode, the controller's ``mjcb_control`` are installed when :func:`load` returns
and removed by :meth:`GripperEnvironment.close` (also ``with load(...) as env:``,
as every ``dm_env.Environment``). If an environment is dropped without being
closed, a ``weakref.finalize`` removes them when it is garbage-collected or at
interpreter exit. They are keyed on the plant's ``MjModel``/``MjData``, which
are the objects dm_control passes to ``mj_step`` (``physics.model.ptr``,
``physics.data.ptr``), so several environments coexist in one process.
"""

from __future__ import annotations

import collections
import contextlib
import json
import math
import os
import weakref
from dataclasses import dataclass

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import wrapper
from dm_control.rl import control
from dm_control.suite import base
from dm_control.utils import rewards
from dm_env import specs

from pso_mujoco.control import ControllerConfig, ScalarHybridForceController
from pso_mujoco.control.cycle import GripCycle, Phase
from pso_mujoco.control.types import NOMINAL_OPTIMUM, ImpedanceParams, control_steps
from pso_mujoco.evaluate.online import InStepControl
from pso_mujoco.model.params import LOAD_CELL_RATING_N, ObjectParams, _unknown_name_message
from pso_mujoco.model.plant import Plant
from pso_mujoco.model.plantfile import PlantSpec, plant_spec
from pso_mujoco.model.scene import set_jaw_travel

__all__ = [
    "ACTIONS",
    "DEFAULT_IMPEDANCE",
    "DEFAULT_TIME_LIMIT",
    "GripTask",
    "GripTaskConfig",
    "GripperEnvironment",
    "GripperPhysics",
    "impedance_from_summary",
    "load",
]

ACTIONS = ("voltage", "force")

#: Fixed impedance for action="force": the nominal object's offline optimum.
DEFAULT_IMPEDANCE = NOMINAL_OPTIMUM

#: s per episode: closing from 5 mm open to 10 N on the soft object takes about 1.3 s at
#: full speed, which leaves time to hold the force.
DEFAULT_TIME_LIMIT = 3.0

_DEFAULT_CYCLE = GripCycle()


@dataclass(frozen=True)
class GripTaskConfig:
    """What the task asks for, how it scores it and where episodes start."""

    target_force: float = _DEFAULT_CYCLE.force_command  # N, the force to hold (paper: 10 N)
    force_tolerance: float = 0.5  # N, |error| within which the reward is 1
    force_margin: float | None = None  # N beyond the tolerance where the reward is
    #   value_at_margin; None: half the way from an empty grip to the tolerance,
    #   (target − tolerance)/2 (4.75 N at 10 N), so an empty grip scores value_at_margin⁴
    value_at_margin: float = 0.1  # reward at tolerance + margin (gaussian tail)
    initial_travel: tuple[float, float] = (0.0, _DEFAULT_CYCLE.open_position)  # m of closing
    #   travel from fully open, drawn uniformly per episode (spring objects: face at 10 mm)
    force_limit: float = LOAD_CELL_RATING_N  # N: above this the episode ends, discount 0

    def __post_init__(self) -> None:
        for name in ("target_force", "force_tolerance", "force_limit"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"GripTaskConfig.{name} must be finite and > 0 (N), "
                                 f"got {value!r}")
        if self.force_margin is not None and not (
                math.isfinite(self.force_margin) and self.force_margin > 0):
            raise ValueError("GripTaskConfig.force_margin must be None or finite and > 0 (N), "
                             f"got {self.force_margin!r}")
        if not 0.0 < self.value_at_margin < 1.0:
            raise ValueError("GripTaskConfig.value_at_margin must be in (0, 1), "
                             f"got {self.value_at_margin!r}")
        low, high = self.initial_travel
        if not (math.isfinite(low) and math.isfinite(high) and 0.0 <= low <= high):
            raise ValueError("GripTaskConfig.initial_travel must be (low, high) with "
                             f"0 <= low <= high (m), got {self.initial_travel!r}")
        if self.force_tolerance >= self.target_force:
            raise ValueError(f"GripTaskConfig.force_tolerance ({self.force_tolerance!r} N) must "
                             f"be below target_force ({self.target_force!r} N): else an empty "
                             "grip is within the tolerance")
        if self.target_force >= self.force_limit:
            raise ValueError(f"GripTaskConfig.target_force ({self.target_force!r} N) must be "
                             f"below force_limit ({self.force_limit!r} N)")

    @property
    def margin(self) -> float:
        """The reward's margin in N: ``force_margin``, or (target − tolerance)/2.

        Why not the target force (as before): the gaussian tail then gave an empty grip
        value_at_margin^0.9 = 0.125 a step at 10 N, so an agent that did nothing scored 375
        an episode. Half the way, an empty grip lies two margins out: value_at_margin⁴
        (1e-4), near 0 whatever the target, as dm_control's suite tasks score no progress.
        """
        if self.force_margin is not None:
            return self.force_margin
        return (self.target_force - self.force_tolerance) / 2


class GripperPhysics(dm_mujoco.Physics):
    """dm_control Physics sharing a :class:`Plant`'s model and data.

    Named readers are methods (dm_control style: ``physics.contact_force()``)
    in the plant's units: N, m, m/s, A, rad, V. ``physics.model.ptr`` and
    ``physics.data.ptr`` are ``plant.model`` and ``plant.data``.
    """

    _plant: Plant | None = None

    @classmethod
    def from_plant(cls, plant: Plant) -> GripperPhysics:
        """A Physics over ``plant.data`` (no copy: stepping one steps the other)."""
        physics = cls(wrapper.MjData(plant.data))
        physics._plant = plant
        return physics

    @property
    def plant(self) -> Plant:
        """The plant (e.g. ``set_stiffness`` or ``swap_object`` mid-episode)."""
        if self._plant is None:
            raise RuntimeError("this GripperPhysics has no plant (make it with from_plant)")
        return self._plant

    def copy(self, share_model: bool = False):
        # A copy would have its own MjData, which neither the controller callback nor
        # (without share_model) the motor callback is registered for: it would not simulate
        # the gripper.
        raise NotImplementedError(
            "GripperPhysics cannot be copied: its callbacks are registered for this MjData "
            "only; build another environment with pso_mujoco.env.load")

    # --- named state --------------------------------------------------------------------
    def contact_force(self) -> float:
        """Load-cell reading (N)."""
        return self.plant.contact_force

    def jaw_position(self) -> float:
        """Closing travel of the moving jaw from fully open (m)."""
        return self.plant.jaw_position

    def jaw_velocity(self) -> float:
        """Closing speed of the moving jaw (m/s)."""
        return self.plant.jaw_velocity

    def current(self) -> float:
        """Armature current (A)."""
        return self.plant.current

    def rotor_angle(self) -> float:
        """Encoder reading (rad)."""
        return self.plant.rotor_angle

    def voltage(self) -> float:
        """Terminal voltage applied to the motor (V)."""
        return self.plant.voltage

    # --- rendering ----------------------------------------------------------------------
    def render(self, *args, **kwargs) -> np.ndarray:
        """dm_control's render, with the drawn screw turned and the kinematics current.

        ``mj_fwdPosition`` recomputes poses, flex vertices and tendons from qpos (after
        a step they date from its start) without calling any callback; the next mj_step
        recomputes all of it, so rendering does not change the trajectory.
        """
        self.plant.sync_screw()
        mujoco.mj_fwdPosition(self.model.ptr, self.data.ptr)
        return super().render(*args, **kwargs)

    def close_renderer(self) -> None:
        """Free the OpenGL and MuJoCo rendering contexts, if any were made."""
        with self._contexts_lock:
            if self._contexts:
                self._free_rendering_contexts()


class _CommandRunner:
    """The runner :class:`InStepControl` ticks: the hybrid controller on a held command."""

    __slots__ = ("command", "controller", "phase")

    def __init__(self, controller: ScalarHybridForceController) -> None:
        self.controller = controller
        self.command = 0.0  # N
        self.phase = int(Phase.HOLDING)  # no cycle: force control on the agent's command

    def tick(self, force: float, angle: float) -> float:
        return self.controller.update(self.command, force, angle)


class GripTask(base.Task):
    """Squeeze the object to ``config.target_force`` and hold it.

    Observations (each a float64 array of shape (1,)): ``contact_force`` (N),
    ``force_error`` = target − contact force (N), ``jaw_position`` (m),
    ``jaw_velocity`` (m/s), ``current`` (A), ``rotor_angle`` (rad) and
    ``voltage`` (V, the applied voltage: the action, or the controller's output).

    Reward: dm_control's ``rewards.tolerance(error, bounds=(−tol, tol), margin,
    sigmoid="gaussian", value_at_margin)``: 1 while |error| ≤ ``force_tolerance``
    (0.5 N), falling as a gaussian to ``value_at_margin`` (0.1) at ``force_tolerance +
    margin``; the default margin, (target − tolerance)/2 = 4.75 N at 10 N, puts an empty
    grip (no contact) at value_at_margin⁴ = 1e-4. It lies in [0, 1].
    """

    def __init__(self, *, action: str, config: GripTaskConfig, supply_voltage: float,
                 runner: _CommandRunner | None, random: np.random.RandomState) -> None:
        super().__init__(random=random)
        self.action = action
        self.config = config
        self._runner = runner
        low, high, name = ((-supply_voltage, supply_voltage, "voltage") if action == "voltage"
                           else (0.0, LOAD_CELL_RATING_N, "force_command"))
        self._spec = specs.BoundedArray(shape=(1,), dtype=np.float64, minimum=np.array([low]),
                                        maximum=np.array([high]), name=name)

    @property
    def controller(self) -> ScalarHybridForceController | None:
        """The in-step hybrid controller (force mode), for inspection; else None."""
        return None if self._runner is None else self._runner.controller

    def action_spec(self, physics: GripperPhysics) -> specs.BoundedArray:
        return self._spec

    def initialize_episode(self, physics: GripperPhysics) -> None:
        """Jaw at rest at a seeded random travel; the controller restarts from there."""
        low, high = self.config.initial_travel
        # The carriage's joint, and the nut's with it (a screw with backlash).
        set_jaw_travel(physics.model.ptr, physics.data.ptr, self.random.uniform(low, high))
        if self._runner is not None:
            physics.after_reset()  # sensors of the new state; actuation off: no control tick
            self._runner.controller.reset(physics.rotor_angle())
            self._runner.command = 0.0
        super().initialize_episode(physics)

    def before_step(self, action, physics: GripperPhysics) -> None:
        values = np.asarray(action, dtype=float).reshape(-1)
        if values.size != 1 or not math.isfinite(values[0]):
            raise ValueError(f"action ({self._spec.name}) must be one finite number, "
                             f"got {action!r}")
        value = float(values[0])
        if self._runner is None:
            physics.plant.voltage = value  # MuJoCo clamps it to the ctrlrange, ±supply
        else:
            # Held until the next action; the controller reads it at its next tick.
            self._runner.command = min(max(value, 0.0), LOAD_CELL_RATING_N)

    def get_observation(self, physics: GripperPhysics) -> collections.OrderedDict:
        force = physics.contact_force()
        obs = collections.OrderedDict()
        for name, value in (("contact_force", force),
                            ("force_error", self.config.target_force - force),
                            ("jaw_position", physics.jaw_position()),
                            ("jaw_velocity", physics.jaw_velocity()),
                            ("current", physics.current()),
                            ("rotor_angle", physics.rotor_angle()),
                            ("voltage", physics.voltage())):
            obs[name] = np.array([value], dtype=np.float64)
        return obs

    def get_reward(self, physics: GripperPhysics) -> float:
        cfg = self.config
        error = cfg.target_force - physics.contact_force()
        return float(rewards.tolerance(error, bounds=(-cfg.force_tolerance, cfg.force_tolerance),
                                       margin=cfg.margin, sigmoid="gaussian",
                                       value_at_margin=cfg.value_at_margin))

    def get_termination(self, physics: GripperPhysics) -> float | None:
        """Discount 0 once the load cell reads above its rating (the grip broke it)."""
        return 0.0 if physics.contact_force() > self.config.force_limit else None


class GripperEnvironment(control.Environment):
    """A dm_control Environment that owns the MuJoCo callbacks of its plant.

    ``close()`` removes them (idempotent) and frees the renderer; afterwards
    ``reset`` and ``step`` raise. A ``weakref.finalize`` removes them too if the
    environment is garbage-collected unclosed, or at interpreter exit.
    """

    def __init__(self, physics: GripperPhysics, task: GripTask, *,
                 resources: contextlib.ExitStack, time_limit: float, n_sub_steps: int,
                 flat_observation: bool = False) -> None:
        super().__init__(physics, task, time_limit=time_limit, n_sub_steps=n_sub_steps,
                         flat_observation=flat_observation, legacy_step=False)
        # The finaliser holds the resources, not the environment, so it cannot keep the
        # environment alive; the callback registry holds only handlers of the plant.
        self._release = weakref.finalize(self, resources.close)

    @property
    def closed(self) -> bool:
        return not self._release.alive

    def close(self) -> None:
        """Remove the motor and controller callbacks and free the rendering contexts."""
        self._release()
        self.physics.close_renderer()

    def reset(self):
        self._require_open("reset")
        return super().reset()

    def step(self, action):
        self._require_open("step")
        return super().step(action)

    def _require_open(self, what: str) -> None:
        if self.closed:
            raise RuntimeError(f"{what}() on a closed GripperEnvironment: its callbacks are "
                               "removed; load a new one")


def impedance_from_summary(*, path: str | os.PathLike) -> ImpedanceParams:
    """The impedance ``best: {m, b, k}`` of a tuning summary JSON file."""
    name = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as handle:
            summary = json.load(handle)
    except json.JSONDecodeError as error:
        raise ValueError(f"impedance summary {name!r} is not valid JSON: {error}") from None
    best = summary.get("best") if isinstance(summary, dict) else None
    if not (isinstance(best, dict) and {"m", "b", "k"} <= best.keys()):
        raise ValueError(f"impedance summary {name!r} needs a field 'best': "
                         f"{{'m': ..., 'b': ..., 'k': ...}}, got best={best!r}")
    try:
        return ImpedanceParams(m=float(best["m"]), b=float(best["b"]), k=float(best["k"]))
    except (TypeError, ValueError) as error:
        raise ValueError(f"impedance summary {name!r}: {error}") from None


def load(*, object: str | ObjectParams = "nominal", action: str = "voltage",
         random: int | np.random.Generator | np.random.RandomState | None = None,
         impedance: ImpedanceParams | str | os.PathLike | None = None,
         time_limit: float = DEFAULT_TIME_LIMIT, control_timestep: float | None = None,
         motor: str = "callback", controller: ControllerConfig | None = None,
         task: GripTaskConfig | None = None, flat_observation: bool = False,
         plant: PlantSpec | str | os.PathLike | None = None) -> GripperEnvironment:
    """The gripper gripping ``object`` as a dm_control environment.

    Args:
      object: an object name of :data:`pso_mujoco.model.params.OBJECTS` (or ObjectParams).
      action: ``"voltage"`` (V, within ±supply) or ``"force"`` (N command to the hybrid
        controller in the physics step).
      random: the task's randomness, as ``dm_control.suite.load``'s: None (the default) for
        a fresh seed from the operating system's entropy, an int seed, a
        ``numpy.random.RandomState`` (dm_control's kind, used as it is) or a
        ``numpy.random.Generator`` (its bit generator is shared).
      impedance: force mode only: (m, b, k) as ImpedanceParams, or the path of a tuning
        summary JSON with ``best: {m, b, k}``; None: :data:`DEFAULT_IMPEDANCE`.
      time_limit: episode length in s (``math.inf`` for none).
      control_timestep: s between agent actions, a whole number of physics steps (and in
        force mode of controller periods); None: the controller's period (1 ms).
      motor: ``"callback"`` (mjcb_act_dyn) or ``"native"`` (MuJoCo's dcmotor).
      controller: the hybrid controller's settings (force mode); None: the defaults for
        the scene's drive (supply voltage and gear).
      task: target, reward and initial-state settings; None: ``GripTaskConfig()``.
      flat_observation: dm_control's option: one concatenated observation array.
      plant: a plant file's path or a :class:`~pso_mujoco.model.plantfile.PlantSpec` (None:
        the paper's plant): its motor, drive and step build the scene, its servo gains and
        supply the default controller, and ``object`` may name its objects. The
        environment observes the true sensors: a plant's [sensors] is an error here.
    """
    _check_arguments(action=action, impedance=impedance, controller=controller,
                     time_limit=time_limit, task=task)
    random_state = _random_state(random)
    task_config = GripTaskConfig() if task is None else task
    spec = plant_spec(plant)  # a file's path is read here, the boundary
    if spec.sensors:
        raise ValueError(f"plant {spec.source or '(PlantSpec)'}: sets [sensors], which the "
                         "environment does not model (it observes the true load cell and "
                         "encoder): remove them for env.load")
    if isinstance(object, str) and spec.object(object):
        object = spec.object(object)
    plant = Plant.make(object=object, motor=motor, **spec.scene_options())
    if task_config.initial_travel[1] > plant.jaw_range[1]:
        raise ValueError(f"GripTaskConfig.initial_travel {task_config.initial_travel!r} (m) "
                         f"must lie within the carriage's travel {plant.jaw_range!r}")
    drive = plant.config.drive
    config = controller if controller is not None else ControllerConfig.for_spec(
        spec, objects=(plant.config.object,))
    n_sub_steps = _sub_steps(control_timestep, plant.timestep,
                             config.control_period if action == "force" else None,
                             default=config.control_period)
    params = _impedance(impedance) if action == "force" else None
    resources = contextlib.ExitStack()
    try:
        resources.enter_context(plant)  # the motor callback (callback backend)
        runner = None
        if params is not None:
            runner = _CommandRunner(ScalarHybridForceController(config=config, gear=plant.gear))
            runner.controller.set_params(params.as_tuple())
            resources.enter_context(InStepControl(plant, runner=runner))  # mjcb_control
        physics = GripperPhysics.from_plant(plant)
        grip = GripTask(action=action, config=task_config, supply_voltage=drive.supply_voltage,
                        runner=runner, random=random_state)
        return GripperEnvironment(physics, grip, resources=resources, time_limit=time_limit,
                                  n_sub_steps=n_sub_steps, flat_observation=flat_observation)
    except BaseException:
        resources.close()
        raise


def _check_arguments(*, action: str, impedance, controller, time_limit, task) -> None:
    if action not in ACTIONS:
        raise ValueError(_unknown_name_message("action", action, ACTIONS))
    if action == "voltage":
        for name, value in (("impedance", impedance), ("controller", controller)):
            if value is not None:
                raise ValueError(f"{name}={value!r} applies to action='force' only "
                                 "(the voltage action drives the motor directly)")
    if task is not None and not isinstance(task, GripTaskConfig):
        raise TypeError(f"task must be a GripTaskConfig or None, got {type(task).__name__}")
    if not (isinstance(time_limit, (int, float)) and time_limit > 0):  # inf allowed, nan not
        raise ValueError(f"time_limit must be > 0 (s) or math.inf, got {time_limit!r}")


def _random_state(random) -> np.random.RandomState:
    if random is None:
        return np.random.RandomState()  # seeded from the OS, as dm_control's Task(None)
    if isinstance(random, np.random.RandomState):
        return random
    if isinstance(random, np.random.Generator):
        return np.random.RandomState(random.bit_generator)
    if isinstance(random, (int, np.integer)) and not isinstance(random, bool):
        return np.random.RandomState(int(random))
    raise TypeError("random must be None, an int seed, a numpy.random.Generator or a "
                    f"numpy.random.RandomState, got {random!r}")


def _impedance(impedance) -> ImpedanceParams:
    if impedance is None:
        return DEFAULT_IMPEDANCE
    if isinstance(impedance, ImpedanceParams):
        return impedance
    if isinstance(impedance, (str, os.PathLike)):
        return impedance_from_summary(path=impedance)
    raise TypeError("impedance must be None, an ImpedanceParams or the path of a tuning "
                    f"summary JSON, got {impedance!r}")


def _sub_steps(control_timestep: float | None, timestep: float, period: float | None, *,
               default: float) -> int:
    """Physics steps per agent step, checked against the physics step and controller period."""
    value = default if control_timestep is None else control_timestep
    for name, unit in (("physics step", timestep), ("controller period", period)):
        if unit is None:
            continue
        try:
            control_steps(value if isinstance(value, (int, float)) else math.nan, unit)
        except ValueError:
            raise ValueError(f"control_timestep must be a whole number >= 1 of the {name} "
                             f"({unit!r} s), got {control_timestep!r}") from None
    return control_steps(value, timestep)
