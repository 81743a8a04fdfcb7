"""The study runner on a tiny grid: backends agree, resume, failures, keys, bad input.

Most runs are on the pure-numpy toy plant (pso_mujoco.studies.toy), milliseconds each; two
tiny MuJoCo runs check the real run function end to end. Ray starts once per test session
(a session fixture: embedded, 2 CPUs, no dashboard, usage statistics off).
"""

from __future__ import annotations

import csv
import hashlib
import importlib.util
import io
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from pso_mujoco.studies import run as study_run
from pso_mujoco.studies.engine import (
    Definition,
    Run,
    StudyError,
    canonical_json,
    run_study,
    validate,
)
from pso_mujoco.studies.grid import Grid, RunConfig, Study, expand
from pso_mujoco.studies.reproduction_study import ReproductionStudy, Settings, results_of
from pso_mujoco.studies.run import execute, simulate
from pso_mujoco.studies.scenarios import SCENARIOS, scenario
from pso_mujoco.studies.suites import SUITES
from pso_mujoco.studies.tables import CONFIG_COLUMNS, METRICS

ROOT = Path(__file__).resolve().parent.parent

TOY = Study(name="toy", grids=(Grid(
    scenarios=("nominal", "nominal-to-soft"), tuners=("pso", "random"),
    controllers=("hybrid", "time-optimal"), seeds=(0, 1), iterations=2, particles=4,
    plant="toy"),))
TOY_RUNS = 2 * (2 * 2 + 2)  # scenarios × (tuners × seeds + the untuned controller × seeds)


@pytest.fixture(scope="session")
def ray_session():
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    ray = pytest.importorskip("ray")
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def _table(out: Path) -> list[list[str]]:
    """results.csv without wall_s (the one column that differs between backends)."""
    reader = list(csv.reader(io.StringIO((out / "results.csv").read_text())))
    drop = reader[0].index("wall_s")
    return [[cell for i, cell in enumerate(row) if i != drop] for row in reader]


def _quiet(**kwargs):
    return dict(progress=False, stream=io.StringIO(), **kwargs)


# --- one run function that fails, and one that is interrupted (module level: they pickle) --
def flaky(config: RunConfig) -> dict:
    if config.seed == 1 and config.tuner == "random":
        raise RuntimeError(f"boom in {config.scenario.name}")
    return execute(config)


class _Stop:
    left = 0


def interrupted(config: RunConfig) -> dict:
    if _Stop.left == 0:
        raise KeyboardInterrupt
    _Stop.left -= 1
    return execute(config)


# --- backends --------------------------------------------------------------------------------
def test_local_processes_and_ray_give_identical_tables(tmp_path, ray_session):
    serial = run_study(TOY, out=tmp_path / "serial", workers=1, **_quiet())
    spawned = run_study(TOY, out=tmp_path / "spawn", workers=2, **_quiet())
    on_ray = run_study(TOY, out=tmp_path / "ray", backend="ray", workers=2, **_quiet())
    assert len(serial.records) == TOY_RUNS and serial.failed == 0
    assert _table(tmp_path / "serial") == _table(tmp_path / "spawn") == _table(tmp_path / "ray")
    assert spawned.ran == on_ray.ran == TOY_RUNS
    assert ray_session.is_initialized()  # a Ray the caller started is left running


QUICK_REPRODUCTION = ReproductionStudy(settings=Settings(
    seeds=1, iterations=2, particles=3, adapt_iterations=1, processes=1, out=None, quick=True))


def _without_wall(results: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "wall"} for r in results]


def test_the_reproduction_is_one_study_on_the_runner(tmp_path, ray_session):
    """The paper's reproduction runs on the runner like any study: the same tasks give the
    same results on local processes and Ray, a rerun reuses every task, and its report is
    written from the reused records."""
    assert isinstance(QUICK_REPRODUCTION, Definition) and isinstance(TOY, Definition)
    assert isinstance(SUITES["reproduction"], ReproductionStudy)
    runs = QUICK_REPRODUCTION.runs()
    assert all(isinstance(r, Run) for r in runs) and len({r.key for r in runs}) == len(runs)
    local = run_study(QUICK_REPRODUCTION, out=tmp_path / "local", workers=2, report=False,
                      **_quiet())
    on_ray = run_study(QUICK_REPRODUCTION, out=tmp_path / "ray", backend="ray", workers=2,
                       report=False, **_quiet())
    assert local.ran == on_ray.ran == len(runs) == 8 and local.failed == 0
    assert _without_wall(results_of(local.records)) == _without_wall(results_of(on_ray.records))
    stream = io.StringIO()
    again = run_study(QUICK_REPRODUCTION, out=tmp_path / "local", workers=1, progress=False,
                      stream=stream, docs=tmp_path / "docs")
    assert (again.ran, again.reused) == (0, len(runs))
    assert "reused 8 finished, running 0" in stream.getvalue()
    report = (tmp_path / "docs" / "reproduction.md").read_text()
    assert "| claim | paper | ours on the paper's plant | ours on the MuJoCo plant |" in report
    assert "2 sweeps: 8 runs (0 reused)" in report and "0 runs (8 reused)" in report
    # A budget change is other runs (the key hashes it).
    bigger = ReproductionStudy(settings=Settings(seeds=1, iterations=3, particles=3))
    assert not {r.key for r in bigger.runs()} & {r.key for r in runs}


