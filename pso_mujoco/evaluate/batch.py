"""Batch mode: a whole swarm's grip cycles at once, stepped by :mod:`mujoco.batch`.

**Online mode** (:class:`pso_mujoco.evaluate.online.InStepEvaluator`) is the
paper's experiment: one running plant, the particles' cycles one after
another, each opening the jaw from wherever the previous cycle left it, with
the controller inside ``mj_step`` (``mjcb_control``) and the motor as a Python
``mjcb_act_dyn``.

**Batch mode** (:class:`BatchEvaluator`) is for offline studies (sweeps over
seeds, objects and settings), where speed decides what a user can afford:

* every particle gets its own, independent copy of the plant, and every copy
  starts from the same :class:`StartState` (:func:`start_state`), so no cycle
  sees what another one did. By default that is the *open state*: the jaw at
  rest at ``GripCycle.open_position``, where the cycle's own opening phase
  leaves it from the model's reset state; a cycle's opening phase then ends at
  its first tick. With ``warm_up=params`` it is the *held state*, plant and
  controller as one full warm-up cycle with those parameters leaves them:
  every cycle then opens from a held grip, as online (each cycle is some
  0.3 s longer);
* the copies are stepped together by one :class:`mujoco.batch.Batch` on a
  thread pool, with the native ``dcmotor`` backend: a Python callback makes
  every batch call raise;
* the vectorised :class:`~pso_mujoco.control.HybridForceController`,
  :class:`~pso_mujoco.control.cycle.GripCycleRunner` and
  :class:`~pso_mujoco.control.sensors.Sensors` are stepped between batch calls, one
  tick per control period (1 ms = 2 physics steps): read the load cell and the
  encoder of every copy, compute the voltages, write them, step;
* a copy stops stepping when its cycle is done, and a call returns when all
  are.

**Swarm mode** (the default where it covers the run: the paper's Impedance law, ideal
sensors) does the same with no Python between physics steps: the controller, the cycle
and the supervisor above run in C inside the batch's steps
(:func:`~pso_mujoco.evaluate.native_control.run_swarm`), each simulation carrying its
state and its particle in its userdata, and Python only looks between calls of many
ticks. Its results are the loop's above, bit for bit. The loop stays for what C does
not cover (a user's law in vector form, sensor noise), for a simulation MuJoCo reset or
that raised (run again on it), and as the reference (``control_code="python"``).

Each particle's result is what :func:`run_sequential` (one ``MjData``,
``mj_step``, the same controller with ``n = 1``) gives for it alone:
bit-identical at any thread count, whatever else shares the batch
(tests/test_batch.py). With sensor noise the draws are shared among the
copies, so results then agree in distribution only.

**Against online mode.** The same parameters do not score exactly alike: the
start state, the motor backend and the sampling below move the hold ISE by a
few per cent (nominal object, nominal optimum: 0.0620 N²·s from the open
state, 0.0603 from the held state, 0.0630 online, 0.0643 online with the
native motor, when this was written; scripts/bench.py reports the first three
in docs/reports/performance.md). Batch mode ranks particles for offline studies; the
paper's experiment is online mode.

**Sampling.** After a batch call the sensors are those of its last physics step
(as after ``mj_step``): the encoder describes that step's start state, one physics
step (0.5 ms) old; the load cell is the force of that step, with its voltage in it
(docs/physics.md, "Sensors"). Online, the encoder is read inside the step and is current, and
the load cell is the same previous step's force.

**Per-simulation objects.** ``mujoco.batch`` gives simulations their own model
values in two ways: ``Batch.expand(field)`` makes a model field
per-simulation, an ``(nsim, ...)`` array written in place, and
``Batch.set_models(models)`` runs each simulation on a caller's ``MjModel`` of
the same sizes. The spring objects differ only in ``jnt_stiffness``,
``dof_damping`` and ``jnt_range`` of the joint ``object/spring``, none of which
``mj_setConst`` reads, so the evaluator expands those three fields once and
writes every simulation's object at each call, as :meth:`Plant.swap_object`
does for one plant. The flex sponge has other bodies: it needs an evaluator of
its own (``object="sponge"``), with one object for all simulations.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from pso_mujoco.control import ControlLaw, ControllerConfig, HybridForceController, Impedance
from pso_mujoco.control.cycle import CycleMetrics, GripCycle, GripCycleRunner, Phase
from pso_mujoco.control.sensors import SensorModel, Sensors
from pso_mujoco.control.types import (
    CycleResult,
    Params,
    Recovery,
    Trace,
    control_steps,
    cycle_failure,
)
from pso_mujoco.evaluate import native_control
from pso_mujoco.evaluate.online import guarded_cycle
from pso_mujoco.model import screw as _screw
from pso_mujoco.model.native import screw as _native_screw
from pso_mujoco.model.params import (
    DEFAULT_DRIVE,
    DEFAULT_SIM,
    IDEAL_SCREW,
    TABLE_I,
    DriveParams,
    MotorParams,
    ObjectParams,
    ScrewParams,
    SimParams,
    check_swap,
    object_params,
    spring_joint,
)
from pso_mujoco.model.plant import CONTROLLER_USERDATA, NAMES, Plant
from pso_mujoco.model.plantfile import PlantSpec
from pso_mujoco.model.scene import SceneConfig, load_model

__all__ = ["BatchEvaluator", "StartState", "run_sequential", "start_state"]

#: The state a cycle starts from and is restored to (mjSTATE_INTEGRATION: time, qpos,
#: qvel, act, warm start, ctrl, ...): everything mj_step reads.
STATE = mujoco.mjtState.mjSTATE_INTEGRATION

_OPENING, _DONE = int(Phase.OPENING), int(Phase.DONE)
_METRICS = tuple(field.name for field in dataclasses.fields(CycleMetrics))

#: s of simulation between the supervisor's looks at MuJoCo's warning counters (as
#: InStepEvaluator's default check_every): a simulation that warned stops there.
WARNING_CHECK = 0.01


class _Layout:
    """Addresses the loops read and write, from the compiled model."""

    def __init__(self, model: mujoco.MjModel, config: ControllerConfig) -> None:
        self.ratio = control_steps(config.control_period, model.opt.timestep)  # per tick
        self.check = max(1, int(round(WARNING_CHECK / config.control_period)))  # ticks
        self.force = int(model.sensor_adr[model.sensor(NAMES.load_cell).id])
        self.angle = int(model.sensor_adr[model.sensor(NAMES.encoder).id])
        self.motor = int(model.actuator(NAMES.motor).id)
        self.gear = float(model.actuator_gear[self.motor, 0])  # rad/m, the screw as compiled


def _screw_callbacks(model: mujoco.MjModel, *, batch: bool):
    """The screw's friction callbacks for stepping ``model`` (none without screw friction,
    pso_mujoco.model.screw): in C, which mujoco.batch calls on its threads; the sequential
    paths run the Python reference (bit-identical) where C is not there."""
    if not _screw.screw_actuators(model):
        return contextlib.nullcontext()
    reason = _native_screw.unavailable_reason()
    if reason is None:
        return _native_screw.screw_callback(model)
    if batch:
        raise RuntimeError(f"batch mode steps the screw's friction in C (mujoco.batch calls no "
                           f"Python callback), which is not there: {reason}")
    return _screw.screw_callback(model)


def _max_ticks(cycle: GripCycle, config: ControllerConfig) -> int:
    """Ticks after which a cycle counts as not finished (the bound InStepEvaluator uses)."""
    return int(math.ceil(cycle.max_duration / config.control_period))


def _default_controller(motor: MotorParams, drive: DriveParams,
                        objects: tuple[ObjectParams, ...] = ()) -> ControllerConfig:
    # Servo gains from the motor, ±V the drive's, the load-cell plausibility bound from the
    # jaw speed and the objects (at least the built-ins: a per-simulation object is one).
    return ControllerConfig.for_plant(motor, drive, objects=objects)


def _supervisor(*, finished: bool, error: str) -> str:
    """What the batch loop saw, for :func:`~pso_mujoco.control.types.cycle_failure`."""
    if error:
        return f"MuJoCo error: {error}"
    return "" if finished else "cycle did not finish"


def _warning_counts(warning: np.ndarray) -> np.ndarray:
    """Total MuJoCo warnings per simulation from (..., mjNWARNING, 2) counters."""
    return warning[..., 1].sum(axis=-1)


# --- the start state --------------------------------------------------------------------
@dataclass(frozen=True)
class StartState:
    """Where every cycle of a batch starts (arrays: treat as read-only)."""

    physics: np.ndarray  # the mjSTATE_INTEGRATION vector (time, qpos, qvel, act, ...)
    controller: Mapping[str, np.ndarray] | None = None  # HybridForceController.state()
    # (n = 1) to resume from; None: reset at the encoder angle
    userdata: int = 0  # the model's nuserdata (the vector holds its userdata)

    @property
    def time(self) -> float:
        """s: the simulation time the cycles start at (the state vector's first entry)."""
        return float(self.physics[0])

    def apply(self, controller: HybridForceController, angle) -> None:
        """Put ``controller`` (any n) in this start's state; ``angle`` is the encoder (rad)."""
        if self.controller is None:
            controller.reset(angle)
            return
        controller.load_state(self.controller)


def _sequential_cycle(model: mujoco.MjModel, data: mujoco.MjData, runner: GripCycleRunner,
                      layout: _Layout, *, max_ticks: int, until: Callable[[], bool],
                      noise: Sensors | None = None,
                      trace: list[tuple[float, float, float]] | None = None
                      ) -> tuple[bool, int]:
    """Tick and step one plant until ``until()`` holds after a tick.

    Each tick reads the load cell and the encoder, runs the controller and the
    cycle, writes the voltage and steps one control period. Every
    :data:`WARNING_CHECK` seconds a MuJoCo warning stops the cycle. Returns
    whether ``until()`` came true, and the number of control periods stepped.
    """
    warnings_before = _warning_counts(_warning_array(data))
    for index in range(max_ticks):
        force, angle = data.sensordata[layout.force], data.sensordata[layout.angle]
        if noise is not None:
            force, angle = noise.sample(force, angle)
        voltage = runner.tick(force, angle)
        if trace is not None:
            trace.append((float(np.ravel(force)[0]), float(np.ravel(angle)[0]),
                          float(voltage[0])))
        if until():
            return True, index
        if index % layout.check == 0 and _warning_counts(_warning_array(data)) > warnings_before:
            return False, index  # MuJoCo warned (and may have reset the data): stop here
        data.ctrl[layout.motor] = voltage[0]
        mujoco.mj_step(model, data, nstep=layout.ratio)
    return False, max_ticks


def start_state(model: mujoco.MjModel, *, cycle: GripCycle = GripCycle(),
                controller: ControllerConfig | None = None, law: ControlLaw = Impedance(),
                warm_up: Params | None = None) -> StartState:
    """The state every batch cycle starts from, computed on one plant from the reset state.

    Without ``warm_up``: the *open state*, where the cycle's opening phase (the
    position servo to ``cycle.open_position``) ends by its own criterion (there
    and at rest, or ``open_timeout``); the controller is reset there. With
    ``warm_up``: the *held state*, plant and controller at the end of one full
    cycle with those parameters. ``model`` must use the native motor backend.
    """
    config = controller or _default_controller(TABLE_I, DEFAULT_DRIVE)
    layout = _Layout(model, config)
    data = mujoco.MjData(model)
    with _screw_callbacks(model, batch=False):
        mujoco.mj_forward(model, data)
    control = HybridForceController(config=config, gear=layout.gear, law=law, n=1)
    runner = GripCycleRunner(cycle=cycle, controller=control)
    control.reset(data.sensordata[layout.angle])
    if warm_up is not None:
        control.set_params(warm_up.as_tuple())
    runner.start()
    until = ((lambda: bool(runner.done[0])) if warm_up is not None
             else (lambda: runner.phase[0] != _OPENING))
    with _screw_callbacks(model, batch=False):
        _sequential_cycle(model, data, runner, layout, max_ticks=_max_ticks(cycle, config),
                          until=until)
    if warm_up is not None and (control.tripped[0] or not runner.metrics().reached_band[0]):
        raise ValueError(
            f"warm_up {warm_up!r} does not give a held grip (its cycle tripped or never "
            "reached the error band): choose parameters that grip well"
        )
    physics = np.empty(mujoco.mj_stateSize(model, STATE))
    mujoco.mj_getState(model, data, physics, STATE)
    return StartState(physics=physics,
                      controller=None if warm_up is None else control.state(),
                      userdata=int(model.nuserdata))


# --- the sequential reference ------------------------------------------------------------
def run_sequential(params: Params, *, start: StartState,
                   object: str | ObjectParams = "nominal",
                   controller: ControllerConfig | None = None, law: ControlLaw = Impedance(),
                   cycle: GripCycle = GripCycle(),
                   sensors: SensorModel = SensorModel(), rng: np.random.Generator | None = None,
                   motor_params: MotorParams = TABLE_I, drive: DriveParams = DEFAULT_DRIVE,
                   sim: SimParams = DEFAULT_SIM,
                   trace: list[tuple[float, float, float]] | None = None,
                   screw: ScrewParams = IDEAL_SCREW,
                   contact: str | None = None) -> CycleResult:
    """One grip cycle on its own plant: the reference :class:`BatchEvaluator` must equal.

    Plain and separate from the batch path on purpose: a freshly compiled
    native-backend model of ``object``, one ``MjData`` set to ``start``,
    ``mj_step``, and the vectorised controller with ``n = 1`` stepped between
    control periods (not ``mjcb_control``). The cycle runs until it is done.
    ``trace``, if given, receives every tick's (force N, angle rad, voltage V).
    """
    scene = SceneConfig.make(object=object, motor="native", motor_params=motor_params,
                             drive=drive, sim=sim, userdata=start.userdata, screw=screw,
                             contact=contact)
    model = load_model(scene)
    config = controller or _default_controller(motor_params, drive, (scene.object,))
    layout = _Layout(model, config)
    data = mujoco.MjData(model)
    mujoco.mj_setState(model, data, np.asarray(start.physics, dtype=float), STATE)
    with _screw_callbacks(model, batch=False):
        mujoco.mj_forward(model, data)
    control = HybridForceController(config=config, gear=layout.gear, law=law, n=1)
    runner = GripCycleRunner(cycle=cycle, controller=control)
    noise = None if sensors.is_ideal else Sensors(model=sensors, period=config.control_period,
                                                  n=1, rng=rng)
    start.apply(control, data.sensordata[layout.angle])
    control.rearm()  # as BatchEvaluator: the object may differ from the start state's
    control.set_params(params.as_tuple())
    runner.start()
    warnings_before = _warning_counts(_warning_array(data))
    with _screw_callbacks(model, batch=False):
        finished, ticks = _sequential_cycle(
            model, data, runner, layout, max_ticks=_max_ticks(cycle, config),
            until=lambda: bool(runner.done[0]), noise=noise, trace=trace)
    state = np.empty(mujoco.mj_stateSize(model, STATE))
    mujoco.mj_getState(model, data, state, STATE)
    metrics = runner.metrics()
    failed = cycle_failure(supervisor=_supervisor(finished=finished, error=""),
                           finite=bool(np.all(np.isfinite(state))),
                           warned=_warning_counts(_warning_array(data)) > warnings_before,
                           tripped=bool(metrics.tripped[0]))
    return CycleResult.from_metrics(metrics, params=params, failed=failed,
                                    start_time=start.time,
                                    duration=ticks * config.control_period)


def _warning_array(data: mujoco.MjData) -> np.ndarray:
    return np.array([(w.lastinfo, w.number) for w in data.warning], dtype=float)


# --- batch mode --------------------------------------------------------------------------
class _Lanes:
    """One mujoco.batch.Batch of ``n`` simulations with its controller, runner and views."""

    def __init__(self, model: mujoco.MjModel, *, n: int, threads: int, layout: _Layout,
                 config: ControllerConfig, law: ControlLaw, cycle: GripCycle,
                 spring: int, native: bool = False) -> None:
        self.n = n
        # The C controller reads the load cell its simulation's last step left in its
        # MjData: one MjData per simulation (persistent).
        self.native = native
        self.batch = mjbatch.Batch(model, n, min(threads, n), native)  # no idle threads to wake
        self.controller = HybridForceController(config=config, gear=layout.gear, law=law, n=n)
        self.runner = GripCycleRunner(cycle=cycle, controller=self.controller)
        batch = self.batch
        sensordata = batch.bind("sensordata")  # live: refreshed after every call
        self.force = sensordata[:, layout.force]
        self.angle = sensordata[:, layout.angle]
        self.ctrl = batch.bind("ctrl")[:, layout.motor]  # a view of the state rows
        self.userdata = batch.bind("userdata") if model.nuserdata else None  # of the rows
        self.objects: list[ObjectParams] | None = None  # the present call's, if per simulation
        self.spring = None
        if spring >= 0:  # per-simulation object: expanded once, written at every call
            dof = int(model.jnt_dofadr[spring])
            self.spring = (batch.expand("jnt_stiffness")[:, spring],
                           batch.expand("dof_damping")[:, dof],
                           batch.expand("jnt_range")[:, spring])
        # Preallocated per-tick buffers and per-call results.
        self.finished = np.zeros(n, dtype=bool)
        self.captured = np.zeros(n, dtype=bool)
        self.errored = np.zeros(n, dtype=bool)
        self.end_tick = np.zeros(n, dtype=np.int64)  # control periods stepped
        template = self.runner.metrics()  # the fields and dtypes to capture
        self.results = {name: np.zeros_like(getattr(template, name)) for name in _METRICS
                        if getattr(template, name) is not None}
        self.warnings = np.zeros(n, dtype=np.int64)  # MuJoCo warnings, refreshed by checks
        self.warned = np.zeros(n, dtype=bool)

    def set_objects(self, objects: Sequence[ObjectParams]) -> None:
        stiffness, damping, travel = self.spring
        self.objects = list(objects)
        values = [spring_joint(obj) for obj in objects]
        stiffness[:] = [value[0] for value in values]  # N/m
        damping[:] = [value[1] for value in values]  # N·s/m
        travel[:] = [value[2] for value in values]  # m

    def capture(self, newly: np.ndarray, tick: int) -> None:
        """Freeze the metrics of the simulations whose cycles ended at ``tick``."""
        metrics = self.runner.metrics()
        for name, values in self.results.items():
            values[newly] = getattr(metrics, name)[newly]
        self.end_tick[newly] = tick
        self.captured |= newly


class BatchEvaluator:
    """Grip cycles for a whole swarm at once: one plant copy per particle, on mujoco.batch.

    An :class:`~pso_mujoco.evaluate.protocol.Evaluator`: :meth:`run_cycles` runs the
    entries at once. How batch mode differs from online mode is in the module
    docstring: independent copies from one start state, not one running plant. Its
    :attr:`time` sums the simulations' cycle durations; :attr:`recoveries` stays empty
    (every cycle starts afresh); :meth:`record` traces the first entry of each call.

    ::

        evaluator = BatchEvaluator(object="nominal", threads=2)
        tuner = OnlineTuner(evaluator=evaluator, rng=np.random.default_rng(0))
        reports = tuner.run(12)

    ``threads`` is the batch's thread pool, the caller's thread included.
    ``warm_up`` chooses the start (:func:`start_state`): None, the open state;
    parameters, the held state after one cycle with them. ``rng`` is needed
    only when ``sensors`` adds noise. :attr:`start` is the start state.
    ``guard`` sets the cycle's travel guards from the evaluator's object
    (:func:`~pso_mujoco.evaluate.online.guarded_cycle`), as online; :attr:`cycle` is
    the cycle as run, the one to give :func:`run_sequential`. A failed cycle needs
    no recovery: the next one starts from the start state again. ``control_code``: "auto"
    steps the swarm with the controller and the cycle in C inside the physics steps
    (:func:`~pso_mujoco.evaluate.native_control.run_swarm`) where that covers the
    configuration, else with the vectorised Python controller between batch calls (a
    user's law, sensor noise); "c" insists, "python" forces the latter. Both give the
    same results bit for bit; :attr:`control_code` says which runs. ``plant``: a
    :class:`~pso_mujoco.model.plantfile.PlantSpec` (a plant file's motor, drive and
    step) in place of ``motor_params``, ``drive`` and ``sim``; the default controller's
    servo gains follow the motor either way. ``screw``: the lead screw's friction and
    backlash (:class:`~pso_mujoco.model.params.ScrewParams`, or the plant's); its friction
    runs as C callbacks inside the batch's steps (pso_mujoco.model.native.screw), so batch
    mode needs them built. ``contact``: the jaw-object interface
    (:func:`~pso_mujoco.model.scene.resolve_contact`; None: its rule, or the plant's).
    """

    def __init__(self, *, object: str | ObjectParams = "nominal", threads: int = 1,
                 controller: ControllerConfig | None = None, law: ControlLaw = Impedance(),
                 cycle: GripCycle = GripCycle(), sensors: SensorModel = SensorModel(),
                 rng: np.random.Generator | None = None, warm_up: Params | None = None,
                 guard: bool = True,
                 motor_params: MotorParams = TABLE_I, drive: DriveParams = DEFAULT_DRIVE,
                 sim: SimParams = DEFAULT_SIM, plant: PlantSpec | None = None,
                 control_code: str = "auto", screw: ScrewParams = IDEAL_SCREW,
                 contact: str | None = None) -> None:
        if plant is not None:  # a plant file's motor, drive, step, screw and contact
            if (motor_params, drive, sim, screw, contact) != (TABLE_I, DEFAULT_DRIVE,
                                                              DEFAULT_SIM, IDEAL_SCREW, None):
                raise ValueError("give plant= or motor_params/drive/sim/screw/contact, "
                                 "not both")
            motor_params, drive, sim, screw = plant.motor, plant.drive, plant.sim, plant.screw
            contact = plant.contact
            if isinstance(object, str) and plant.object(object):  # the plant's own object
                object = plant.object(object)
        realism = ({**plant.realism_options(), **plant.rig_options()}  # issues 14 and 21
                   if plant is not None else {})
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ValueError(
                f"threads (the batch's thread pool, caller included) must be an int >= 1, "
                f"got {threads!r}"
            )
        if sensors.force_noise > 0 and not isinstance(rng, np.random.Generator):
            raise TypeError(
                f"rng must be a numpy.random.Generator when sensors add noise, got {rng!r}"
            )
        self.control_code, self.control_code_reason = native_control.choose(
            control_code, law=law, sensors=sensors)
        self.scene = SceneConfig.make(  # userdata: room for the C controller's state
            object=object, motor="native", motor_params=motor_params, drive=drive, sim=sim,
            userdata=CONTROLLER_USERDATA if self.control_code == "c" else 0, screw=screw,
            contact=contact, **realism)
        self.threads = threads
        self.sensors = sensors
        self.rng = rng
        self.controller_config = controller or (
            _default_controller(motor_params, drive, (self.scene.object,)) if plant is None
            else ControllerConfig.for_spec(plant, objects=(self.scene.object,)))
        self.law = law
        self.parameters = law.parameters
        plant = Plant(self.scene)  # never entered: the compiled model and its geometry
        self.model = plant.model
        # The cycle as run: travel guards from the evaluator's object, as InStepEvaluator.
        self.cycle = guarded_cycle(cycle, plant) if guard else cycle
        self._layout = _Layout(self.model, self.controller_config)
        self._spring = (self.model.joint(NAMES.object_spring).id
                        if self.scene.object.kind == "spring" else -1)
        self.object = self.scene.object  # what the simulations grip unless told otherwise
        self.start = start_state(self.model, cycle=self.cycle, controller=self.controller_config,
                                 law=law, warm_up=warm_up)
        self._max_ticks = _max_ticks(self.cycle, self.controller_config)
        self._lanes: dict[tuple[int, bool], _Lanes] = {}
        self.cycles_run = 0
        self._sim_time = 0.0
        self._trace: Trace | None = None
        self.recoveries: list[Recovery] = []  # none: every cycle starts from the start state

    # --- lifetime ------------------------------------------------------------------------
    def __enter__(self) -> BatchEvaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Drop the batches and their thread pools (they are rebuilt if used again)."""
        self._lanes.clear()

    def set_object(self, obj: ObjectParams) -> None:
        """Grip another spring object from the next call on, as :meth:`Plant.swap_object`.

        The start state stays: the open state does not touch the object; a held
        state then meets the new object mid-grip, as a swap does online.
        """
        check_swap(self.object, obj, what="set_object")
        self.object = obj

    def record(self, capacity: int | None) -> Trace | None:
        """Trace the first entry's cycle of each following call (None: stop)."""
        self._trace = None if capacity is None else Trace(capacity)
        return self._trace

    # --- protocol ------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated seconds of all cycles run so far, summed over the simulations."""
        return self._sim_time

    def run_cycle(self, params: Params, *,
                  object: str | ObjectParams | None = None) -> CycleResult:
        """One grip cycle from the start state (a batch of one)."""
        return self.run_cycles([params], objects=None if object is None else [object])[0]

    def run_cycles(self, params: Sequence[Params], *,
                   objects: Sequence[str | ObjectParams] | None = None) -> list[CycleResult]:
        """One grip cycle per entry of ``params``, all at once, each from the start state.

        ``objects`` (spring objects, one per entry) gives each simulation its own
        object; by default all grip the evaluator's :attr:`object`.
        """
        params = self._check_params(params)
        resolved = self._check_objects(objects, len(params))
        lanes = self._lanes_for(len(params))
        if resolved is not None:
            lanes.set_objects(resolved)
        elif lanes.spring is not None:
            lanes.set_objects([self.object] * lanes.n)
        results = self._run(lanes, params)
        self.cycles_run += len(results)
        self._sim_time += sum(result.duration for result in results)
        return results

    # --- validation ----------------------------------------------------------------------
    def _check_params(self, params) -> list[Params]:
        kind = self.parameters.type
        if isinstance(params, kind) or not isinstance(params, Sequence):
            raise TypeError(
                f"params must be a sequence of {kind.__name__}, got {type(params).__name__}"
            )
        if len(params) == 0:
            raise ValueError(f"params must hold at least one {kind.__name__}, got an empty "
                             "sequence")
        for index, item in enumerate(params):
            if not isinstance(item, kind):
                raise TypeError(
                    f"params[{index}] must be an {kind.__name__}, got {type(item).__name__}"
                )
        return list(params)

    def _check_objects(self, objects, n: int) -> list[ObjectParams] | None:
        if objects is None:
            return None
        if isinstance(objects, (str, ObjectParams)) or not isinstance(objects, Sequence):
            raise TypeError(
                f"objects must be a sequence with one object per simulation, got {objects!r}"
            )
        if len(objects) != n:
            raise ValueError(
                f"objects must give one object per entry of params ({n}), got {len(objects)}"
            )
        if self._spring < 0:
            raise ValueError(
                f"objects: the evaluator's object {self.scene.object.name!r} is a "
                f"{self.scene.object.kind} object; per-simulation objects need a spring object"
            )
        resolved = [obj if isinstance(obj, ObjectParams) else object_params(obj)
                    for obj in objects]
        for index, obj in enumerate(resolved):
            if obj.kind != "spring":
                raise ValueError(
                    f"objects[{index}] {obj.name!r} is a {obj.kind} object; only spring "
                    "objects can differ per simulation (make an evaluator for it)"
                )
        return resolved

    def _lanes_for(self, n: int, native: bool | None = None) -> _Lanes:
        native = self.control_code == "c" if native is None else native
        lanes = self._lanes.get((n, native))
        if lanes is None:
            lanes = _Lanes(self.model, n=n, threads=self.threads, layout=self._layout,
                           config=self.controller_config, law=self.law, cycle=self.cycle,
                           spring=self._spring, native=native)
            self._lanes[(n, native)] = lanes
        return lanes

    # --- the hot loop --------------------------------------------------------------------
    def _begin(self, lanes: _Lanes, params: list[Params]) -> Sensors | None:
        """Every simulation and the controller to the start state; the cycles started."""
        batch, controller = lanes.batch, lanes.controller
        batch.state[:] = self.start.physics
        batch.warning[...] = 0  # a reset leaves a count of 1: only a count from 0 shows it
        try:
            batch.forward()
        except ValueError as err:
            if "mjcb" not in str(err):
                raise
            raise RuntimeError(
                "batch mode cannot run while a Python MuJoCo callback is installed "
                f"({err}); leave the 'with Plant(...)' / 'with InStepEvaluator(...)' blocks "
                "first"
            ) from err
        values = np.array([p.as_tuple() for p in params])
        self.start.apply(controller, lanes.angle)
        controller.rearm()  # each simulation's object may differ from the start state's
        controller.set_params(values)
        lanes.runner.start()
        for flags in (lanes.finished, lanes.captured, lanes.errored):
            flags[:] = False
        if self.sensors.is_ideal:
            return None
        return Sensors(model=self.sensors, period=self.controller_config.control_period, n=lanes.n,
                       rng=self.rng)

    def _run(self, lanes: _Lanes, params: list[Params]) -> list[CycleResult]:
        with _screw_callbacks(self.model, batch=True):  # the screw's friction, if any, in C
            if lanes.native:  # the controller in C, inside the steps
                return native_control.run_swarm(self, lanes, params)
            return self._run_numpy(lanes, params, trace=self._trace)

    def _run_numpy(self, lanes: _Lanes, params: list[Params], *,
                   trace: Trace | None) -> list[CycleResult]:
        """The vectorised controller and cycle between batch calls, one tick per call."""
        noise = self._begin(lanes, params)
        batch = lanes.batch
        start = self.start.time
        warnings_before = _warning_counts(batch.warning)  # zero: _begin cleared them
        errors: dict[int, str] = {}
        # Locals for the loop: no attribute chains, no allocation per tick.
        step, tick, sample = batch.step, lanes.runner.tick, None if noise is None else noise.sample
        force, angle, ctrl = lanes.force, lanes.angle, lanes.ctrl
        phase, finished, errored = lanes.runner.phase, lanes.finished, lanes.errored
        counters, warnings, warned = batch.warning[..., 1], lanes.warnings, lanes.warned
        equal, count, copyto, add, greater = (np.equal, np.count_nonzero, np.copyto,
                                              np.add.reduce, np.greater)
        ratio, check, n = self._layout.ratio, self._layout.check, lanes.n
        ids, ndone, stopped = None, 0, False
        period = self.controller_config.control_period
        command, in_band, captured = lanes.runner.command, lanes.controller.in_band, lanes.captured
        for index in range(self._max_ticks):
            read = (force, angle) if sample is None else sample(force, angle)
            voltage = tick(*read)
            if trace is not None and not captured[0]:  # the first entry's cycle
                trace.append(start + index * period, read[0][0], command[0], voltage[0],
                             read[1][0], in_band[0], phase[0], math.nan, math.nan)
            equal(phase, _DONE, out=finished)
            if index % check == 0:  # the supervisor: a simulation that warned stops
                add(counters, axis=1, out=warnings)
                greater(warnings, warnings_before, out=warned)
                if warned.any():
                    errored |= warned
                    stopped = True
            if stopped:
                finished |= errored
            done = count(finished)
            if done != ndone:  # some cycles ended: freeze them, step only the others
                lanes.capture(finished & ~lanes.captured, index)
                ndone = done
                if done == n:
                    break
                ids = np.flatnonzero(~finished).astype(np.int32)
            copyto(ctrl, voltage)
            try:
                step(ids, ratio)
            except mjbatch.SimulationError as err:
                for sim in err.ids:
                    errors[int(sim)] = batch.error(int(sim))
                errored[err.ids] = True
                stopped = True
        return self._results(lanes, params, start=start, warnings_before=warnings_before,
                             errors=errors)

    def _results(self, lanes: _Lanes, params: list[Params], *, start: float,
                 warnings_before: np.ndarray, errors: dict[int, str]) -> list[CycleResult]:
        unfinished = ~lanes.captured
        if unfinished.any():  # out of ticks: measure them as they stand
            lanes.capture(unfinished, self._max_ticks)
        finite = np.all(np.isfinite(lanes.batch.state), axis=1)
        warned = _warning_counts(lanes.batch.warning) > warnings_before
        values, period = lanes.results, self.controller_config.control_period
        metrics = CycleMetrics(**{name: values[name] for name in _METRICS})
        results = []
        for i, item in enumerate(params):
            failed = cycle_failure(
                supervisor=_supervisor(finished=not unfinished[i], error=errors.get(i, "")),
                finite=bool(finite[i]), warned=bool(warned[i]),
                tripped=bool(values["tripped"][i]))
            results.append(CycleResult.from_metrics(
                metrics, params=item, failed=failed, start_time=start,
                duration=float(lanes.end_tick[i] * period), index=i))
        return results
