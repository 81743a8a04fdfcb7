"""The main job: tune the hybrid controller online on one object, then grip with the result.

:func:`run_job` does the simulation and returns everything the outputs need;
:func:`write_outputs` writes the summary JSON, the figure and the video, each
atomically (temp file, then rename), the summary and figure before the video
so that a rendering failure loses nothing already computed. ``scripts/grip.py``
is the command line around them.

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
import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from pso_mujoco.atomic import atomic_output, check_writable
from pso_mujoco.control import ControllerConfig, ControllerPreset
from pso_mujoco.control.cycle import GripCycle, Phase
from pso_mujoco.control.sensors import SensorModel
from pso_mujoco.control.types import NOMINAL_OPTIMUM, CycleResult, ImpedanceParams, Params, Trace
from pso_mujoco.control.userlaw import batch_refusal, has_vector_form, job_controller
from pso_mujoco.evaluate.faults import Fault, FaultInjector, check_faults, objects_seen
from pso_mujoco.evaluate.native_control import CONTROL_CODES
from pso_mujoco.evaluate.online import InStepEvaluator
from pso_mujoco.evaluate.protocol import MODES, Evaluator
from pso_mujoco.model.params import (
    IDEAL_SCREW,
    MOTOR_BACKENDS,
    MOTOR_CODES,
    ObjectParams,
    _unknown_name_message,
    check_swap,
    object_params,
)
from pso_mujoco.model.plant import Plant
from pso_mujoco.model.plantfile import PlantSpec, load_plant
from pso_mujoco.model.scene import resolve_object
from pso_mujoco.provenance import versions
from pso_mujoco.studies.measure import settle_time, speed_limited_floor
from pso_mujoco.tune.pso import PSOConfig
from pso_mujoco.tune.tuner import IterationReport, OnlineTuner, TunerConfig
from pso_mujoco.tune.tuners import TUNERS

__all__ = ["CompareResult", "FinalGrip", "GripResult", "JobConfig", "JobResult", "grip",
           "run_compare", "run_job", "run_rig_job",
           "write_compare_outputs", "write_outputs"]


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
    # A preset name: hybrid (paper), impedance (no bang-bang), fixed (no tuning); or a
    # user's law (a ControlLaw, e.g. a pso_mujoco.Law, or "FILE.py:Class" / "module:Class"),
    # tuned, with the bang-bang envelope.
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
    # The plant: a plant file's path or a PlantSpec (None: the paper's plant, today's
    # default). Its motor, drive and step build every plant, its servo gains and supply the
    # controller, its [sensors] (if any) the sensors, its objects are named like built-ins.
    plant: PlantSpec | str | os.PathLike | None = None
    # Resolved once, here: the objects, plant and sensors as every layer below gets them.
    resolved_object: ObjectParams = field(init=False, repr=False, compare=False)
    resolved_change: ObjectParams | None = field(init=False, repr=False, compare=False)
    resolved_plant: PlantSpec = field(init=False, repr=False, compare=False)
    resolved_sensors: SensorModel = field(init=False, repr=False, compare=False)
    resolved_controller: ControllerPreset = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        spec = _resolve_plant(self.plant)
        object.__setattr__(self, "resolved_plant", spec)
        if self.force is None:
            object.__setattr__(self, "force", spec.rig.force_command)
        own = spec.object(self.object) if isinstance(self.object, str) else None
        obj = own or resolve_object(self.object)  # a name, or a user object's MJCF path
        object.__setattr__(self, "resolved_object", obj)
        object.__setattr__(self, "resolved_change", None)
        object.__setattr__(self, "faults", tuple(self.faults))
        check_faults(self.faults, object=obj, supply_voltage=spec.drive.supply_voltage)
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
        preset = job_controller(self.controller)  # a file or module law is loaded once, here
        object.__setattr__(self, "resolved_controller", preset)
        if self.tuner not in TUNERS:
            raise ValueError(_unknown_name_message("tuner", self.tuner, TUNERS))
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
            raise ValueError(f"threads only applies to mode='batch', got threads={self.threads}")
        native = "motor='native'" if self.motor == "native" else (
            "mode='batch' (the native motor)" if self.mode == "batch" else None)
        if native and spec.current_limit is not None and spec.thermal is not None:
            raise ValueError(f"{native}: the plant's current limit with motor heating runs on the "
                             "callback motor only (the dcmotor's saturation clamps the torque, "
                             "not the current it heats with)")
        if self.mode == "batch" and not has_vector_form(preset.law):
            raise ValueError(batch_refusal(preset.law))
        if self.mode == "batch" and self.faults:
            raise ValueError("faults are injected online only: mode='batch' runs independent "
                             "copies with no fault injection")
        limit = spec.rig.force_limit
        if not (math.isfinite(self.force) and 0 < self.force < limit):
            raise ValueError(f"force must be > 0 and below the force limit (the load-cell "
                             f"rating over its safety factor) {limit:.1f} N, got "
                             f"{self.force!r}")
        for name in ("iterations", "particles"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if (self.change_to is None) != (self.change_at is None):
            raise ValueError("change_to and change_at go together: give both or neither")
        if self.change_to is not None:
            if not preset.tuned:
                raise ValueError(f"change_to: the {preset.name} controller runs no tuning "
                                 "iterations to change the object in (compare the tuned "
                                 "controller with and without adaptation instead)")
            new = spec.object(self.change_to) or object_params(self.change_to)
            check_swap(obj, new, what="change_to")
            object.__setattr__(self, "resolved_change", new)
            if not (isinstance(self.change_at, int) and 1 <= self.change_at <= self.iterations):
                raise ValueError(f"change_at must be an iteration in 1..{self.iterations}, "
                                 f"got {self.change_at!r}")
        elif not self.adapt:
            raise ValueError("adapt=False (the non-adaptive run) needs a change: give "
                             "change_to and change_at")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")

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
        from pso_mujoco.evaluate.batch import BatchEvaluator

        with BatchEvaluator(object=config.resolved_object, threads=config.threads,
                            controller=controller, law=preset.law, cycle=cycle,
                            sensors=config.resolved_sensors, rng=rng,
                            plant=spec, control_code=config.control_code) as evaluator:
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
            with InStepEvaluator(plant=plant, rng=rng, controller=controller, law=preset.law,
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


def _resolve_plant(plant) -> PlantSpec:
    """JobConfig.plant as a PlantSpec: a plant file is read (and validated) here."""
    if plant is None:
        return PlantSpec()
    if isinstance(plant, PlantSpec):
        return plant
    if isinstance(plant, (str, os.PathLike)):
        return load_plant(plant)
    raise TypeError(f"plant must be a plant file's path, a PlantSpec or None, got "
                    f"{type(plant).__name__}")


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
    reports, frozen = [], None
    for index in range(config.iterations):
        number = index + 1
        if config.change_at == number:
            if not config.adapt:
                frozen = tuner.best or _fallback(config)
                log(f"iteration {number}: tuning stops (non-adaptive); frozen at "
                    f"{_params_text(frozen)}")
            evaluator.set_object(config.resolved_change)
            log(f"iteration {number}: object changed to {config.change_to!r}")
        if frozen is None:
            report = tuner.step_iteration(on_cycle=on_cycle)
        else:
            report = _frozen_iteration(index, evaluator, frozen, on_cycle)
        reports.append(report)
        log(_report_line(report))
        if progress:
            progress("iteration", report)
    best = frozen or tuner.best
    if best is None:  # every cycle failed: grip with the fixed default, and say so
        log("no particle scored: the final grip uses the fixed default parameters")
        best = _fallback(config)
    return reports, best


def _frozen_iteration(index, evaluator, params, on_cycle) -> IterationReport:
    """One cycle with the frozen (m, b, k): the non-adaptive controller after a change."""
    (result,) = evaluator.run_cycles([params])
    on_cycle(result)
    cost = result.cost
    return IterationReport(
        iteration=index, inertia=math.nan, best_cost=cost,
        best_fitness=1.0 / cost if cost > 0 else math.inf, best=params,
        bangbang_fraction=result.bangbang_fraction, peak_force=result.peak_force,
        trips=int(result.tripped), failures=int(bool(result.failed)), forgot=False,
        reevaluated_cost=None, costs=np.array([cost]), sim_time=evaluator.time)


def _fallback(config: JobConfig) -> Params:
    """The parameters of a run no particle scored in (and of the fixed controller): the
    fixed (m, b, k) for the impedance law, a user's law's geometric box centre."""
    space = config.resolved_controller.law.parameters
    if isinstance(config.fixed, space.type):
        return config.fixed
    return space.make([math.sqrt(lo * hi) if lo > 0 else (lo + hi) / 2
                       for lo, hi in zip(space.lower, space.upper, strict=True)])


def best_dict(params: Params, space) -> dict[str, float]:
    """A law's parameters by name: {m, b, k} for the impedance law."""
    return dict(zip(space.names, params.as_tuple(), strict=True))


