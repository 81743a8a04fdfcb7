"""The grid study: scenario × tuner × controller × seed, each run keyed by its full
configuration (a :class:`~pso_mujoco.studies.engine.Definition` the engine runs).

**A study** (:class:`Study`) is a name and one or more :class:`Grid`: scenarios
(:data:`~pso_mujoco.studies.scenarios.SCENARIOS`), tuners
(:data:`~pso_mujoco.tune.tuners.TUNERS`), controllers
(:data:`~pso_mujoco.control.controller.CONTROLLERS`) and seeds, with the budget
(``iterations`` × ``particles`` grip cycles, plus one re-run of the best per iteration
from the second), the plant (``mujoco``, or the pure-numpy ``toy``) and the mode
(``online``: one running plant, as on hardware; ``batch``: every cycle from the same held
start, the offline objective). A controller that is not tuned runs once per scenario and
seed with tuner ``none``; a run that two grids share runs once.

**The key** of a run (:attr:`RunConfig.key`) is the first 16 hex digits of the SHA-256 of
the canonical JSON (sorted keys, no spaces) of its full configuration: the scenario's
every field, the tuner, the controller's definition (law, envelope, given parameters),
seed, budget, plant, mode and the record schema. Change any of them and it is another
run.

Bad input to a grid raises :class:`~pso_mujoco.studies.engine.StudyError` before any run
starts. Imports no mujoco.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from pathlib import Path

from pso_mujoco.control.controller import ControllerPreset
from pso_mujoco.control.userlaw import batch_refusal, has_vector_form, resolve_controller
from pso_mujoco.evaluate.protocol import MODES, PLANTS
from pso_mujoco.model.params import _unknown_name_message
from pso_mujoco.studies.engine import (
    SCHEMA,
    StudyError,
    StudyResult,
    run_key,
)
from pso_mujoco.studies.run import _plant_spec, execute
from pso_mujoco.studies.scenarios import (
    SCENARIOS,
    Scenario,
    plant_scenario,
    split_plant_scenario,
)
from pso_mujoco.tune.pso import PSOConfig
from pso_mujoco.tune.tuners import MIN_POPULATION, TUNERS

__all__ = [
    "GRID_PLANTS",
    "Grid",
    "NO_TUNER",
    "RunConfig",
    "Study",
    "expand",
]

#: The plants of PLANTS a grid runs on (the paper's plant runs in the reproduction).
GRID_PLANTS = ("mujoco", "toy")


NO_TUNER = "none"  # the tuner of a controller that is not tuned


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
    for tuner, minimum in MIN_POPULATION.items():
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
