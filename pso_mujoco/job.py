"""The main job: tune a controller online on one object, then grip with the result.

:func:`run_job` does the simulation and returns everything the outputs need (a
:class:`JobResult`); :mod:`pso_mujoco.outputs` writes them (the summary JSON, the figure,
the trace CSV and the video). :func:`grip` (``pso_mujoco.grip``) is both from Python;
``scripts/grip.py`` is the command line around them.

``JobConfig.faults`` (:class:`~pso_mujoco.evaluate.faults.Fault`) are injected into the
learning and the final grip; stochastic faults draw from their own generator,
seeded from ``seed`` (so the PSO's draws are those of the run without faults).
Every fault event and every safe recovery goes to the log and to the summary's
``faults`` and ``recoveries``. ``JobConfig.object`` may be the path of a user's
object MJCF (:func:`pso_mujoco.model.scene.load_user_object`); outputs are then named
after the file's stem.
"""
from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from pso_mujoco.atomic import check_writable
from pso_mujoco.control import ControllerConfig, ControllerPreset
from pso_mujoco.control.cycle import GripCycle
from pso_mujoco.control.sensors import SensorModel
from pso_mujoco.control.types import NOMINAL_OPTIMUM, CycleResult, ImpedanceParams, Params, Trace
from pso_mujoco.control.userlaw import batch_refusal, has_vector_form, resolve_controller
from pso_mujoco.evaluate.factory import open_evaluator
from pso_mujoco.evaluate.faults import Fault, FaultInjector, check_faults, objects_seen
from pso_mujoco.evaluate.metrics import settle_time, speed_limited_floor
from pso_mujoco.evaluate.native_control import CONTROL_CODES
from pso_mujoco.evaluate.protocol import MODES, Evaluator
from pso_mujoco.model.params import (
    MOTOR_BACKENDS,
    MOTOR_CODES,
    OBJECTS,
    ObjectParams,
    _unknown_name_message,
    check_swap,
    object_params,
)
from pso_mujoco.model.plant import Plant
from pso_mujoco.model.plantfile import PlantSpec, plant_spec
from pso_mujoco.model.scene import _looks_like_path, resolve_object
from pso_mujoco.outputs import summary, write_outputs
from pso_mujoco.tune.pso import PSOConfig
from pso_mujoco.tune.tuner import Change, IterationReport, OnlineTuner, TunerConfig
from pso_mujoco.tune.tuners import MIN_POPULATION, TUNERS

__all__ = [
    "CompareResult",
    "FinalGrip",
    "GripResult",
    "JobConfig",
    "JobResult",
    "grip",
    "run_compare",
    "run_job",
    "run_rig_job",
]


#: The fixed (non-adaptive) controller's default.
DEFAULT_FIXED = NOMINAL_OPTIMUM