def test_the_table_report_and_figures(tmp_path):
    result = run_study(TOY, out=tmp_path, workers=1, **_quiet())
    header = _table(tmp_path)[0]
    assert header == [*CONFIG_COLUMNS, "status", "error", *METRICS]
    rows = _table(tmp_path)[1:]
    assert len(rows) == TOY_RUNS and {r[header.index("tuner")] for r in rows} == {
        "pso", "random", "none"}
    report = (tmp_path / "report.md").read_text()
    assert "Wilcoxon" in report and "| nominal | online | hybrid | pso | 2/2 |" in report
    assert (tmp_path / "learning.png").stat().st_size > 1000
    assert set(result.files) >= {"table", "report", "learning"}


# --- resume ----------------------------------------------------------------------------------
def test_resume_reuses_every_finished_run_and_reruns_none(tmp_path):
    stream = io.StringIO()
    first = run_study(TOY, out=tmp_path, workers=1, progress=False, stream=stream,
                      report=False)
    stamps = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "runs").glob("*.json")}
    assert len(stamps) == TOY_RUNS == first.ran
    stream = io.StringIO()
    again = run_study(TOY, out=tmp_path, workers=1, progress=False, stream=stream)
    assert (again.reused, again.ran) == (TOY_RUNS, 0)
    assert f"reused {TOY_RUNS} finished, running 0" in stream.getvalue()
    assert stamps == {p.name: p.stat().st_mtime_ns for p in (tmp_path / "runs").glob("*.json")}
    assert len(_table(tmp_path)) == TOY_RUNS + 1  # the table, rebuilt from the stored runs
    # Two results lost: exactly those two run again.
    for path in sorted((tmp_path / "runs").glob("*.json"))[:2]:
        path.unlink()
    assert run_study(TOY, out=tmp_path, workers=1, report=False, **_quiet()).ran == 2


def test_an_interrupted_sweep_keeps_what_finished(tmp_path):
    _Stop.left = 3
    with pytest.raises(KeyboardInterrupt):
        run_study(TOY, out=tmp_path, workers=1, run=interrupted, **_quiet())
    assert len(list((tmp_path / "runs").glob("*.json"))) == 3
    assert not list((tmp_path / "runs").glob(".tmp-*"))  # nothing half-written
    resumed = run_study(TOY, out=tmp_path, workers=1, report=False, **_quiet())
    assert (resumed.reused, resumed.ran) == (3, TOY_RUNS - 3)


# --- failures --------------------------------------------------------------------------------
def test_a_failing_run_is_recorded_and_the_sweep_goes_on(tmp_path):
    result = run_study(TOY, out=tmp_path, workers=1, run=flaky, **_quiet())
    failed = [r for r in result.records if r["status"] == "failed"]
    assert len(failed) == 2 and result.failed == 2  # seed 1 of random, on both scenarios
    assert {r["error"] for r in failed} == {"RuntimeError: boom in nominal",
                                            "RuntimeError: boom in nominal-to-soft"}
    assert sum(r["status"] == "ok" for r in result.records) == TOY_RUNS - 2
    assert "boom in nominal" in (tmp_path / "report.md").read_text()
    stored = json.loads((tmp_path / "runs" / f"{failed[0]['key']}.json").read_text())
    assert stored["status"] == "failed" and "Traceback" in stored["traceback"]
    # A rerun retries the failed runs only.
    again = run_study(TOY, out=tmp_path, workers=1, report=False, **_quiet())
    assert (again.reused, again.ran, again.failed) == (TOY_RUNS - 2, 2, 0)