def _units(params: Params, config: JobConfig) -> list[tuple[str, float, str]]:
    """(name, value, unit) of each of the law's parameters."""
    space = config.resolved_controller.law.parameters
    return list(zip(space.names, params.as_tuple(), space.units, strict=True))


def _params_panel(params: Params, config: JobConfig) -> str:
    """The video panel's parameter lines: two a line ("m 0.01 kg   b 15.4 N·s/m")."""
    items = [f"{name} {value:.3g} {unit}" for name, value, unit in _units(params, config)]
    return "\n".join("   ".join(items[i:i + 2]) for i in range(0, len(items), 2))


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
    with InStepEvaluator(plant=plant, rng=rng, controller=controller,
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


# --- outputs ---------------------------------------------------------------------------------
def summary(result: JobResult, *, video: str | None, figure: str | None,
            trace: str | None = None) -> dict:
    """The summary JSON contract (README, "grip.py"). Iterations are numbered from 1."""
    config = result.config
    obj = config.resolved_object
    best_ise = [r.best_cost for r in result.reports]
    finite = [i for i, value in enumerate(best_ise) if math.isfinite(value)]
    best_iteration = None
    if finite:
        final_best = best_ise[finite[-1]]
        best_iteration = next(i for i in finite if best_ise[i] == final_best) + 1
    return {
        "object": config.label,
        "stiffness_N_per_m": _finite_or_none(obj.stiffness),
        "force_command_N": config.force,
        "controller": config.controller_name,
        "motor": config.motor,
        "motor_code": result.motor_code,
        "control_code": result.control_code,
        "seed": config.seed,
        "particles": config.particles if result.reports else 0,
        "iterations": len(result.reports),  # 0: a fixed controller runs no tuning
        "change": (None if config.change_to is None else
                   {"to": config.change_to, "at_iteration": config.change_at,
                    "stiffness_N_per_m": _finite_or_none(config.resolved_change.stiffness),
                    "adaptive": config.adapt}),
        "best": best_dict(result.best, config.resolved_controller.law.parameters),
        "best_iteration": best_iteration,
        "best_ise_per_iteration": [_finite_or_none(v) for v in best_ise],
        "final": {"object": config.final_object.name,
                  "stiffness_N_per_m": _finite_or_none(config.final_object.stiffness),
                  **result.final.metrics(config.force),
                  "load_cell_glitches": result.final.result.glitches},
        "learning": {"peak_force_N": result.learning_peak_force,
                     "bangbang_fraction": result.learning_bangbang_fraction,
                     "force_limit_trips": result.learning_trips,
                     "load_cell_glitches": result.learning_glitches},
        "sim_time_s": result.sim_time,
        "wall_time_s": result.wall_time,
        "realtime_factor": result.sim_time / result.wall_time,
        "video": video,
        "figure": figure,
        "trace": trace,
        "faults": result.faults,
        "recoveries": result.recoveries,
        "true_peak_force_N": result.true_peak_force,
        "versions": versions(),
        **({} if config.plant is None
           else {"plant": _plant_summary(config.resolved_plant, result.screw_code)}),
    }


def _plant_summary(spec: PlantSpec, screw_code: str | None) -> dict:
    """The summary's ``plant`` (only with a plant): its file, step, servo gains and the
    hardware realism it turns on (null where off; ``screw_code``: which code ran the
    screw's friction, where it has any)."""
    servo = ControllerConfig.for_spec(spec)
    screw = None
    if spec.screw != IDEAL_SCREW:
        screw = {"coulomb_friction_N": spec.screw.coulomb_friction,
                 "viscous_friction_N_s_per_m": spec.screw.viscous_friction,
                 "forward_efficiency": spec.screw.forward_efficiency,
                 "back_efficiency": spec.screw.back_efficiency,
                 "self_locking": spec.screw.self_locking, "backlash_m": spec.screw.backlash,
                 "code": screw_code}
    thermal = None if spec.thermal is None else {
        "thermal_resistance_K_per_W": spec.thermal.thermal_resistance,
        "thermal_capacitance_J_per_K": spec.thermal.thermal_capacitance,
        "temperature_coefficient_per_K": spec.thermal.temperature_coefficient,
        "ambient_temperature_C": spec.thermal.ambient_temperature}
    return {"file": spec.source or None, "timestep_s": spec.sim.timestep,
            "servo_kp_V_per_rad": servo.kp, "servo_kd_V_s_per_rad": servo.kd,
            "current_limit_A": None if spec.current_limit is None
            else spec.current_limit.current,
            "thermal": thermal, "screw": screw}


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def write_json_atomic(path: str, data: dict) -> None:
    with atomic_output(path) as tmp, open(tmp, "w") as handle:
        json.dump(data, handle, indent=2)
        handle.write("\n")


#: What the CSV and the video panel call each tick (README, "grip.py").
PHASE_LABELS = ("opening", "closing", "holding")


def phase_labels(final: FinalGrip) -> list[str]:
    """One label per tick: opening (the servo opens the jaw), closing (bang-bang until the
    band), then in the hold "impedance" (the law in the band) or "bang-bang" (outside it)."""
    labels = []
    for phase, in_band in zip(final.phase, final.in_band, strict=True):
        if phase == Phase.OPENING:
            labels.append("opening")
        elif phase == Phase.CLOSING:
            labels.append("closing")
        else:
            labels.append("impedance" if in_band else "bang-bang")
    return labels


def write_trace_csv(path: str, result: JobResult) -> None:
    """The final grip, one row per control tick, to replot (README, "grip.py")."""
    final = result.final
    columns = (("time_s", final.t), ("force_N", final.force), ("command_N", final.command),
               ("voltage_V", final.voltage), ("current_A", final.current),
               ("travel_m", final.travel))
    labels = phase_labels(final)
    with atomic_output(path) as tmp, open(tmp, "w") as handle:
        handle.write(",".join([name for name, _ in columns] + ["phase"]) + "\n")
        for i, label in enumerate(labels):
            handle.write(",".join([repr(float(values[i])) for _, values in columns] + [label])
                         + "\n")


def _plain_ticks(axes) -> None:
    """Tick labels as plain numbers (0.5, not 5×10⁻¹; no offsets), linear or log axes."""
    from matplotlib.ticker import FuncFormatter

    plain = FuncFormatter(lambda value, _: f"{value:g}")
    for axis in (axes.xaxis, axes.yaxis):
        if axis.get_scale() == "log":
            axis.set_major_formatter(plain)
            axis.set_minor_formatter(plain)
        else:
            formatter = axis.get_major_formatter()
            if hasattr(formatter, "set_useOffset"):
                formatter.set_useOffset(False)
                formatter.set_scientific(False)


def _draw_grip(axes, final: FinalGrip, *, color: str, label: str, shade: bool,
               style: str = "-", zorder: float = 2.0) -> None:
    """Force and command from the close command on (t = 0), bang-bang shaded."""
    from pso_mujoco.render import _shade_bangbang

    keep = final.t >= final.close_start
    t = final.t[keep] - final.close_start
    if shade:
        _shade_bangbang(axes, t, final.in_band[keep])
        axes.axvspan(0, 0, color="tab:orange", alpha=0.15, label="bang-bang")
        axes.plot(t, final.command[keep], "--", color="0.3", lw=1, label="command")
    axes.plot(t, final.force[keep], style, color=color, lw=1.4, label=label, zorder=zorder)
    axes.set(xlabel="time from the close command (s)", ylabel="force (N)")
    _plain_ticks(axes)


def _object_text(obj: ObjectParams) -> str:
    if obj.kind == "sls":  # viscoelastic: instantaneous -> long-term stiffness
        return (f"{obj.name} ({obj.instantaneous_stiffness:g} → {obj.stiffness:g} N/m, "
                f"τ {obj.relaxation_time:g} s)")
    return obj.name if math.isnan(obj.stiffness) else f"{obj.name} ({obj.stiffness:g} N/m)"


def write_figure(path: str, result: JobResult) -> None:
    """The final grip (from the close command on, bang-bang shaded) and the learning."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    final, config = result.final, result.config
    figure = Figure(figsize=(10, 4), dpi=110)
    left, right = figure.subplots(1, 2, gridspec_kw={"width_ratios": [1.6, 1]})
    _draw_grip(left, final, color="tab:red", label="load cell", shade=True)
    b = final.params
    where = _object_text(config.final_object)
    if config.change_to is not None:
        where += f", after {config.resolved_object.name} → {config.change_to}"
    values = ", ".join(f"{name}={value:.3g} {unit}" for name, value, unit in _units(b, config))
    left.set_title(f"final grip on {where}\n{values}", fontsize=9)
    left.legend(loc="lower right", fontsize=8)
    best = [r.best_cost for r in result.reports]
    if best:
        iterations = np.arange(1, len(best) + 1)
        right.semilogy(iterations, best, "o-", color="tab:blue")
        right.set_xticks(iterations if len(best) <= 15 else iterations[::2])
        if config.change_at is not None:
            right.axvline(config.change_at - 0.5, color="0.5", ls=":",
                          label=f"→ {config.change_to} before iteration {config.change_at}")
            right.legend(fontsize=8)
        right.set(xlabel="PSO iteration", ylabel="best ISE (N²·s)",
                  title=f"{config.controller_name} learning, {config.particles} particles")
        right.grid(True, which="both", alpha=0.3)
        _plain_ticks(right)
    else:
        right.axis("off")
        right.text(0.5, 0.5, f"{config.controller_name}: no tuning\n(m, b, k) given", ha="center",
                   va="center", fontsize=11)
    figure.tight_layout()
    with atomic_output(path) as tmp:
        figure.savefig(tmp, format="png")


def render_final_grip(result: JobResult, *, width: int, height: int,
                      camera: str = "overview") -> list[np.ndarray]:
    """Frames (height × width) of the final grip: the scene, and a live force panel in
    the right third; the screw turns."""
    import mujoco

    from pso_mujoco.model.plant import NAMES, screw_quaternion
    from pso_mujoco.render import ForcePanel, offscreen_renderer

    model, final = result.model, result.final
    data = mujoco.MjData(model)
    screw = int(model.body_mocapid[model.body(NAMES.screw).id])
    gear = float(model.actuator_gear[model.actuator(NAMES.motor).id, 0])
    carriage = int(model.joint(NAMES.carriage).qposadr[0])
    panel_width = width // 3
    t0 = final.t[0]
    title = _object_text(result.config.final_object)
    panel = ForcePanel(width=panel_width, height=height, t=final.t - t0, force=final.force,
                       command=final.command, in_band=final.in_band | (final.command <= 0),
                       title=title, phase=phase_labels(final),
                       params=_params_panel(final.params, result.config))
    frames = []
    with offscreen_renderer(model, width=width - panel_width, height=height) as renderer:
        for time_s, qpos in zip(final.frame_times, final.frame_qpos, strict=True):
            data.qpos[:] = qpos
            data.mocap_quat[screw] = screw_quaternion(gear * qpos[carriage])
            mujoco.mj_fwdPosition(model, data)  # poses, tendons, flex: all a frame needs
            renderer.update_scene(data, camera=camera)
            scene = renderer.render()
            frames.append(np.concatenate([scene, panel.draw(time_s - t0)], axis=1))
    return frames


def write_outputs(result: JobResult, *, out_dir: str, summary_path: str | None = None,
                  video: bool = True, width: int = 640, height: int = 360, fps: int = 30,
                  camera: str = "overview") -> dict:
    """Figure, trace and summary first, then the video (and the summary again with its
    path). Creates ``out_dir``.

    Returns the summary. A rendering error propagates, after the summary and the
    figure are on disk.
    """
    from pso_mujoco.render import write_video

    os.makedirs(out_dir, exist_ok=True)
    name = result.config.name
    figure = os.path.join(out_dir, f"{name}.png")
    trace = os.path.join(out_dir, f"{name}.csv")
    summary_path = summary_path or os.path.join(out_dir, f"{name}.json")
    write_figure(figure, result)
    write_trace_csv(trace, result)
    data = summary(result, video=None, figure=figure, trace=trace)
    write_json_atomic(summary_path, data)
    if video:
        path = os.path.join(out_dir, f"{name}.mp4")
        frames = render_final_grip(result, width=width, height=height, camera=camera)
        write_video(path, frames, fps=fps)
        data["video"] = path
        write_json_atomic(summary_path, data)
    return data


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

    ``controller``: a preset name ("hybrid", "impedance", "fixed"), a law object (a
    :class:`pso_mujoco.Law`, or any ControlLaw), or "FILE.py:Class" / "module:Class".
    ``out``: a folder to write the summary, figure and trace CSV into (and the video with
    ``video=True``), each atomically; None writes nothing.
    """
    if video and out is None:
        raise ValueError("video=True needs out, the folder to write it in")
    config = JobConfig(object=object, controller=controller, plant=plant, tuner=tuner,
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


def write_compare_figure(path: str, result: CompareResult) -> None:
    """Both final grips after the change, and both ISEs per iteration against the floor."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    config = result.adaptive.config
    figure = Figure(figsize=(10, 4.8), dpi=110)
    left, right = figure.subplots(1, 2, gridspec_kw={"width_ratios": [1.4, 1]})
    # The frozen run first and dashed, the adaptive on top and solid: where the two coincide
    # (the speed limit on soft) both stay visible.
    _draw_grip(left, result.frozen.final, color="tab:red", label="non-adaptive (frozen)",
               shade=False, style="--", zorder=2)
    _draw_grip(left, result.adaptive.final, color="tab:blue", label="adaptive", shade=False,
               zorder=3)
    left.axhline(config.force, ls=":", color="0.3", lw=1, label="command")
    left.set_title(f"final grip on {_object_text(config.final_object)}, after "
                   f"{config.resolved_object.name} → {config.change_to}", fontsize=9)
    # Legends below the axes: they cover no data.
    left.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3, fontsize=8,
                frameon=False)
    iterations = np.arange(1, config.iterations + 1)
    for run, color, label, style, zorder in (
            (result.frozen, "tab:red", "non-adaptive: frozen best's ISE", "s--", 2),
            (result.adaptive, "tab:blue", "adaptive: best ISE", "o-", 3)):
        right.semilogy(iterations, [r.best_cost for r in run.reports], style, ms=4,
                       color=color, label=label, zorder=zorder)
    right.axhline(result.floor, color="k", lw=1, ls="-.",
                  label=f"speed-limited floor {result.floor:.3g} N²·s")
    right.axvline(config.change_at - 0.5, color="0.5", ls=":")
    right.set_xticks(iterations if len(iterations) <= 15 else iterations[::2])
    right.set(xlabel="PSO iteration", ylabel="hold ISE (N²·s)",
              title=f"→ {config.change_to} before iteration {config.change_at}")
    right.grid(True, which="both", alpha=0.3)
    _plain_ticks(right)
    right.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=1, fontsize=7,
                 frameon=False)
    figure.text(0.5, 0.005, compare_line(result), ha="center", va="bottom", fontsize=8)
    figure.tight_layout(rect=(0, 0.05, 1, 1))
    with atomic_output(path) as tmp:
        figure.savefig(tmp, format="png")


def _final_ise(run: JobResult) -> float:
    return run.final.metrics(run.config.force)["ise"]


def compare_line(result: CompareResult) -> str:
    """The headline the figure and the console both print: each final grip's ISE against the
    floor, rounded alike (the figure once quoted the tuner's remembered best, the console
    the final grip: 1.13× against 1.14×), and what a small gap means."""
    adaptive, frozen = _final_ise(result.adaptive), _final_ise(result.frozen)
    line = (f"final grip: adaptive {adaptive:.4g} N²·s ({adaptive / result.floor:.2f}× the "
            f"floor), non-adaptive {frozen:.4g} N²·s ({frozen / result.floor:.2f}×)")
    if math.isfinite(adaptive) and math.isfinite(frozen) and adaptive > 0.9 * frozen:
        line += ": little gap, the jaw's top speed bounds how fast the force can build"
    return line


def compare_summary(result: CompareResult, *, figure: str, video: str | None) -> dict:
    runs = {}
    for key, run in (("adaptive", result.adaptive), ("non_adaptive", result.frozen)):
        data = summary(run, video=None, figure="")
        runs[key] = {name: data[name] for name in ("best", "best_ise_per_iteration", "final",
                                                   "learning")}
    return {"object": result.adaptive.config.label, "change": summary(
        result.adaptive, video=None, figure="")["change"], "seed": result.adaptive.config.seed,
        "speed_limited_floor_N2s": result.floor, **runs, "figure": figure, "video": video,
        "video_frames": None, "versions": versions()}


def write_compare_outputs(result: CompareResult, *, out_dir: str, video: bool = True,
                          width: int = 640, height: int = 360, fps: int = 30,
                          camera: str = "overview") -> dict:
    """``<name>-compare.png``, ``.json``, a side-by-side ``.mp4`` (adaptive left, both on
    one clock from the close command) and its per-frame ``-frames.csv``."""
    from pso_mujoco.compare_video import (
        ADAPTIVE_COLOUR,
        FROZEN_COLOUR,
        CompareSide,
        write_compare_video,
    )

    os.makedirs(out_dir, exist_ok=True)
    stem = os.path.join(out_dir, result.name)
    figure = f"{stem}.png"
    write_compare_figure(figure, result)
    data = compare_summary(result, figure=figure, video=None)
    write_json_atomic(f"{stem}.json", data)
    if video:
        config = result.adaptive.config
        sides = [CompareSide(label=label, colour=colour, model=run.model, final=run.final,
                             phases=phase_labels(run.final),
                             params=_params_panel(run.final.params, config).replace("\n", "   "))
                 for label, colour, run in (("adaptive", ADAPTIVE_COLOUR, result.adaptive),
                                            ("non-adaptive (frozen)", FROZEN_COLOUR,
                                             result.frozen))]
        title = (f"final grip on {_object_text(config.final_object)}, after "
                 f"{config.resolved_object.name} → {config.change_to} before iteration "
                 f"{config.change_at}; same seed, same camera")
        write_compare_video(f"{stem}.mp4", sides, frames_csv=f"{stem}-frames.csv",
                            width=width, height=height, fps=fps, camera=camera, title=title,
                            force_command=config.force, floor=result.floor)
        data["video"] = f"{stem}.mp4"
        data["video_frames"] = f"{stem}-frames.csv"
        write_json_atomic(f"{stem}.json", data)
    return data