@dataclass(frozen=True)
class JobConfig:
    # A built-in object's name, a user object MJCF's path, or its ObjectParams (resolved
    # once, in __post_init__: resolved_object is what every layer below gets).
    object: str | ObjectParams = "soft"
    force: float | None = None  # N, the force command (None: the plant's [rig], 10 N)
    iterations: int = 12  # PSO iterations (the paper found its optimum at the 12th)
    particles: int = 24  # the paper's swarm
    seed: int = 0
    # A preset name of control.CONTROLLERS: hybrid (paper), impedance (no bang-bang), fixed
    # (no tuning), pi, time-optimal (given, not tuned); or a user's law (a ControlLaw, e.g.
    # a pso_mujoco.Law, or "FILE.py:Class" / "module:Class"), tuned, with bang-bang.
    controller: str | object = "hybrid"
    fixed: ImpedanceParams = DEFAULT_FIXED  # (m, b, k) of the fixed controller
    change_to: str | None = None  # spring object swapped in before iteration change_at
    change_at: int | None = None  # 1..iterations: iterations are numbered from 1
    adapt: bool = True  # False: tuning stops at the change, the best so far kept (compare)
    motor: str = "callback"
    motor_code: str = "auto"  # the callback motor in C where it builds, or "c", or "python"
    control_code: str = "auto"  # the controller in C where it covers the run, "c", "python"
    log_space: bool = PSOConfig.log_space  # PSO in log10(m, b, k) (the one default)
    tuner: str = "pso"  # which tuner (pso_mujoco.tune.tuners.TUNERS), on the same budget
    sensors: SensorModel = SensorModel()
    final_hold: float = 2.0  # s of hold in the final grip
    faults: tuple[Fault, ...] = ()  # injected into learning and the final grip
    mode: str = "online"  # online (one running plant) or batch (mujoco.batch, native motor)
    threads: int = 1  # batch mode: threads of the batch
    # The plant: a PlantSpec (None: the paper's plant, today's default; a file's path is
    # read at the boundary: pso_mujoco.grip, grip.py --plant, load_plant). Its motor, drive
    # and step build every plant, its servo gains and supply the controller, its [sensors]
    # (if any) the sensors, its objects are named like built-ins.
    plant: PlantSpec | None = None
    # Resolved once, here: the objects, plant and sensors as every layer below gets them.
    resolved_object: ObjectParams = field(init=False, repr=False, compare=False)
    resolved_change: ObjectParams | None = field(init=False, repr=False, compare=False)
    resolved_plant: PlantSpec = field(init=False, repr=False, compare=False)
    resolved_sensors: SensorModel = field(init=False, repr=False, compare=False)
    resolved_controller: ControllerPreset = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        # Resolved first (the plant, the object, the controller), then checked in this
        # order: the first bad argument is the one the error names.
        spec, obj, preset = self._resolve()
        self._check_choices(preset)
        self._check_modes(spec, preset)
        self._check_force(spec)
        for name in ("iterations", "particles"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        self._check_change(spec, obj, preset)
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")

    def _resolve(self) -> tuple[PlantSpec, ObjectParams, ControllerPreset]:
        """The plant, the object, faults, sensors and the controller, as every layer below
        gets them (the resolved_* fields)."""
        spec = _resolve_plant(self.plant)
        object.__setattr__(self, "resolved_plant", spec)
        if self.force is None:
            object.__setattr__(self, "force", spec.rig.force_command)
        obj = _named_object("object", self.object, spec)
        object.__setattr__(self, "resolved_object", obj)
        object.__setattr__(self, "resolved_change", None)
        object.__setattr__(self, "faults", tuple(self.faults))
        try:
            check_faults(self.faults, object=obj, supply_voltage=spec.drive.supply_voltage)
        except ValueError as error:
            raise ValueError(f"faults: {error}") from None
        sensors = self.sensors
        if spec.sensors:
            sensors = SensorModel(**spec.sensor_settings())
            if not self.sensors.is_ideal and self.sensors != sensors:
                raise ValueError(f"sensors: the plant file {spec.source or '(PlantSpec)'} sets "
                                 "[sensors]; give sensors there or here, not both")
        object.__setattr__(self, "resolved_sensors", sensors)
        try:  # the servo gains follow the motor: an error now, not after the tuning
            ControllerConfig.for_spec(spec)
        except ValueError as error:
            where = f"plant file {spec.source}" if spec.source else "PlantSpec"
            raise ValueError(f"{where}: {error}") from None
        preset = resolve_controller(self.controller)  # a file or module law: loaded once, here
        if preset.for_motor is not None:  # its law on this plant's motor (time-optimal)
            preset = dataclasses.replace(preset, law=preset.law_for(spec.motor), for_motor=None)
        object.__setattr__(self, "resolved_controller", preset)
        return spec, obj, preset

    def _check_choices(self, preset: ControllerPreset) -> None:
        """The names (tuner, codes, motor, mode) and threads."""
        if self.tuner not in TUNERS:
            raise ValueError(_unknown_name_message("tuner", self.tuner, TUNERS))
        need = MIN_POPULATION.get(self.tuner, 1)
        if preset.tuned and isinstance(self.particles, int) and self.particles < need:
            raise ValueError(f"particles: the {self.tuner} tuner needs particles >= {need}, "
                             f"got {self.particles}")
        if self.motor_code not in MOTOR_CODES:
            raise ValueError(_unknown_name_message("motor_code", self.motor_code, MOTOR_CODES))
        if self.control_code not in CONTROL_CODES:
            raise ValueError(_unknown_name_message("control_code", self.control_code,
                                                   CONTROL_CODES))
        if self.motor not in MOTOR_BACKENDS:
            raise ValueError(_unknown_name_message("motor", self.motor, MOTOR_BACKENDS))
        if self.mode not in MODES:
            raise ValueError(_unknown_name_message("mode", self.mode, MODES))
        if not (isinstance(self.threads, int) and self.threads >= 1):
            raise ValueError(f"threads must be an integer >= 1, got {self.threads!r}")
        if self.mode == "online" and self.threads != 1:
            raise ValueError(f"threads: only with mode='batch', got threads={self.threads} "
                             f"with mode={self.mode!r}")

    def _check_modes(self, spec: PlantSpec, preset: ControllerPreset) -> None:
        """What the native motor and batch mode cannot run."""
        native = "motor='native'" if self.motor == "native" else (
            "mode='batch' (the native motor)" if self.mode == "batch" else None)
        if native and spec.current_limit is not None and spec.thermal is not None:
            raise ValueError(f"{native}: the plant's current limit with motor heating runs on the "
                             "callback motor only (the dcmotor's saturation clamps the torque, "
                             "not the current it heats with)")
        if self.mode == "batch" and not has_vector_form(preset.law):
            raise ValueError(batch_refusal(preset.law))
        if self.mode == "batch" and self.faults:
            raise ValueError("faults: injected in online mode only (mode='batch' runs "
                             "independent copies with no fault injection)")

    def _check_force(self, spec: PlantSpec) -> None:
        """The force command: > 0 and below the plant's force limit."""
        limit = spec.rig.force_limit
        if not (math.isfinite(self.force) and 0 < self.force < limit):
            rig = spec.rig
            where = (f"the load-cell rating {rig.load_cell_rating:.1f} N"
                     if rig.safety_factor == 1 else
                     f"the force limit {limit:.1f} N (the load-cell rating "
                     f"{rig.load_cell_rating:.1f} N over the safety factor "
                     f"{rig.safety_factor:g})")
            raise ValueError(f"force: expected a force > 0 N and below {where}, got "
                             f"{self.force!r}")

    def _check_change(self, spec: PlantSpec, obj: ObjectParams,
                      preset: ControllerPreset) -> None:
        """The mid-run change: both or neither, a tuned controller, a swappable object."""
        if (self.change_to is None) != (self.change_at is None):
            raise ValueError("change_to and change_at: give both or neither")
        if self.change_to is not None:
            if not preset.tuned:
                raise ValueError(f"change_to: the {preset.name} controller runs no tuning "
                                 "iterations to change the object in (compare the tuned "
                                 "controller with and without adaptation instead)")
            new = _named_object("change_to", self.change_to, spec, paths=False)
            check_swap(obj, new, what="change_to")
            object.__setattr__(self, "resolved_change", new)
            if not (isinstance(self.change_at, int) and 1 <= self.change_at <= self.iterations):
                raise ValueError(f"change_at: expected an iteration in 1..{self.iterations} "
                                 f"(the first is 1), got {self.change_at!r}")
        elif not self.adapt:
            raise ValueError("adapt=False (the non-adaptive run) needs a change: give "
                             "change_to and change_at")

    @property
    def controller_name(self) -> str:
        """The controller as the summary names it: a preset's name, or the user law's
        ``FILE.py:Class`` / ``module:Class``."""
        return self.resolved_controller.name

    @property
    def label(self) -> str:
        """The object as the summary names it: a built-in's name, or the user file's path."""
        if isinstance(self.object, str):
            return self.object
        obj = self.resolved_object
        return obj.path if obj.kind == "user" else obj.name

    @property
    def name(self) -> str:
        """The stem of the outputs: the object's name (a user object's file stem), and
        after a mid-run change both, ``nominal-to-soft``."""
        name = self.resolved_object.name
        return name if self.change_to is None else f"{name}-to-{self.change_to}"

    @property
    def objects_seen(self) -> tuple[ObjectParams, ...]:
        """What the load cell can meet: the object, the stiffness faults' versions of it and
        the mid-run change (the load-cell plausibility bound covers the stiffest)."""
        change = () if self.resolved_change is None else (self.resolved_change,)
        return objects_seen(self.resolved_object, self.faults) + change

    @property
    def final_object(self) -> ObjectParams:
        """The object the final grip holds: the changed one after a mid-run change."""
        return self.resolved_change or self.resolved_object


@dataclass(frozen=True)
class FinalGrip:
    """The grip with the tuned parameters, recorded for the figure and the video."""

    params: ImpedanceParams
    result: CycleResult
    t: np.ndarray  # s, per control tick
    force: np.ndarray  # N
    command: np.ndarray  # N
    in_band: np.ndarray  # bool: impedance (True) or bang-bang/position (False)
    voltage: np.ndarray  # V, the drive
    current: np.ndarray  # A, the armature current (true)
    travel: np.ndarray  # m, the jaw's closing travel (true)
    phase: np.ndarray  # int, the cycle's Phase
    frame_times: np.ndarray  # s
    frame_qpos: np.ndarray  # (frames, nq), for rendering

    @property
    def close_start(self) -> float:
        """s, the first tick of the close command (nan if it never came)."""
        on = self.command > 0
        return float(self.t[np.argmax(on)]) if on.any() else math.nan

    def metrics(self, force_command: float) -> dict[str, float]:
        hold = self.t >= self.close_start
        t, force = self.t[hold], self.force[hold]
        settle = settle_time(self.t, self.force, self.command)
        last = t >= t[-1] - 0.5
        return {
            "ise": self.result.ise,
            "settle_time_s": settle if math.isfinite(settle) else None,
            "overshoot_N": max(0.0, float(np.max(force)) - force_command),
            "steady_state_error_N": abs(float(np.mean(force[last])) - force_command),
            "peak_force_N": float(np.max(self.force)),
        }


@dataclass
class JobResult:
    config: JobConfig
    reports: list[IterationReport]
    best: ImpedanceParams
    final: FinalGrip
    learning_peak_force: float
    learning_bangbang_fraction: float
    learning_trips: int
    learning_glitches: int  # load-cell readings held over as implausible while learning
    sim_time: float
    wall_time: float
    model: object = field(repr=False)  # the compiled MjModel, for rendering
    faults: list[dict] = field(default_factory=list)  # FaultEvent.as_dict() per fault
    recoveries: list[dict] = field(default_factory=list)  # Recovery.as_dict() per recovery
    true_peak_force: float | None = None  # N, the true load cell's peak (with faults)
    motor_code: str | None = None  # the callback motor's code, "c" or "python" (None: native)
    control_code: str | None = None  # the controller's code, "c" or "python" (the learning's)
    screw_code: str | None = None  # the screw friction's code, "c" or "python" (None: none)
    # the jaw-object interface the final grip's plant ran (scene.resolve_contact; None: a rig)
    contact: str | None = None


#: Called as the job goes: ("iteration", its report) after each tuning iteration, then
#: ("final grip", None) before the final grip.
Progress = Callable[[str, IterationReport | None], None]


def run_job(config: JobConfig, *, progress: Progress | None = None,
            log: Callable[[str], None] | None = None, fps: int = 30) -> JobResult:
    """Tune (or run the fixed controller), then record a final grip."""
    log = log or (lambda _line: None)
    start = time.perf_counter()
    rng = np.random.default_rng(config.seed)
    preset = config.resolved_controller
    spec = config.resolved_plant
    controller = ControllerConfig.for_spec(spec, bang_bang=preset.bang_bang,
                                            objects=config.objects_seen)
    cycle = GripCycle(force_command=config.force)
    peaks, bangbang, glitches = [], [], []

    injector = None
    if config.faults:  # their own stream: the PSO draws as in the run without faults
        fault_rng = np.random.default_rng(np.random.SeedSequence(config.seed).spawn(1)[0])
        injector = FaultInjector(faults=config.faults, rng=fault_rng)

    def on_cycle(result: CycleResult) -> None:
        peaks.append(result.peak_force)
        bangbang.append(result.bangbang_fraction)
        glitches.append(result.glitches)
        _log_cycle(result, log)

    # A fixed controller runs no tuning: its given (m, b, k) go straight to the final grip.
    reports, best, recoveries, batch_time, codes = [], _fallback(config), [], 0.0, []
    if preset.tuned and config.mode == "batch":
        # Learning on independent copies, stepped together; the final grip on a Plant.
        with open_evaluator(mode="batch", object=config.resolved_object, spec=spec,
                            threads=config.threads, controller=controller, law=preset.law,
                            cycle=cycle, sensors=config.resolved_sensors, rng=rng,
                            control_code=config.control_code) as evaluator:
            codes.append(_log_control(evaluator, log))
            reports, best = _learn(config, evaluator, rng, on_cycle, progress, log)
            batch_time = evaluator.time
    with Plant.make(object=config.final_object if config.mode == "batch"
                    else config.resolved_object, motor=config.motor,
                    motor_code=config.motor_code, **spec.scene_options(),
                    # room for the C controller's state, unless the Python one is forced
                    **({"userdata": 0} if config.control_code == "python" else {})) as plant:
        if plant.motor_code is not None:
            log(f"motor callback in {'C' if plant.motor_code == 'c' else 'Python'}"
                + (f" ({plant.motor_code_reason})" if plant.motor_code_reason else ""))
        if preset.tuned and config.mode == "online":
            with open_evaluator(plant=plant, rng=rng, controller=controller, law=preset.law,
                                cycle=cycle, sensors=config.resolved_sensors,
                                faults=injector, control_code=config.control_code) as evaluator:
                codes.append(_log_control(evaluator, log))
                reports, best = _learn(config, evaluator, rng, on_cycle, progress, log)
                recoveries += evaluator.recoveries
        if progress:
            progress("final grip", None)
        final, final_recoveries, final_code = _final_grip(plant, best, config, controller, rng,
                                                          fps, injector)
        codes.append(final_code)
        _log_cycle(final.result, log)
        sim_time = batch_time + plant.time
        model = plant.model
        motor_code, screw_code = plant.motor_code, plant.screw_code
        contact = plant.config.contact
    recoveries = [r.as_dict() for r in recoveries + final_recoveries]
    return JobResult(
        config=config, reports=reports, best=best, final=final,
        learning_peak_force=max(peaks) if peaks else None,
        learning_bangbang_fraction=float(np.mean(bangbang)) if bangbang else None,
        learning_trips=sum(r.trips for r in reports), learning_glitches=sum(glitches),
        sim_time=sim_time,
        wall_time=time.perf_counter() - start, model=model,
        faults=injector.report() if injector is not None else [], recoveries=recoveries,
        true_peak_force=injector.peak_force if injector is not None else None,
        motor_code=motor_code, control_code=codes[0], screw_code=screw_code,
        contact=contact,
    )


def run_rig_job(config: JobConfig, *, link, progress: Progress | None = None,
                log: Callable[[str], None] | None = None) -> JobResult:
    """:func:`run_job` through a rig (a :class:`~pso_mujoco.rig.host.RigLink`): the same
    tuning and final grip, the cycles run on the rig. The rig makes its controller where
    the in-process job makes an evaluator, so the virtual rig gives the in-process job's
    results bit for bit. No video (the rig sends no poses); no faults (a rig has its own)."""
    from pso_mujoco.rig.host import RigEvaluator

    if config.faults or config.mode != "online":
        raise ValueError("a rig runs online, without injected faults (a rig has its own)")
    log = log or (lambda _line: None)
    start = time.perf_counter()
    rng = np.random.default_rng(config.seed)
    preset = config.resolved_controller
    spec = config.resolved_plant
    controller = ControllerConfig.for_plant(spec.motor, spec.drive, bang_bang=preset.bang_bang,
                                            objects=config.objects_seen)
    cycle = GripCycle(force_command=config.force)
    peaks, bangbang, glitches = [], [], []

    def on_cycle(result: CycleResult) -> None:
        peaks.append(result.peak_force)
        bangbang.append(result.bangbang_fraction)
        glitches.append(result.glitches)
        _log_cycle(result, log)

    def evaluator(hold: float, look: float) -> RigEvaluator:
        return RigEvaluator(link=link, force_command=config.force, hold_time=hold,
                            check_every=look, bang_bang=preset.bang_bang, law=preset.law,
                            force_rate_bound=controller.force_rate_bound)

    reports, best, recoveries, codes = [], config.fixed, [], []
    if preset.tuned:
        learning = evaluator(cycle.hold_time, 0.01)  # InStepEvaluator's default look
        codes.append(_log_control(learning, log))
        reports, best = _learn(config, learning, rng, on_cycle, progress, log)
        recoveries += learning.recoveries
    if progress:
        progress("final grip", None)
    final_cycle = GripCycle(force_command=config.force, hold_time=config.final_hold)
    grip = evaluator(config.final_hold, max(spec.sim.timestep, FINAL_GRIP_LOOK))
    codes.append(grip.control_code)
    trace = grip.record(Trace.capacity_for(final_cycle, controller.control_period))
    (result,) = grip.run_cycles([best])
    final = FinalGrip(params=best, result=result, t=trace.column("t"),
                      force=trace.column("force"), command=trace.column("command"),
                      in_band=trace.column("in_band").astype(bool),
                      voltage=trace.column("voltage"), current=trace.column("current"),
                      travel=trace.column("travel"), phase=trace.column("phase").astype(int),
                      frame_times=np.array([]), frame_qpos=np.zeros((0, 0)))
    _log_cycle(result, log)
    recoveries = [r.as_dict() for r in recoveries + grip.recoveries]
    return JobResult(
        config=config, reports=reports, best=best, final=final,
        learning_peak_force=max(peaks) if peaks else None,
        learning_bangbang_fraction=float(np.mean(bangbang)) if bangbang else None,
        learning_trips=sum(r.trips for r in reports), learning_glitches=sum(glitches),
        sim_time=grip.rig_time, wall_time=time.perf_counter() - start, model=None,
        faults=[], recoveries=recoveries, true_peak_force=None,
        motor_code=grip.motor_code, control_code=codes[0], screw_code=None)


def _log_control(evaluator, log: Callable[[str], None]) -> str:
    """Log which controller code an evaluator runs (and why auto fell back); return it."""
    code, reason = evaluator.control_code, evaluator.control_code_reason
    log(f"controller in {'C' if code == 'c' else 'Python'}" + (f" ({reason})" if reason else ""))
    return code


def _named_object(field: str, value, spec: PlantSpec, *, paths: bool = True) -> ObjectParams:
    """JobConfig's ``object`` (or ``change_to``) as ObjectParams: the plant file's object of
    that name, a built-in's, ObjectParams as given, or (``paths``) a user object's MJCF.
    ValueError naming ``field``, with the plant's own names among the choices."""
    if isinstance(value, str):
        own = spec.object(value)
        if own is not None:
            return own
        if value not in OBJECTS and not (paths and _looks_like_path(value)):
            raise ValueError(f"{field}: " + _unknown_name_message(
                "object", value, (*OBJECTS, *spec.object_names)))
    return resolve_object(value) if paths else object_params(value)  # "object file ...: ..."


def _resolve_plant(plant) -> PlantSpec:
    """JobConfig.plant: a PlantSpec (a file is read at the boundary, where its name is
    given: pso_mujoco.grip, grip.py --plant, pso_mujoco.load_plant), or None."""
    if plant is None:
        return PlantSpec()
    if isinstance(plant, PlantSpec):
        return plant
    raise TypeError(f"plant must be a PlantSpec or None, got {type(plant).__name__} "
                    f"{plant!r}" + (": read the file with pso_mujoco.load_plant(path)"
                                    if isinstance(plant, (str, os.PathLike)) else ""))


def _log_cycle(result: CycleResult, log: Callable[[str], None]) -> None:
    """The log lines of one cycle: its fault events, a failure and the recovery."""
    for line in result.faults:
        log(line)
    if result.glitches:
        log(f"cycle at t={result.start_time:.2f} s: {result.glitches} implausible load-cell "
            "reading(s) held over")
    if result.failed:
        recovery = f"; recovery: {result.recovery}" if result.recovery else ""
        log(f"cycle at t={result.start_time:.2f} s scored 0: {result.failed}{recovery}")


def _learn(config: JobConfig, evaluator: Evaluator, rng, on_cycle, progress, log):
    """The tuning: ``config.iterations`` PSO iterations, numbered from 1 in the log.

    With ``config.adapt`` False (the non-adaptive run of ``--compare``), tuning stops at
    the change: from then on each iteration runs one cycle with the best found before it,
    frozen. Non-adaptive means fixed gains, here as in ``--controller fixed``.
    """
    tuner_config = TunerConfig(pso=PSOConfig(particles=config.particles,
                                             iterations=config.iterations,
                                             log_space=config.log_space),
                               tuner=config.tuner)
    tuner = OnlineTuner(evaluator=evaluator, rng=rng, config=tuner_config)
    change = None if config.change_at is None else Change(
        at=config.change_at, to=config.resolved_change, adapt=config.adapt,
        fallback=_fallback(config))

    def on_change(number: int, frozen) -> None:
        if frozen is not None:
            log(f"iteration {number}: tuning stops (non-adaptive); frozen at "
                f"{_params_text(frozen)}")
        log(f"iteration {number}: object changed to {config.change_to!r}")

    def on_iteration(report: IterationReport) -> None:
        log(_report_line(report))
        if progress:
            progress("iteration", report)

    reports = tuner.run(config.iterations, change=change, on_cycle=on_cycle,
                        on_iteration=on_iteration, on_change=on_change)
    best = tuner.frozen or tuner.best
    if best is None:  # every cycle failed: grip with the fixed default, and say so
        log("no particle scored: the final grip uses the fixed default parameters")
        best = _fallback(config)
    return reports, best


def _fallback(config: JobConfig) -> Params:
    """The parameters of a run no particle scored in (and of a controller that is not
    tuned): the fixed (m, b, k) for the impedance law, a preset's given ones for another
    law, else the law's geometric box centre."""
    preset = config.resolved_controller
    space = preset.law.parameters
    if isinstance(config.fixed, space.type):
        return config.fixed
    if preset.given is not None:
        return preset.given
    return space.make([math.sqrt(lo * hi) if lo > 0 else (lo + hi) / 2
                       for lo, hi in zip(space.lower, space.upper, strict=True)])


def _params_text(params) -> str:
    return " ".join(f"{field.name}={value:.4g}" for field, value in
                    zip(dataclasses.fields(params), params.as_tuple(), strict=True))


def _report_line(r: IterationReport) -> str:
    params = "none" if r.best is None else _params_text(r.best)
    return (f"iteration {r.iteration + 1}: best ISE {r.best_cost:.5g} N²s, {params}, "
            f"bang-bang {100 * r.bangbang_fraction:.0f} %, peak {r.peak_force:.2f} N, "
            f"trips {r.trips}{', memories cleared' if r.forgot else ''}")


#: s: the final grip's supervisor (and its video frames) looks every physics step, but no
#: more often than this: on a plant file's finer step a look per step would cost more than
#: the step itself. The default 0.5 ms step looks every step, as before.
FINAL_GRIP_LOOK = 5e-4


def _final_grip(plant, params, config, controller, rng, fps,
                injector) -> tuple[FinalGrip, list]:
    cycle = GripCycle(force_command=config.force, hold_time=config.final_hold)
    with open_evaluator(plant=plant, rng=rng, controller=controller,
                        law=config.resolved_controller.law, cycle=cycle,
                        sensors=config.resolved_sensors,
                        check_every=max(plant.timestep, FINAL_GRIP_LOOK),
                        faults=injector, control_code=config.control_code) as evaluator:
        trace = evaluator.record(Trace.capacity_for(cycle, controller.control_period))
        frames_t, frames_q = [], []
        next_frame = [plant.time]

        def observe() -> None:
            if plant.time + 1e-9 >= next_frame[0]:
                frames_t.append(plant.time)
                frames_q.append(plant.data.qpos.copy())
                next_frame[0] += 1.0 / fps

        result = evaluator.run_cycle(params, observe=observe)
    final = FinalGrip(params=params, result=result, t=trace.column("t"),
                      force=trace.column("force"), command=trace.column("command"),
                      in_band=trace.column("in_band").astype(bool),
                      voltage=trace.column("voltage"), current=trace.column("current"),
                      travel=trace.column("travel"), phase=trace.column("phase").astype(int),
                      frame_times=np.array(frames_t), frame_qpos=np.array(frames_q))
    return final, evaluator.recoveries, evaluator.control_code


# --- the job from Python: pso_mujoco.grip ----------------------------------------------------
@dataclass(frozen=True)
class GripResult:
    """What :func:`grip` returns: the summary (the JSON contract, as data), the final
    grip's trace, the best parameters and the whole :class:`JobResult`."""

    summary: dict
    trace: FinalGrip  # the final grip, per control tick (t, force, command, voltage, ...)
    best: Params  # the law's point type: ImpedanceParams (m, b, k) for the presets
    job: JobResult = field(repr=False)


def grip(*, object: str | ObjectParams = "soft", controller: str | object = "hybrid",
         plant: PlantSpec | str | os.PathLike | None = None, tuner: str = "pso",
         iterations: int = 12, particles: int = 24, seed: int = 0,
         out: str | os.PathLike | None = None, video: bool = False) -> GripResult:
    """The main job (``scripts/grip.py``) from Python: tune ``controller`` online on
    ``object``, then grip with the best. Every argument is checked by :class:`JobConfig`
    (the command line's checks): a bad one raises one ValueError naming it.

    ``controller``: a preset name of ``pso_mujoco.CONTROLLERS`` ("hybrid", "impedance",
    "fixed", "pi", "time-optimal"), a law object (a :class:`pso_mujoco.Law`, or any
    ControlLaw), or "FILE.py:Class" / "module:Class".
    ``out``: a folder to write the summary, figure and trace CSV into (and the video with
    ``video=True``), each atomically; None writes nothing.
    """
    if video and out is None:
        raise ValueError("video=True needs out, the folder to write it in")
    config = JobConfig(object=object, controller=controller,
                       plant=None if plant is None else plant_spec(plant), tuner=tuner,
                       iterations=iterations, particles=particles, seed=seed)
    if out is not None:
        check_writable(os.fspath(out), "out")  # before the run, as grip.py's --out
    result = run_job(config)
    if out is None:
        data = summary(result, video=None, figure=None)
    else:
        data = write_outputs(result, out_dir=os.fspath(out), video=video)
    return GripResult(summary=data, trace=result.final, best=result.best, job=result)


# --- the paper's headline result: adaptive against non-adaptive through a change ------------
@dataclass
class CompareResult:
    """The same change, the same seed: the adaptive run and the non-adaptive one."""

    adaptive: JobResult
    frozen: JobResult  # tuning stopped at the change: the best so far kept (fixed gains)
    floor: float  # N²·s, the speed-limited least hold ISE on the changed object

    @property
    def name(self) -> str:
        return f"{self.adaptive.config.name}-compare"


def run_compare(config: JobConfig, *, progress: Progress | None = None,
                log: Callable[[str], None] | None = None, fps: int = 30) -> CompareResult:
    """Run ``config`` (which must have a change) adaptive and non-adaptive."""
    if config.change_to is None or not config.adapt:
        raise ValueError("run_compare: the config needs a change (change_to, change_at) and "
                         "adapt=True; the non-adaptive run is made from it")
    log = log or (lambda _line: None)
    log("adaptive run")
    adaptive = run_job(config, progress=progress, log=log, fps=fps)
    log("non-adaptive run: tuning stops at the change")
    frozen = run_job(dataclasses.replace(config, adapt=False), progress=progress, log=log,
                     fps=fps)
    changed = config.final_object
    floor = speed_limited_floor(stiffness=changed.stiffness,
                                band=config.resolved_plant.rig.force_band,
                                jaw_speed=config.resolved_plant.drive.jaw_speed(
                                    config.resolved_plant.motor))
    return CompareResult(adaptive=adaptive, frozen=frozen, floor=floor)
