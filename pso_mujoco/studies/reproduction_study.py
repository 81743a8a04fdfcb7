"""The paper's reproduction as one study on the engine (:mod:`pso_mujoco.studies.engine`).

:class:`ReproductionStudy` is a :class:`~pso_mujoco.studies.engine.Definition`: its runs
are the reproduction's tasks (:class:`Task`: a plant, a variant, a seed) at the budget
of :class:`Settings`, each keyed by its configuration; each runs
:func:`pso_mujoco.studies.reproduction.run_task`; its output is ``reproduction.md`` and
its figures (:func:`pso_mujoco.studies.reproduction.write_report`). So the reproduction
runs on local processes or Ray, resumes, and reports progress like every other study:

    python scripts/study.py --suite reproduction             # docs/reports/reproduction.md
    python scripts/reproduce_paper.py                        # the same, its own flags

Pure: imports no mujoco until a run runs or the report is written. It sits above
:mod:`pso_mujoco.studies.reproduction` (whose :class:`Settings` and :class:`Task` it runs),
which imports nothing back.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pso_mujoco.studies.engine import (
    RECORD_FIELDS,
    StudyError,
    canonical_json,
    load_sessions,
    run_key,
)
from pso_mujoco.studies.reproduction import Settings, Task, run_task, tasks_for, write_report

__all__ = ["SCHEMA", "ReproductionRun", "ReproductionStudy", "Settings",
           "Task", "execute", "results_of", "tasks_for"]

SCHEMA = 1  # the reproduction run's layout: part of every key


@dataclass(frozen=True)
class ReproductionRun:
    """One task at one budget: a :class:`~pso_mujoco.studies.engine.Run`."""

    task: Task
    iterations: int
    particles: int
    adapt_iterations: int

    def as_dict(self) -> dict:
        return {"study": "reproduction", "schema": SCHEMA, **dataclasses.asdict(self.task),
                "iterations": self.iterations, "particles": self.particles,
                "adapt_iterations": self.adapt_iterations}

    @property
    def key(self) -> str:
        return run_key(self)

    @property
    def label(self) -> str:
        return f"{self.task.plant} {self.task.variant} seed {self.task.seed}"

    def columns(self) -> dict:
        return {"key": self.key, **{k: v for k, v in self.as_dict().items()
                                    if k not in ("study", "schema")}}

    @property
    def settings(self) -> Settings:
        """What :func:`~pso_mujoco.studies.reproduction.run_task` reads (the budget)."""
        return Settings(iterations=self.iterations, particles=self.particles,
                        adapt_iterations=self.adapt_iterations, out=None)


def execute(run: ReproductionRun) -> dict:
    """The run function: one task, as plain data (its wall time is the runner's)."""
    result = run_task(run.task, run.settings)
    result.pop("wall")
    return result


def results_of(records: list[dict]) -> list[dict]:
    """The report's input from the runner's records: each task's result as
    :func:`~pso_mujoco.studies.reproduction.run_task` returns it, through JSON (so a
    fresh run and a reused one are the same data), with ``wall`` the run's wall time.
    StudyError if any run failed (the report needs every task)."""
    failed = [r for r in records if r["status"] != "ok"]
    if failed:
        raise StudyError(f"{len(failed)} of {len(records)} reproduction runs failed (first: "
                         f"{failed[0]['label']}: {failed[0]['error']}); rerun the same "
                         "command to retry them")
    return [json.loads(canonical_json(
        {**{k: v for k, v in r.items() if k not in RECORD_FIELDS}, "wall": r["wall_s"]}))
        for r in records]


@dataclass(frozen=True)
class ReproductionStudy:
    """The reproduction at ``settings``' budget and seeds (a runner Definition)."""

    settings: Settings = Settings()
    name: str = "reproduction"
    description: str = ("The paper's claims on its own plant (eq. 4-6) and on the MuJoCo "
                        "plant (docs/reports/reproduction.md).")
    docs: str | None = "docs/reports"  # the report's folder by default, relative to the repository

    def runs(self) -> list[ReproductionRun]:
        s = self.settings
        return [ReproductionRun(task=task, iterations=s.iterations, particles=s.particles,
                                adapt_iterations=s.adapt_iterations)
                for task in tasks_for(s)]

    @property
    def run_function(self) -> Callable[[ReproductionRun], dict]:
        return execute

    def write_outputs(self, result, *, command: str, docs: Path | None) -> dict[str, Path]:
        """``reproduction.md`` and its figures into ``docs`` (nothing where it is None)."""
        if docs is None:
            return {}
        sessions = load_sessions(result.out) if result.out is not None else []
        settings = dataclasses.replace(self.settings, out=Path(docs))
        path = write_report(results_of(result.records), settings,
                            wall=sum(s["wall_s"] for s in sessions) or result.wall,
                            command=command, sessions=sessions)
        return {"report": path}