# --- keys and seeds --------------------------------------------------------------------------
def test_run_keys_are_stable_hashes_of_the_full_configuration():
    config = RunConfig(scenario=scenario("nominal"), tuner="pso", controller="hybrid", seed=0,
                       iterations=12, particles=24)
    # The hash itself is pinned: the same canonical JSON gives the same key everywhere.
    assert canonical_json({"b": [1.5, None], "a": "ü"}) == '{"a":"\\u00fc","b":[1.5,null]}'
    assert hashlib.sha256(canonical_json({"a": 1}).encode()).hexdigest()[:16] \
        == "015abd7f5cc57a2d"
    assert config.key == hashlib.sha256(
        canonical_json(config.as_dict()).encode()).hexdigest()[:16]
    assert config.key == RunConfig(**{**config.__dict__}).key
    assert set(config.as_dict()) >= {"scenario", "tuner", "controller", "seed", "schema"}
    assert config.as_dict()["scenario"]["object"] == "nominal"
    assert "Impedance" in config.as_dict()["controller"]["law"]
    others = [RunConfig(**{**config.__dict__, name: value}) for name, value in (
        ("seed", 1), ("tuner", "cma"), ("particles", 23), ("mode", "batch"),
        ("scenario", scenario("nominal-sensors")), ("controller", "pi"))]
    assert len({config.key, *(c.key for c in others)}) == 1 + len(others)
    # A run shared by two grids runs once.
    shared = Study(name="s", grids=TOY.grids * 2)
    assert len(expand(shared)) == TOY_RUNS


def test_paired_runs_share_the_plant_noise_and_nothing_global():
    a = RunConfig(scenario=scenario("nominal-sensors"), tuner="pso", controller="hybrid",
                  seed=3, iterations=2, particles=4)
    b = RunConfig(**{**a.__dict__, "tuner": "cma", "controller": "pi"})
    noise_a, _, tuner_a = study_run._streams(a)
    noise_b, _, tuner_b = study_run._streams(b)
    assert noise_a.random() == noise_b.random()  # same seed, same scenario: same noise
    c = RunConfig(**{**a.__dict__, "seed": 4})
    assert study_run._streams(c)[0].random() != study_run._streams(a)[0].random()
    state = np.random.get_state()[1].copy()  # noqa: NPY002 - checking the global is untouched
    simulate(RunConfig(**{**a.__dict__, "plant": "toy", "tuner": "cma",
                          "scenario": scenario("nominal")}))
    assert np.array_equal(state, np.random.get_state()[1])  # noqa: NPY002


# --- the real run function, on MuJoCo ----------------------------------------------------------
def test_tiny_mujoco_runs_measure_against_the_floor():
    tuned = simulate(RunConfig(scenario=scenario("nominal"), tuner="pso", controller="hybrid",
                               seed=0, iterations=2, particles=3))
    m = tuned["metrics"]
    assert m["cycles"] == 2 * 3 + 1 == len(tuned["costs"])  # one re-run of the best
    assert m["floor"] == pytest.approx(0.0572, abs=1e-4)
    assert math.isfinite(m["final_ise"]) and m["final_ise_over_floor"] > 0.9
    assert m["best"].startswith("m=") and m["learning_peak_N"] > 9.0
    frozen = simulate(RunConfig(scenario=scenario("nominal-to-soft"), tuner="none",
                                controller="time-optimal", seed=0, iterations=2, particles=3,
                                fixed_cycles=1))
    f = frozen["metrics"]
    assert f["floor"] == pytest.approx(0.286, abs=1e-3)  # the object it ends on: soft
    assert 0.9 < f["final_ise_over_floor"] < 1.1 and frozen["change_cycle"] == 1


def test_a_plant_file_builds_the_runs_plant_and_is_part_of_the_key(tmp_path):
    """A grid's plant file: its runs build the plant from its text (a current limit slows
    the jaw: another final ISE than the paper's plant, the floor from its motor and drive),
    the key hashes the text, and the paper's plant keeps the keys it had without it."""
    plant = tmp_path / "limited.toml"
    plant.write_text((ROOT / "examples" / "realism" / "current_limit.toml").read_text())
    grid = dict(scenarios=("nominal",), tuners=(), controllers=("time-optimal",), seeds=(0,),
                iterations=2, particles=3, fixed_cycles=1)
    (paper,) = expand(Study(name="p", grids=(Grid(**grid),)))
    (limited,) = expand(Study(name="l", grids=(Grid(**grid, plant_file=str(plant)),)))
    assert "plant_text" not in paper.as_dict() and limited.plant_text == plant.read_text()
    assert paper.key == RunConfig(scenario=scenario("nominal"), tuner="none",
                                  controller="time-optimal", seed=0, iterations=2,
                                  particles=3, fixed_cycles=1).key
    assert limited.key != paper.key and limited.columns()["plant_file"] == str(plant)
    a, b = simulate(paper)["metrics"], simulate(limited)["metrics"]
    assert a["floor"] == b["floor"]  # same motor and supply: the no-load speed's floor
    assert b["final_ise"] > 1.5 * a["final_ise"]  # 19.9 mm/s at 5 A instead of 46.6
    plant.write_text(plant.read_text().replace('"5 A"', '"4 A"'))
    (edited,) = expand(Study(name="l", grids=(Grid(**grid, plant_file=str(plant)),)))
    assert edited.key != limited.key
    plant.write_text("[motor]\n")
    with pytest.raises(StudyError, match=r"plant file .*limited.toml"):
        validate(Study(name="l", grids=(Grid(**grid, plant_file=str(plant)),)), out=None)
    with pytest.raises(StudyError, match="is for the MuJoCo plant"):
        validate(Study(name="t", grids=(Grid(**grid, plant="toy", plant_file=str(plant)),)),
                 out=None)


