"""The top level (``import pso_mujoco as pm``) and a user's law as a first-class controller.

``examples/p_law.py`` (a P force law in a few lines) runs through ``pm.grip``, ``grip.py
--controller FILE.py:Class`` and ``study.py --controllers``; a law declares its parameters
once (units, bounds); a scalar-only law runs online and batch mode refuses it in one line.
"""

from __future__ import annotations

import csv
import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

import pso_mujoco as pm
from pso_mujoco.control.baselines import PIForce
from pso_mujoco.control.userlaw import Law, Param, law_label, load_law
from pso_mujoco.job import JobConfig, run_job
from pso_mujoco.outputs import summary

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "p_law.py"
SPEC = f"{EXAMPLE}:PLaw"
ENV = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}


def test_import_is_cheap_and_every_name_resolves():
    code = ("import sys, pso_mujoco as pm; assert 'numpy' not in sys.modules; "
            "assert 'mujoco' not in sys.modules; print(len(pm.__all__))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    assert int(out.stdout) == len(pm.__all__)
    for name in pm.__all__:
        assert getattr(pm, name) is not None, name
    assert pm.Impedance is pm.control.Impedance and pm.load_plant is pm.model.plantfile.load_plant
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        pm.nope  # noqa: B018


def test_the_example_is_at_most_15_lines():
    assert len(EXAMPLE.read_text().splitlines()) <= 15


def test_a_law_declares_its_parameters_once():
    law = load_law(SPEC)
    space = law.parameters
    assert (space.names, space.units, space.lower, space.upper) == \
        (("kp",), ("V/N",), (0.01,), (100.0,))
    point = space.make([2.5])
    assert point.as_tuple() == (2.5,) and point.kp == 2.5
    assert pickle.loads(pickle.dumps(point)) == point  # the point type is Class.Params
    assert not law.vectorised and law_label(law) == SPEC
    assert repr(law) == "PLaw()" and law == load_law(SPEC)
    with pytest.raises(TypeError, match="declares its parameters"):
        type("NoParams", (Law,), {})
    with pytest.raises(ValueError, match="lower < upper"):
        Param("V/N", 1.0, 1.0)


def test_the_scalar_form_is_the_users_update_with_its_own_state():
    law = load_law(SPEC)
    context = pm.LawContext(period=1e-3, gear=125.0, kp=1.0, kd=0.1, supply_voltage=24.0)
    one, two = law.scalar(context), law.scalar(context)
    one.set_params((2.0,))
    two.set_params((3.0,))
    signals = pm.Signals(0.0)
    signals.error = 1.5
    assert (one.update(signals, True), two.update(signals, True)) == (3.0, 4.5)
    assert one.period == 1e-3 and law.kp is type(law).kp, "the law itself keeps no gain"


def test_grip_runs_the_main_job_with_a_users_law():
    law = load_law(SPEC)
    result = pm.grip(object="soft", controller=law, iterations=2, particles=4, seed=0)
    data = result.summary
    assert data["controller"] == SPEC and set(data["best"]) == {"kp"}
    assert data["best"]["kp"] == result.best.kp and 0.01 <= result.best.kp <= 100.0
    assert data["control_code"] == "python"  # the C controller covers Impedance only
    assert data["final"]["ise"] > 0 and len(data["best_ise_per_iteration"]) == 2
    assert result.trace.force.shape == result.trace.t.shape
    again = pm.grip(object="soft", controller=load_law(SPEC), iterations=2, particles=4, seed=0)
    assert again.summary["final"] == data["final"], "same seed, same run"
    # a preset through pm.grip is the job itself: the summary of run_job(JobConfig(...))
    hybrid = pm.grip(object="soft", controller="hybrid", iterations=2, particles=4, seed=0)
    job = run_job(JobConfig(object="soft", iterations=2, particles=4, seed=0))
    ours = summary(job, video=None, figure=None)
    for key in ("wall_time_s", "realtime_factor"):
        hybrid.summary.pop(key), ours.pop(key)
    assert hybrid.summary == ours
    assert set(hybrid.summary["best"]) == {"m", "b", "k"}


def test_a_module_class_law_and_bad_values_go_through_the_jobs_checks():
    config = JobConfig(controller="pso_mujoco.control.baselines:PIForce", iterations=1)
    assert config.resolved_controller.law == PIForce()
    assert config.controller_name == "pso_mujoco.control.baselines:PIForce"
    with pytest.raises(ValueError, match="needs the law's vector form"):
        JobConfig(controller=load_law(SPEC), mode="batch")
    JobConfig(controller=PIForce(), mode="batch")  # a law with a vector form: batch is fine
    with pytest.raises(ValueError, match="did you mean 'hybrid'"):
        pm.grip(controller="hybird")
    with pytest.raises(ValueError, match="give an instance"):
        pm.grip(controller=type(load_law(SPEC)))
    with pytest.raises(ValueError, match="tuner"):
        pm.grip(tuner="psoo")
    with pytest.raises(ValueError, match="video=True needs out"):
        pm.grip(video=True)
    with pytest.raises(ValueError, match="out: cannot write to"):
        pm.grip(out=__file__ + "/under-a-file")


def test_the_example_tunes_its_law_and_the_hybrid(example_run):
    run = example_run("p_law.py")  # once per session: tests/test_docs.py runs it too
    assert run.returncode == 0, run.stderr[-2000:]
    lines = run.stdout.splitlines()
    assert [line.split(":")[0] for line in lines] == ["hybrid", "examples/p_law.py"]
    assert all(float(line.split("ISE ")[1].split()[0]) > 0 for line in lines)


def test_grip_py_writes_a_users_law_the_same_outputs_as_a_preset(tmp_path):
    out = tmp_path / "out"
    run = subprocess.run(
        [sys.executable, "scripts/grip.py", "--controller", "examples/p_law.py:PLaw",
         "--object", "soft", "--iterations", "2", "--particles", "3", "--no-video",
         "--out", str(out)], capture_output=True, text=True, cwd=ROOT, env=ENV, timeout=300)
    assert run.returncode == 0, run.stderr
    assert sorted(p.name for p in out.iterdir()) == \
        ["soft.csv", "soft.json", "soft.log", "soft.png"]
    data = json.loads((out / "soft.json").read_text())
    assert data["controller"] == "examples/p_law.py:PLaw" and set(data["best"]) == {"kp"}
    assert "best kp" in run.stdout and "V/N" in run.stdout
    with open(out / "soft.csv") as handle:
        assert next(csv.reader(handle))[:3] == ["time_s", "force_N", "command_N"]


def test_study_py_tabulates_a_users_law_beside_the_hybrid(tmp_path):
    out = tmp_path / "study"
    run = subprocess.run(
        [sys.executable, "scripts/study.py", "--plant", "mujoco", "--controllers",
         "hybrid,examples/p_law.py:PLaw", "--seeds", "1", "--iterations", "2",
         "--particles", "3", "--workers", "1", "--no-progress", "--out", str(out)],
        capture_output=True, text=True, cwd=ROOT, env=ENV, timeout=300)
    assert run.returncode == 0, run.stderr
    with open(out / "results.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert [r["controller"] for r in rows] == ["hybrid", "examples/p_law.py:PLaw"]
    assert all(r["status"] == "ok" for r in rows), rows
    report = (out / "report.md").read_text()
    assert "| nominal | online | examples/p_law.py:PLaw | pso | 1/1 |" in report


def test_a_law_object_from_a_file_runs_in_a_studys_spawned_workers(tmp_path):
    law = load_law(SPEC)
    assert pickle.loads(pickle.dumps(law)) == law
    study = pm.Study(name="user-law", grids=(pm.Grid(
        scenarios=("nominal",), tuners=("pso",), controllers=("hybrid", law), seeds=(0, 1),
        iterations=1, particles=2),))
    result = pm.run_study(study, out=tmp_path / "study", workers=2, progress=False)
    assert (result.ran, result.failed) == (4, 0)
    with open(tmp_path / "study" / "results.csv") as handle:
        names = [row["controller"] for row in csv.DictReader(handle)]
    assert names.count(SPEC) == 2 and names.count("hybrid") == 2
