"""The study runner: a grid of scenario × tuner × controller × seed, each run keyed by its
full configuration, run on local processes or on Ray, resumable, with one tidy table.

**A study** (:class:`Study`) is a name and one or more :class:`Grid`: scenarios
(:data:`~pso_mujoco.studies.scenarios.SCENARIOS`), tuners
(:data:`~pso_mujoco.tune.tuners.TUNERS`), controllers
(:data:`~pso_mujoco.control.controller.CONTROLLERS`) and seeds, with the budget
(``iterations`` × ``particles`` grip cycles, plus one re-run of the best per iteration
from the second), the plant (``mujoco``, or the pure-numpy ``toy``) and the mode
(``online``: one running plant, as on hardware; ``batch``: every cycle from the same held
start, the offline objective). A controller that is not tuned runs once per scenario and
seed with tuner ``none``; a run that two grids share runs once.

**One run** (:func:`execute`) builds its plant and evaluator, tunes online with the tuner
(the scenario's change mid-run), then measures one recorded cycle with the best
parameters on the object the run ends on: final ISE, ISE / the speed-limited floor, settle
time, peak; and over the learning the peak force, trips, failures and every cycle's cost
(the learning curve, in grip cycles). Its random numbers come only from numpy Generators
spawned from ``SeedSequence(seed, spawn_key=(crc32(scenario),))`` (the plant's noise, the
faults, the tuner): the runs of one seed and scenario share the noise (paired runs), and a
run gives the same numbers in any process, on any backend.

**The key** of a run (:attr:`RunConfig.key`) is the first 16 hex digits of the SHA-256 of
the canonical JSON (sorted keys, no spaces) of its full configuration: the scenario's
every field, the tuner, the controller's definition (law, envelope, given parameters),
seed, budget, plant, mode and the record schema. Change any of them and it is another
run.

**Resumable.** Each finished run is written at once, atomically, to
``OUT/runs/KEY.json`` (:mod:`pso_mujoco.atomic`): an interrupted sweep loses nothing
finished, and a rerun reuses every run whose file is there and succeeded (it says how
many), and runs the rest, failed ones included. A run that raises is recorded as failed,
with its message, and the sweep goes on. Each sweep appends its counts, wall time and the
machine's load to ``OUT/sessions.json``.

**Backends.** ``local`` (default): ``workers`` processes started with multiprocessing's
'spawn' (MuJoCo's callbacks are process-global), or this process for one worker. ``ray``:
a new embedded Ray instance (``ray.init(address="local", num_cpus=workers,
include_dashboard=False)``, usage statistics off: never a cluster running, or recorded in
``/tmp/ray/ray_current_cluster``, on the machine), or the cluster at ``address`` (or
``RAY_ADDRESS``) only when one is given, one CPU per run. The
same grid gives the same table on every backend; only ``wall_s`` differs.

**Stopping.** An interrupt (Ctrl-C, or SIGTERM under :func:`pso_mujoco.interrupt.stoppable`)
abandons the runs in flight: the local workers (:func:`pso_mujoco.interrupt.process_pool`,
which ignore SIGINT) are terminated and joined, an embedded Ray instance is shut down, and
the interrupt propagates; every run finished before it is on disk, whole.

**Bad input** (an unknown name, an empty grid, a budget a tuner cannot run, an unwritable
results folder, Ray missing, its address unreachable or not a Ray cluster) raises
:class:`StudyError`, with a one-line message, before any run starts.

**Any study on the runner** (:class:`Definition`): a name, its runs (each a :class:`Run`:
a key, its configuration as data, its table columns and a one-line label), the module-level
function that runs one, and its outputs. :class:`Study` (grids) is one; the paper's
reproduction (:class:`pso_mujoco.studies.reproduction.ReproductionStudy`) is another. Both
run on the same backends, resume the same way and are listed in
:data:`pso_mujoco.studies.suites.SUITES`.

Imports no mujoco until a MuJoCo run is executed.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import signal
import socket
import sys
import tempfile
import time
import traceback
import zlib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from pso_mujoco.atomic import atomic_output
from pso_mujoco.control.controller import ControllerConfig, ControllerPreset
from pso_mujoco.control.types import IMPEDANCE_SPACE, NOMINAL_OPTIMUM, CycleResult
from pso_mujoco.control.userlaw import batch_refusal, has_vector_form, resolve_controller
from pso_mujoco.evaluate.metrics import best_iteration
from pso_mujoco.evaluate.protocol import MODES, PLANTS
from pso_mujoco.interrupt import Terminated, deferred, process_pool, reclaim, stopping
from pso_mujoco.model.params import _unknown_name_message
from pso_mujoco.provenance import versions
from pso_mujoco.studies.measure import measured_cycle
from pso_mujoco.studies.scenarios import (
    SCENARIOS,
    Scenario,
    plant_scenario,
    split_plant_scenario,
)
from pso_mujoco.tune.pso import PSOConfig
from pso_mujoco.tune.tuner import Change, OnlineTuner, TunerConfig
from pso_mujoco.tune.tuners import TUNERS

__all__ = ["BACKENDS", "GRID_PLANTS", "NO_TUNER", "RECORD_FIELDS", "SCHEMA", "Definition",
           "Grid", "Run", "RunConfig", "Study", "StudyError", "StudyResult", "canonical_json",
           "check_backend", "execute", "expand", "load_records", "load_sessions", "record_session",
           "run_study", "simulate", "stored_result", "sweep", "validate"]

SCHEMA = 1  # the run record's layout: part of every key
#: The fields the runner puts in a run's record around what the run function returned.
RECORD_FIELDS = ("schema", "key", "config", "label", "status", "error", "traceback", "wall_s")
#: The plants of PLANTS a grid runs on (the paper's plant runs in the reproduction).
GRID_PLANTS = ("mujoco", "toy")
BACKENDS = ("local", "ray")
NO_TUNER = "none"  # the tuner of a controller that is not tuned
_MIN_POPULATION = {"de": 4, "cma": 2}  # what make_tuner's tuners need (pso_mujoco.tune.tuners)


class StudyError(ValueError):
    """Bad input to a study, found before any run starts (a one-line message)."""


# --- the seam: what the runner runs -------------------------------------------------------
@runtime_checkable
class Run(Protocol):
    """One run of a study, as the runner sees it."""

    @property
    def key(self) -> str:
        """16 hex digits of the SHA-256 of :func:`canonical_json` of :meth:`as_dict`."""
        ...

    def as_dict(self) -> dict:
        """The full configuration as plain data (stored with the record, compared on reuse)."""
        ...

    def columns(self) -> dict:
        """The configuration as flat table columns."""
        ...

    @property
    def label(self) -> str:
        """A few words for the progress line."""
        ...


@runtime_checkable
class Definition(Protocol):
    """A study the runner can run: its runs, how one runs, what it writes."""

    name: str
    description: str

    def runs(self) -> list[Run]:
        """Every run, each once, in report order; StudyError on bad input."""
        ...

    @property
    def run_function(self) -> Callable[[Run], dict]:
        """The module-level function (it must pickle) that runs one: plain data out."""
        ...

    def write_outputs(self, result: StudyResult, *, command: str,
                      docs: Path | None) -> dict[str, Path]:
        """Write the study's outputs into ``result.out`` (and its page into ``docs``, where
        it has one and ``docs`` is given); what was written, by name."""
        ...


def run_key(config: Run) -> str:
    """The key of any run: a hash of its configuration (the one definition)."""
    return hashlib.sha256(canonical_json(config.as_dict()).encode()).hexdigest()[:16]


# --- definitions ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Grid:
    """Scenario × tuner × controller × seed at one budget, plant and mode."""

    scenarios: tuple[str, ...]
    tuners: tuple[str, ...]
    # names of CONTROLLERS, or users' laws (objects, "FILE.py:Class", "module:Class")
    controllers: tuple[str | object, ...]
    seeds: tuple[int, ...]
    iterations: int = 12  # tuner iterations (the paper's 12)
    particles: int = 24  # candidates per iteration (the paper's 24)
    plant: str = "mujoco"  # "mujoco" or "toy" (pso_mujoco.studies.toy)
    mode: str = "online"  # "online" (one running plant) or "batch" (held start, offline)
    # A plant file (pso_mujoco.model.plantfile) for the MuJoCo plant: its motor, drive, step,
    # screw, drive realism and [sensors] (None: the paper's plant). Its text is read once,
    # when the grid is expanded: a run carries it, and the key hashes it.
    plant_file: str | None = None
    log_space: bool = PSOConfig.log_space  # search log10 of the box (the one default)
    reevaluate_best: bool = True  # re-run the best each iteration (the adaptation)
    fixed_cycles: int = 3  # cycles a controller that is not tuned runs before its measured one

    def __post_init__(self) -> None:
        for name in ("scenarios", "tuners", "controllers", "seeds"):
            object.__setattr__(self, name, tuple(getattr(self, name)))

    @property
    def controller_names(self) -> tuple[str, ...]:
        """The controllers as the tables name them (a user's law: FILE.py:Class)."""
        return tuple(resolve_controller(value).name for value in self.controllers)


@dataclass(frozen=True)
class Study:
    """A named union of grids (a :class:`Definition`). ``page``: an optional function
    ``page(result, path, command=...) -> Path`` writing a docs page from the result, by
    default at ``docs`` (a path relative to the repository)."""

    name: str
    grids: tuple[Grid, ...]
    description: str = ""
    page: Callable | None = None
    docs: str | None = None  # where the page goes by default, relative to the repository

    def __post_init__(self) -> None:
        object.__setattr__(self, "grids", tuple(self.grids))

    def runs(self) -> list[RunConfig]:
        if not self.grids:
            raise StudyError(f"empty grid: study {self.name!r} has no grids")
        for index, grid in enumerate(self.grids):
            _check_grid(grid, index)
        runs = expand(self)
        if not runs:
            raise StudyError(f"empty grid: study {self.name!r} has no runs")
        return runs

    @property
    def run_function(self) -> Callable[[RunConfig], dict]:
        return execute

    def write_outputs(self, result: StudyResult, *, command: str,
                      docs: Path | None) -> dict[str, Path]:
        from pso_mujoco.studies.tables import write_outputs

        files = write_outputs(result, command=command)
        if self.page is not None and docs is not None:
            files["page"] = self.page(result, Path(docs), command=command)
        return files


@dataclass(frozen=True)
class RunConfig:
    """One run's full configuration (its key hashes every field)."""

    scenario: Scenario
    tuner: str  # a TUNERS name, or NO_TUNER for a controller that is not tuned
    controller: str | object  # a CONTROLLERS name, or a user's law (object or its spec)
    seed: int
    iterations: int
    particles: int
    plant: str = "mujoco"
    mode: str = "online"
    log_space: bool = PSOConfig.log_space
    reevaluate_best: bool = True
    fixed_cycles: int = 3
    plant_file: str = ""  # the plant file's name as given ("": the paper's plant)
    plant_text: str = ""  # its text ("": the paper's plant), what the run builds from

    @property
    def study_controller(self) -> ControllerPreset:
        return resolve_controller(self.controller)

    def as_dict(self) -> dict:
        out = asdict(self)
        if not self.plant_text:  # the paper's plant: the keys runs had before plant files
            del out["plant_file"], out["plant_text"]
        out["scenario"] = self.scenario.as_dict()
        out["controller"] = self.study_controller.as_dict()
        out["schema"] = SCHEMA
        return out

    @property
    def key(self) -> str:
        return run_key(self)

    @property
    def label(self) -> str:
        plant = f" on {self.plant_file}" if self.plant_text else ""
        return (f"{self.scenario.name} {self.tuner} {self.study_controller.name} seed "
                f"{self.seed}{plant}")

    def columns(self) -> dict:
        """The configuration as flat table columns."""
        s = self.scenario
        return {"key": self.key, "scenario": s.name, "object": s.object,
                "change_to": s.change_to or "", "sensors": "realistic" if s.realistic_sensors
                else "ideal", "faults": ";".join(s.faults), "tuner": self.tuner,
                "controller": self.study_controller.name, "seed": self.seed,
                "iterations": self.iterations, "particles": self.particles,
                "plant": self.plant, "mode": self.mode, "log_space": self.log_space,
                "reevaluate_best": self.reevaluate_best, "fixed_cycles": self.fixed_cycles,
                "plant_file": self.plant_file}


def canonical_json(value) -> str:
    """Sorted keys, no whitespace, ASCII: the same text for the same data everywhere."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=True)


# --- validation and the grid ---------------------------------------------------------------
def _check_names(kind: str, names: Iterable[str], allowed) -> None:
    for name in names:
        if name not in allowed:
            raise StudyError(_unknown_name_message(kind, name, allowed))


def _check_grid(grid: Grid, index: int) -> None:
    where = f"grid {index + 1}"
    for name, values in (("scenarios", grid.scenarios), ("controllers", grid.controllers),
                         ("seeds", grid.seeds)):
        if not values:
            raise StudyError(f"empty grid: {where} has no {name}")
    _check_names("scenario", [n for n in grid.scenarios if split_plant_scenario(n) is None],
                 SCENARIOS)
    for name in grid.scenarios:
        _grid_scenario(grid, name)  # a plant file's object: the file and the name exist
    controllers = []
    for value in grid.controllers:
        try:
            controllers.append(resolve_controller(value))
        except ValueError as error:
            raise StudyError(str(error)) from None
    if grid.mode == "batch":
        for c in controllers:
            if c.identity is not None and not has_vector_form(c.law):
                raise StudyError(batch_refusal(c.law))
    _check_names("tuner", grid.tuners, TUNERS)
    if not grid.tuners and any(c.tuned for c in controllers):
        raise StudyError(f"empty grid: {where} has tuned controllers but no tuners")
    for name in ("iterations", "particles", "fixed_cycles"):
        value = getattr(grid, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise StudyError(f"{where}: {name} must be an int >= 1, got {value!r}")
    for seed in grid.seeds:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise StudyError(f"{where}: seeds must be ints >= 0, got {seed!r}")
    if grid.plant not in PLANTS:
        raise StudyError(_unknown_name_message("plant", grid.plant, PLANTS))
    if grid.plant not in GRID_PLANTS:
        raise StudyError(f"{where}: the {grid.plant} plant runs in the paper's reproduction "
                         f"(--suite reproduction); a grid runs on {' or '.join(GRID_PLANTS)}")
    if grid.plant_file is not None:
        if grid.plant != "mujoco":
            raise StudyError(f"{where}: a plant file is for the MuJoCo plant, not the "
                             f"{grid.plant} plant")
        _plant_spec(grid.plant_file, _plant_text(grid.plant_file))  # one line if it is bad
    if grid.mode not in MODES:
        raise StudyError(_unknown_name_message("mode", grid.mode, MODES))
    for tuner, minimum in _MIN_POPULATION.items():
        if tuner in grid.tuners and grid.particles < minimum:
            raise StudyError(f"{where}: the {tuner} tuner needs particles >= {minimum}, got "
                             f"{grid.particles}")
    for name in grid.scenarios:
        s = _grid_scenario(grid, name)[0]
        if grid.plant == "toy" and (s.faults or s.realistic_sensors):
            raise StudyError(f"{where}: the toy plant has no sensor model and no faults "
                             f"(scenario {name!r})")
        if grid.mode == "batch" and s.faults:
            raise StudyError(f"{where}: faults are injected online only (scenario {name!r} "
                             f"in batch mode)")
        if grid.mode == "batch" and s.object == "sponge" and s.change_to:
            raise StudyError(f"{where}: scenario {name!r} cannot change the sponge")


def _plant_text(path: str) -> str:
    try:
        return Path(path).read_text()
    except OSError as error:
        raise StudyError(f"plant file {path}: cannot read it: {error.strerror or error}"
                         ) from None


def _plant_spec(source: str, text: str):
    """A run's PlantSpec from its plant file's text (StudyError, one line, if it is bad)."""
    from pso_mujoco.model.plantfile import PlantSpec, parse_plant

    if not text:
        return PlantSpec()
    try:
        return parse_plant(text, source=source)
    except ValueError as error:
        raise StudyError(str(error)) from None


def _grid_scenario(grid: Grid, name: str) -> tuple[Scenario, str]:
    """(the scenario, the plant file its runs use: "" for the paper's plant). A scenario
    ``FILE.toml:NAME`` is the plant file's own object on that file's plant; the grid's
    plant file, if any, must be the same file."""
    own = split_plant_scenario(name)
    if own is None:
        return SCENARIOS[name], grid.plant_file or ""
    path, obj = own
    if grid.plant_file is not None and os.path.abspath(grid.plant_file) != os.path.abspath(path):
        raise StudyError(f"scenario {name!r} is on the plant file {path}; the grid's plant "
                         f"file is {grid.plant_file}: give one")
    if grid.plant != "mujoco":
        raise StudyError(f"scenario {name!r}: a plant file's object is for the MuJoCo plant, "
                         f"not the {grid.plant} plant")
    spec = _plant_spec(path, _plant_text(path))
    try:
        return plant_scenario(path, spec, obj), path
    except ValueError as error:
        raise StudyError(str(error)) from None


def expand(study: Study) -> list[RunConfig]:
    """Every run of the study, in grid order, each once (shared runs are not repeated)."""
    runs: dict[str, RunConfig] = {}
    for grid in study.grids:
        for scenario_name in grid.scenarios:
            scenario, file = _grid_scenario(grid, scenario_name)
            text = _plant_text(file) if file else ""
            for name in grid.controllers:
                tuners = grid.tuners if resolve_controller(name).tuned else (NO_TUNER,)
                for tuner in tuners:
                    for seed in grid.seeds:
                        config = RunConfig(
                            scenario=scenario, tuner=tuner, controller=name,
                            seed=seed, iterations=grid.iterations, particles=grid.particles,
                            plant=grid.plant, mode=grid.mode, log_space=grid.log_space,
                            reevaluate_best=grid.reevaluate_best,
                            fixed_cycles=grid.fixed_cycles, plant_file=file, plant_text=text)
                        runs.setdefault(config.key, config)
    return list(runs.values())


def _check_folder(out: Path) -> None:
    try:
        (out / "runs").mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out / "runs", prefix=".probe-"):
            pass
    except OSError as error:
        raise StudyError(f"cannot write the results folder {str(out)!r}: "
                         f"{error.strerror or error}") from None


def _import_ray():
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    try:
        import ray
    except ImportError:
        raise StudyError("the ray backend needs Ray: pip install 'pso_mujoco[study]' "
                         "(or pip install 'ray>=2')") from None
    return ray


# An HTTP/2 client's connection preface and an empty SETTINGS frame (RFC 9113, 3.4): a Ray
# cluster (its GCS, or a ray:// client server) speaks gRPC, and answers with its own SETTINGS.
_HTTP2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes((0, 0, 0, 4, 0, 0, 0, 0, 0))


def _check_address(address: str, timeout: float = 3.0) -> None:
    """A Ray address (host:port or ray://host:port) answers as a gRPC server within
    ``timeout`` s: ray.init would retry an address that does not for minutes."""
    if address in ("auto", "local"):
        return
    target = address.split("://", 1)[1] if "://" in address else address
    host, _, port = target.rpartition(":")
    try:
        with socket.create_connection((host or "127.0.0.1", int(port)),
                                      timeout=timeout) as connection:
            connection.settimeout(timeout)
            connection.sendall(_HTTP2_PREFACE)
            head = connection.recv(9)  # the server's first frame header
    except (OSError, ValueError) as error:
        reason = getattr(error, "strerror", None) or str(error) or type(error).__name__
        raise StudyError(f"cannot reach the Ray cluster at {address!r}: {reason}") from None
    if len(head) < 4 or head[3] != 4:  # not an HTTP/2 SETTINGS frame
        raise StudyError(f"cannot reach the Ray cluster at {address!r}: what answers there "
                         "is not a Ray cluster (no gRPC)")


def validate(study: Definition, *, out: Path | None, backend: str = "local", workers: int = 2,
             address: str | None = None) -> list[Run]:
    """Check everything a run could trip on before it starts; the runs. Raises StudyError."""
    runs = study.runs()
    check_backend(out=out, backend=backend, workers=workers, address=address)
    return runs


def check_backend(*, out: Path | None, backend: str = "local", workers: int = 2,
                  address: str | None = None) -> None:
    """The backend, workers, Ray address and results folder; StudyError on bad ones."""
    if backend not in BACKENDS:
        raise StudyError(_unknown_name_message("backend", backend, BACKENDS))
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise StudyError(f"workers must be an int >= 1, got {workers!r}")
    if backend == "ray":
        _import_ray()
        if address:
            _check_address(address)
    elif address:
        raise StudyError("an address is for the ray backend: add --backend ray")
    if out is not None:
        _check_folder(Path(out))


# --- one run -------------------------------------------------------------------------------
def _streams(config: RunConfig) -> tuple[np.random.Generator, ...]:
    """(plant noise, faults, tuner) Generators, from the seed and the scenario only."""
    root = np.random.SeedSequence(config.seed,
                                  spawn_key=(zlib.crc32(config.scenario.name.encode()),))
    return tuple(np.random.default_rng(child) for child in root.spawn(3))


@contextlib.contextmanager
def _evaluator(config: RunConfig, noise: np.random.Generator, faults: np.random.Generator
               ) -> Iterator[tuple[object, float, object, Callable[[], float]]]:
    """(evaluator, floor N²·s, fault injector or None, the winding's temperature °C now:
    nan without motor heating) for the run's plant and mode."""
    s, c = config.scenario, config.study_controller
    if config.plant == "toy":
        from pso_mujoco.studies.toy import ToyRig

        yield (ToyRig(stiffness=s.first_object.stiffness, law=c.law, bang_bang=c.bang_bang),
               ToyRig.floor(s.final_object.stiffness), None, _no_winding)
        return
    spec = _plant_spec(config.plant_file, config.plant_text)
    controller = ControllerConfig.for_spec(spec, bang_bang=c.bang_bang)
    sensors = s.sensors
    if spec.sensors and not s.realistic_sensors:  # the plant's own, unless the scenario's
        from pso_mujoco.control.sensors import SensorModel

        sensors = SensorModel(**spec.sensor_settings())
    floor = s.floor(drive=spec.drive, motor=spec.motor, band=spec.rig.force_band)
    from pso_mujoco.control.cycle import GripCycle

    cycle = GripCycle(force_command=spec.rig.force_command)  # the [rig]'s (10 N: the paper's)
    law = c.law_for(spec.motor)  # the time-optimal reference's feed-forward: the plant's motor
    if config.mode == "batch":
        from pso_mujoco.evaluate.batch import BatchEvaluator

        warm_up = c.given if c.given is not None else (
            NOMINAL_OPTIMUM if c.law.parameters == IMPEDANCE_SPACE else None)
        with BatchEvaluator(object=s.first_object, controller=controller, law=law,
                            sensors=sensors, rng=noise, warm_up=warm_up, cycle=cycle,
                            plant=spec if config.plant_text else None) as evaluator:
            yield evaluator, floor, None, _no_winding  # batch: many plants, not one winding
        return
    from pso_mujoco.evaluate.faults import FaultInjector
    from pso_mujoco.evaluate.online import InStepEvaluator
    from pso_mujoco.model.plant import Plant

    injector = FaultInjector(faults=s.fault_list(), rng=faults) if s.faults else None
    with Plant.make(object=s.first_object, **spec.scene_options()) as plant, \
            InStepEvaluator(plant=plant, rng=noise, controller=controller, law=law,
                            sensors=sensors, faults=injector, cycle=cycle) as evaluator:
        yield evaluator, floor, injector, (
            (lambda: plant.winding_temperature) if spec.thermal is not None else _no_winding)


def _no_winding() -> float:
    return math.nan


def _number(value) -> float:
    return math.nan if value is None else float(value)


def simulate(config: RunConfig) -> dict:
    """One run: its metrics and learning costs, as plain data (no timing)."""
    s, c = config.scenario, config.study_controller
    noise, fault_rng, tuner_rng = _streams(config)
    cycles: list[CycleResult] = []
    change_cycle = None
    reports = []
    with _evaluator(config, noise, fault_rng) as (evaluator, floor, injector, winding):
        if c.tuned:
            pso = PSOConfig(particles=config.particles, iterations=config.iterations,
                            log_space=config.log_space)
            tuner = OnlineTuner(evaluator=evaluator, rng=tuner_rng,
                                config=TunerConfig(pso=pso, tuner=config.tuner,
                                                   reevaluate_best=config.reevaluate_best))
            at = s.change_iteration(config.iterations)
            changed: list[int] = []  # the cycles run before the change
            reports = tuner.run(config.iterations, on_cycle=cycles.append,
                                change=None if at is None else Change(at=at, to=s.final_object),
                                on_change=lambda _number, _frozen: changed.append(len(cycles)))
            change_cycle = changed[0] if changed else None
            best, best_ise = tuner.best, tuner.swarm.best_cost
        else:
            cycles = list(evaluator.run_cycles([c.given] * config.fixed_cycles))
            if s.change_to is not None:
                evaluator.set_object(s.final_object)
                change_cycle = len(cycles)
            best, best_ise = c.given, math.nan
        if best is None:  # no finite cost since the memories were last cleared
            final = {"ise": math.inf, "settle": math.inf, "peak": math.nan}
        else:
            final = measured_cycle(evaluator, best, keep_trace=False)
        sim_time = evaluator.time
        recoveries = len(evaluator.recoveries)
        winding_c = winding()
    curve = [r.best_cost for r in reports]
    change = s.change_iteration(config.iterations) if reports else None
    after = reports[change - 1:] if change else []
    forgot = [i + 1 for i, r in enumerate(after) if r.forgot]  # 1-based, after the change
    names = evaluator.parameters.names
    metrics = {
        "final_ise": float(final["ise"]),
        "floor": float(floor),
        "final_ise_over_floor": float(final["ise"]) / float(floor),
        "final_settle_s": float(final["settle"]),
        "final_peak_N": _number(final["peak"]),
        "best_ise": float(best_ise),
        "best_iteration": _number(best_iteration(curve)),
        "learning_peak_N": max(r.peak_force for r in cycles) if cycles else math.nan,
        "learning_max_error_N": max(r.max_abs_error for r in cycles) if cycles else math.nan,
        "true_peak_N": injector.peak_force if injector is not None else math.nan,
        "bangbang_fraction": float(np.mean([r.bangbang_fraction for r in cycles])),
        "trips": sum(r.tripped for r in cycles),
        "failures": sum(bool(r.failed) for r in cycles),
        "recoveries": recoveries,
        "forgot_at": forgot[0] if forgot else math.nan,
        "cycles": len(cycles),
        "sim_s": float(sim_time),
        "winding_C": float(winding_c),
        "best": "" if best is None else ";".join(
            f"{n}={v:.6g}" for n, v in zip(names, best.as_tuple(), strict=True)),
    }
    return {"metrics": metrics, "costs": [r.cost for r in cycles], "change_cycle": change_cycle}


def execute(config: RunConfig) -> dict:
    """The default run function: :func:`simulate`."""
    return simulate(config)


def _attempt(run: Callable[[RunConfig], dict], config: RunConfig) -> dict:
    """A run's record: what ``run`` returned, or the error it raised; always returns."""
    start = time.perf_counter()
    record = {"schema": SCHEMA, "key": config.key, "config": config.as_dict(),
              "label": config.label, "status": "ok", "error": ""}
    try:
        record.update(run(config))
    except Exception as error:  # a failing run is recorded and the sweep goes on
        record["status"] = "failed"
        record["error"] = f"{type(error).__name__}: {' '.join(str(error).split())}"
        record["traceback"] = traceback.format_exc(limit=8)
    record["wall_s"] = time.perf_counter() - start
    return record


# --- storage -------------------------------------------------------------------------------
def _path(out: Path, key: str) -> Path:
    return Path(out) / "runs" / f"{key}.json"


def save_record(out: Path, record: dict) -> None:
    path = _path(out, record["key"])
    with deferred(), atomic_output(str(path)) as tmp:  # a finished run is kept whole
        Path(tmp).write_text(json.dumps(record, sort_keys=True, indent=1) + "\n")


def load_records(out: Path, runs: list[RunConfig]) -> dict[str, dict]:
    """The stored records of ``runs`` (by key) whose configuration matches."""
    found = {}
    for config in runs:
        path = _path(out, config.key)
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if record.get("config") == json.loads(canonical_json(config.as_dict())):
            found[config.key] = record
    return found


def _now() -> str:
    import datetime

    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


def record_session(out: Path, session: dict) -> None:
    """Append one sweep's summary (date, command, backend, counts, wall_s) to
    ``OUT/sessions.json``, atomically: what a report rebuilt later quotes."""
    path = Path(out) / "sessions.json"
    sessions = load_sessions(out)
    sessions.append(session)
    with deferred(), atomic_output(str(path)) as tmp:
        Path(tmp).write_text(json.dumps(sessions, indent=1) + "\n")


def load_sessions(out: Path) -> list[dict]:
    try:
        return list(json.loads((Path(out) / "sessions.json").read_text()))
    except (OSError, ValueError):
        return []


# --- progress ------------------------------------------------------------------------------
class Progress:
    """Runs done, failed and time left for the whole grid: a bar on a terminal, else a line
    per finished run."""

    def __init__(self, *, total: int, reused: int, stream=None, enabled: bool = True) -> None:
        self.stream = stream or sys.stderr
        self.total, self.reused = total, reused
        self.done = self.failed = 0
        self.start = time.perf_counter()
        self.enabled = enabled
        self.bar = None
        if enabled and getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=reused, unit="run", file=self.stream,
                            dynamic_ncols=True, desc="study")

    def left(self) -> float:
        """s left at the rate of this session's runs (nan before the first)."""
        finished = self.done + self.failed
        remaining = self.total - self.reused - finished
        return math.nan if finished == 0 else (time.perf_counter() - self.start) \
            / finished * remaining

    def update(self, record: dict) -> None:
        if record["status"] == "ok":
            self.done += 1
        else:
            self.failed += 1
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.set_postfix_str(f"done {self.reused + self.done}, failed {self.failed}")
            self.bar.update(1)
            return
        left = self.left()
        when = "" if math.isnan(left) else f", ~{_duration(left)} left"
        mark = "ok" if record["status"] == "ok" else f"FAILED ({record['error']})"
        print(f"[{self.reused + self.done + self.failed}/{self.total}] {record['label']}: {mark} "
              f"{record['wall_s']:.1f} s (done {self.reused + self.done}, failed "
              f"{self.failed}{when})", file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 60}m{seconds % 60:02d}s" if seconds >= 60 else f"{seconds}s"


# --- backends ------------------------------------------------------------------------------
def _run_local(pending: list[RunConfig], run, workers: int,
               on_record: Callable[[dict], None]) -> None:
    if workers == 1 or len(pending) == 1:
        for config in pending:
            on_record(_attempt(run, config))
        return
    from concurrent.futures import as_completed
    from concurrent.futures.process import BrokenProcessPool

    todo, broken_once = list(pending), set()
    while todo:
        retry: list[RunConfig] = []
        # an interrupt (or any error) leaving this block stops and joins every worker
        with process_pool(min(workers, len(todo))) as pool:
            futures = {pool.submit(_attempt, run, config): config for config in todo}
            for future in as_completed(futures):
                config = futures[future]
                try:
                    record = future.result()
                except BrokenProcessPool as error:  # a worker died (not a raise in a run)
                    if stopping():  # by the signal that stops the sweep (SIGTERM to all)
                        raise KeyboardInterrupt from None
                    if config.key in broken_once:
                        record = _died(config, error)
                    else:
                        broken_once.add(config.key)
                        retry.append(config)
                        continue
                on_record(record)
        todo = retry


def _died(config: Run, error: BaseException) -> dict:
    return {"schema": SCHEMA, "key": config.key, "config": config.as_dict(),
            "label": config.label, "status": "failed",
            "error": f"worker process died: {type(error).__name__}: "
                     f"{' '.join(str(error).split())}", "wall_s": math.nan}


def _run_ray(pending: list[RunConfig], run, workers: int, address: str | None,
             on_record: Callable[[dict], None]) -> None:
    ray = _import_ray()
    started = not ray.is_initialized()  # a Ray the caller started is left running
    waiting: list = []
    try:
        if started:
            _init_ray(ray, address=address, workers=workers)
        remote = ray.remote(num_cpus=1, max_retries=0)(_attempt)
        refs = {remote.remote(run, config): config for config in pending}
        waiting = list(refs)
        while waiting:
            ready, waiting = ray.wait(waiting, num_returns=1)
            for ref in ready:
                try:
                    record = ray.get(ref)
                except Exception as error:  # the worker died, or Ray lost the task
                    if stopping():  # by the signal that stops the sweep (SIGTERM to all)
                        raise KeyboardInterrupt from None
                    record = _died(refs[ref], error)
                on_record(record)
    except BaseException:
        for ref in waiting:
            with contextlib.suppress(Exception):
                ray.cancel(ref, force=True)
        raise
    finally:
        if started:  # also after an interrupt inside ray.init: no Ray process is left
            ray.shutdown()


def _init_ray(ray, *, address: str | None, workers: int) -> None:
    """Connect to the cluster at ``address``, or start a new local instance."""
    try:
        # An interrupt is held until ray.init returns: stopped halfway, it leaves the
        # instance's agents running for a minute; started, ray.shutdown stops them all.
        with deferred():
            if address:
                ray.init(address=address, log_to_driver=False)
            else:  # a new instance: never one running, or recorded, on this machine
                # The driver's shutdown waits for its task events to reach the instance's
                # GCS (5 s by default); a Ctrl-C stops that GCS too: the wait only delays.
                ray.init(address="local", num_cpus=workers, include_dashboard=False,
                         log_to_driver=False,
                         _system_config={"task_events_shutdown_flush_timeout_ms": 300})
    except SystemExit as error:  # a SIGTERM met ray.init's own handler: sys.exit(15)
        if error.code == signal.SIGTERM:
            raise Terminated from None
        raise
    except Exception as error:
        raise StudyError(f"cannot start Ray{f' at {address!r}' if address else ''}: "
                         f"{' '.join(str(error).split())[:300]}") from None
    finally:
        reclaim()  # ray.init's SIGTERM handler exits at once, skipping the cleanup


# --- the study -----------------------------------------------------------------------------
@dataclass
class StudyResult:
    """What :func:`run_study` did: every run's record in the study's order, and the counts."""

    study: Definition
    out: Path | None
    records: list[dict]
    reused: int
    ran: int
    failed: int
    wall: float
    files: dict[str, Path] = field(default_factory=dict)


def sweep(study: Definition, runs: list[Run], *, out: Path, backend: str = "local",
          workers: int = 2, address: str | None = None,
          run: Callable[[Run], dict] | None = None, progress: bool = True, stream=None,
          command: str = "") -> StudyResult:
    """Run every run of ``runs`` (validated: :func:`validate`) not already finished in
    ``out``, on ``backend``; record the session. No outputs (:func:`run_study` writes them).
    ``run``: the run function, by default the study's."""
    stream = stream or sys.stderr
    run = run or study.run_function
    out = Path(out)
    start, load_before = time.perf_counter(), os.getloadavg()[0]
    stored = load_records(out, runs)
    done = {key: r for key, r in stored.items() if r.get("status") == "ok"}
    pending = [config for config in runs if config.key not in done]
    retried = sum(1 for config in pending if config.key in stored)
    print(f"study {study.name}: {len(runs)} runs; reused {len(done)} finished, running "
          f"{len(pending)}" + (f" ({retried} failed before)" if retried else "")
          + f" on {backend} with {workers} worker{'s' if workers != 1 else ''}",
          file=stream, flush=True)
    bar = Progress(total=len(runs), reused=len(done), stream=stream, enabled=progress)
    records = dict(done)

    def on_record(record: dict) -> None:
        save_record(out, record)
        records[record["key"]] = record
        bar.update(record)

    try:
        if pending:
            if backend == "ray":
                _run_ray(pending, run, workers, address, on_record)
            else:
                _run_local(pending, run, workers, on_record)
    finally:
        bar.close()
    ordered = [records[config.key] for config in runs]
    result = StudyResult(study=study, out=out, records=ordered, reused=len(done),
                         ran=len(pending), failed=sum(r["status"] != "ok" for r in ordered),
                         wall=time.perf_counter() - start)
    record_session(out, {"date": _now(), "command": command, "backend": backend,
                         "workers": workers, "runs": len(runs), "reused": result.reused,
                         "ran": result.ran, "failed": result.failed, "wall_s": result.wall,
                         "load_before": load_before, "load_after": os.getloadavg()[0],
                         "versions": versions()})
    return result


def stored_result(study: Definition, out: Path) -> StudyResult:
    """The result of ``study`` from the runs stored in ``out``, simulating nothing (a
    ``--report-only``); StudyError, one line, if any run has no stored result."""
    runs = validate(study, out=None)
    found = load_records(Path(out), runs)
    missing = [c for c in runs if c.key not in found]
    if missing:
        raise StudyError(f"--report-only: {len(missing)} of {len(runs)} runs have no result in "
                         f"{out}; run without --report-only to finish them")
    records = [found[c.key] for c in runs]
    return StudyResult(study=study, out=Path(out), records=records, reused=len(records), ran=0,
                       failed=sum(r["status"] != "ok" for r in records), wall=0.0)


def run_study(study: Definition, *, out: Path, backend: str = "local", workers: int = 2,
              address: str | None = None, run: Callable[[Run], dict] | None = None,
              progress: bool = True, stream=None, report: bool = True, command: str = "",
              docs: Path | None = None) -> StudyResult:
    """Run every run of ``study`` not already in ``out`` (module doc); write its outputs
    (``report``) into ``out``, and its page into ``docs`` where it has one. ``run`` is the
    run function (module level, so that it pickles): the study's by default."""
    address = address or (os.environ.get("RAY_ADDRESS") if backend == "ray" else None)
    runs = validate(study, out=out, backend=backend, workers=workers, address=address)
    result = sweep(study, runs, out=out, backend=backend, workers=workers, address=address,
                   run=run, progress=progress, stream=stream, command=command)
    if report:
        result.files = study.write_outputs(result, command=command, docs=docs)
    return result