# --- scenarios ---------------------------------------------------------------------------------
def test_the_scenario_suite():
    assert {"soft", "nominal", "hard", "sponge", "nominal-to-soft", "nominal-to-hard",
            "nominal-sensors"} <= set(SCENARIOS)
    floors = {name: SCENARIOS[name].floor() for name in ("soft", "nominal", "hard")}
    assert floors == pytest.approx({"soft": 0.286, "nominal": 0.0572, "hard": 0.01145},
                                   rel=2e-3)
    # the gel's force rises at its instantaneous stiffness (1000 N/m, as nominal's)
    assert SCENARIOS["gel"].floor() == pytest.approx(floors["nominal"], rel=1e-12)
    assert SCENARIOS["nominal-sag"].final_supply() == 18.0
    assert SCENARIOS["nominal-sag"].floor() > floors["nominal"]
    assert SCENARIOS["nominal-to-soft"].change_iteration(12) == 7
    assert SCENARIOS["nominal-to-soft"].change_iteration(2) == 2
    assert sum(bool(s.faults) for s in SCENARIOS.values()) == 3
    for s in SCENARIOS.values():
        assert s.description and all(f.spec for f in s.fault_list())
    with pytest.raises(ValueError, match="did you mean 'nominal-to-soft'"):
        scenario("nominal-to-sofft")
    with pytest.raises(ValueError, match="only spring objects"):
        type(SCENARIOS["soft"])(name="x", object="nominal", change_to="sponge",
                                description="bad")


# --- bad input ---------------------------------------------------------------------------------
def _script():
    spec = importlib.util.spec_from_file_location("study_script", ROOT / "scripts" / "study.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("args, message", [
    (["--tuners", "pso,cmaes"], "unknown tuner 'cmaes'"),
    (["--controllers", "hybrd"], "did you mean 'hybrid'"),
    (["--scenarios", "nominal,hardd"], "did you mean 'hard'"),
    (["--seeds", "0"], "empty grid: grid 1 has no seeds"),
    (["--tuners", "", "--controllers", "pi"], "empty grid"),
    (["--backend", "ray", "--address", "127.0.0.1:1"], "cannot reach the Ray cluster"),
    (["--suite", "benchmrk"], "did you mean 'benchmark'"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, args, message):
    script = _script()
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as stop:
        script.main([*args, "--out", str(out), "--plant", "toy"])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("study.py: error: ") and message in err, err
    assert not out.exists()  # nothing started


def test_an_unwritable_results_folder_is_one_line_and_exit_2(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    with pytest.raises(SystemExit) as stop:
        _script().main(["--plant", "toy", "--out", str(tmp_path / "file" / "out")])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot write the results folder" in err
    with pytest.raises(StudyError, match="particles >= 4"):
        validate(Study(name="x", grids=(Grid(scenarios=("nominal",), tuners=("de",),
                                             controllers=("hybrid",), seeds=(0,),
                                             particles=3),)), out=None)


def test_cycles_to_within_the_optimum_and_the_benchmark_suite():
    from pso_mujoco.studies.suites import SUITES, cycles_to_within

    assert cycles_to_within([1.0, 0.5, 0.21, 0.3], 0.2) == 3  # 0.21 is within 5 % of 0.2
    assert cycles_to_within([1.0, math.inf, 0.5], 0.2) == math.inf
    runs = expand(SUITES["benchmark"])
    tuned = [c for c in runs if c.mode == "online" and c.controller == "hybrid"]
    assert {c.tuner for c in tuned} == {"pso", "cma", "de", "tpe", "random"}
    assert {c.scenario.name for c in tuned} == {"soft", "nominal", "hard", "sponge"}
    assert len({c.seed for c in tuned}) >= 10
    assert sum(c.mode == "batch" for c in runs) == 4  # one offline optimum per object
    validate(SUITES["benchmark"], out=None)
    validate(SUITES["smoke"], out=None)
