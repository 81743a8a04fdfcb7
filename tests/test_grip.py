"""scripts/grip.py end to end: summary contract, video, figure, bad input."""

from __future__ import annotations

import importlib.util
import json
import math
import os
import platform
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from pso_mujoco.model.params import LOAD_CELL_RATING_N

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "scripts", "grip.py")

SUMMARY_FIELDS = {
    "object", "stiffness_N_per_m", "force_command_N", "controller", "motor", "seed",
    "particles", "iterations", "best", "best_iteration", "best_ise_per_iteration", "final",
    "learning", "sim_time_s", "wall_time_s", "realtime_factor", "video", "figure", "trace",
    "change", "faults", "recoveries", "true_peak_force_N", "versions", "tuner",
}
FINAL_FIELDS = {"object", "stiffness_N_per_m", "ise", "settle_time_s", "overshoot_N",
                "steady_state_error_N", "peak_force_N"}
CSV_COLUMNS = ["time_s", "force_N", "command_N", "voltage_V", "current_A", "travel_m", "phase"]


def _load_script():
    spec = importlib.util.spec_from_file_location("grip_script", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


grip = _load_script()


def _check_summary(data: dict, *, object: str, iterations: int) -> None:
    assert SUMMARY_FIELDS <= set(data)
    assert set(data["best"]) == {"m", "b", "k"}
    assert FINAL_FIELDS <= set(data["final"])
    assert {"peak_force_N", "bangbang_fraction", "force_limit_trips"} <= set(data["learning"])
    assert data["object"] == object
    assert data["tuner"] == {"name": "pso", "log_space": True}  # the default: PSO in log10
    assert data["versions"] == {"python": platform.python_version(), "numpy": np.__version__,
                                "mujoco": mujoco.__version__}
    assert len(data["best_ise_per_iteration"]) == iterations
    assert data["realtime_factor"] == pytest.approx(data["sim_time_s"] / data["wall_time_s"])
    values = [v for v in data["best_ise_per_iteration"] if v is not None]
    assert values, "some particle scored"
    assert np.all(np.diff(values) <= 0), "the best ISE never increases"
    assert 1 <= data["best_iteration"] <= iterations  # iterations are numbered from 1
    assert data["best_ise_per_iteration"][data["best_iteration"] - 1] == min(values)
    assert 0.0 <= data["learning"]["bangbang_fraction"] <= 1.0
    assert data["learning"]["peak_force_N"] > 0
    assert os.path.isfile(data["figure"])
    assert os.path.isfile(data["trace"])


@pytest.mark.parametrize("name", ["soft", "nominal", "hard", "sponge"])
def test_grip_runs_end_to_end_on_each_object(name, tmp_path, capsys):
    code = grip.main(["--object", name, "--iterations", "2", "--particles", "3", "--no-video",
                      "--out", str(tmp_path), "--seed", "1"])
    assert code == 0
    data = json.loads((tmp_path / f"{name}.json").read_text())
    _check_summary(data, object=name, iterations=2)
    assert data["video"] is None
    assert (tmp_path / f"{name}.png").stat().st_size > 10_000
    log = (tmp_path / f"{name}.log").read_text().splitlines()
    assert [line.split(":")[0] for line in log if line.startswith("iteration")] == [
        "iteration 1", "iteration 2"], "numbered from 1, as in the summary and the figure"
    assert "best m, b, k" in capsys.readouterr().out, "the run ends with a summary table"
    assert '"video": null' in (tmp_path / f"{name}.json").read_text()
    # The final grip's trace, to replot: one row per control tick, phases named.
    rows = (tmp_path / f"{name}.csv").read_text().splitlines()
    assert rows[0].split(",") == CSV_COLUMNS
    table = np.array([row.split(",")[:-1] for row in rows[1:]], dtype=float)
    phases = [row.split(",")[-1] for row in rows[1:]]
    assert np.all(np.diff(table[:, 0]) > 0) and np.all(np.isfinite(table))
    assert phases[0] == "opening" and "closing" in phases and "impedance" in phases
    hold = table[:, 2] > 0
    assert abs(table[hold][-1, 1] - 10.0) < 1.0, "the recorded force ends near the command"


def test_grip_change_of_object_mid_run(tmp_path):
    code = grip.main(["--object", "nominal", "--change-to", "soft", "--change-at", "2",
                      "--iterations", "2", "--particles", "3", "--no-video",
                      "--out", str(tmp_path)])
    assert code == 0
    # Named after both objects, and each number says which object it belongs to.
    assert not (tmp_path / "nominal.json").exists()
    data = json.loads((tmp_path / "nominal-to-soft.json").read_text())
    assert data["change"] == {"to": "soft", "at_iteration": 2, "stiffness_N_per_m": 200.0,
                              "adaptive": True}
    assert data["object"] == "nominal" and data["stiffness_N_per_m"] == 1000.0
    assert data["final"]["object"] == "soft" and data["final"]["stiffness_N_per_m"] == 200.0
    assert data["figure"] == str(tmp_path / "nominal-to-soft.png")
    log = (tmp_path / "nominal-to-soft.log").read_text()
    assert "iteration 2: object changed to 'soft'" in log


def test_grip_batch_mode_learns_then_grips_on_the_plant(tmp_path):
    code = grip.main(["--object", "nominal", "--mode", "batch", "--iterations", "2",
                      "--particles", "4", "--no-video", "--out", str(tmp_path),
                      "--change-to", "hard", "--change-at", "1"])
    assert code == 0
    data = json.loads((tmp_path / "nominal-to-hard.json").read_text())
    _check_summary(data, object="nominal", iterations=2)
    assert data["final"]["object"] == "hard"
    # The final grip runs on the object learning ended with.
    assert data["final"]["steady_state_error_N"] < 0.5


@pytest.mark.parametrize("controller", ["impedance", "fixed"])
def test_grip_baseline_controllers(controller, tmp_path):
    code = grip.main(["--object", "hard", "--controller", controller, "--iterations", "2",
                      "--particles", "2", "--no-video", "--out", str(tmp_path)])
    assert code == 0
    data = json.loads((tmp_path / "hard.json").read_text())
    assert data["controller"] == controller
    log = (tmp_path / "hard.log").read_text()
    if controller == "fixed":  # no tuning: one grip with the given gains
        assert data["best"] == {"m": 0.01, "b": 15.4, "k": 5.4}
        assert data["iterations"] == 0 and data["best_ise_per_iteration"] == []
        assert data["best_iteration"] is None and data["learning"]["peak_force_N"] is None
        assert data["tuner"] is None  # no tuning ran
        assert not [line for line in log.splitlines() if line.startswith("iteration")]
        assert data["sim_time_s"] < 5.0, "one grip cycle, not 2 x 2"
    else:
        assert data["iterations"] == 2
        assert len([line for line in log.splitlines() if line.startswith("iteration")]) == 2
        assert data["tuner"] == {"name": "pso", "log_space": True}


def _read_video(path: str):
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(path)
    meta = next(reader)
    width, height = meta["size"]
    frames = [np.frombuffer(f, dtype=np.uint8).reshape(height, width, 3) for f in reader]
    return meta, frames


def test_grip_video_decodes_with_frames_that_show_the_grip(tmp_path):
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    done = subprocess.run(
        [sys.executable, SCRIPT, "--object", "nominal", "--iterations", "1", "--particles", "2",
         "--width", "320", "--height", "240", "--fps", "20", "--out", str(tmp_path)],
        env=env, capture_output=True, text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stderr
    data = json.loads((tmp_path / "nominal.json").read_text())
    assert data["video"] == str(tmp_path / "nominal.mp4")
    meta, frames = _read_video(data["video"])
    assert meta["size"] == (320, 240)
    assert meta["fps"] == pytest.approx(20)
    # One frame per 1/20 s of the final grip (open, close, 2 s hold), give or take one.
    hold = 2.0
    assert len(frames) >= 20 * hold
    variances = [float(frame.astype(float).var()) for frame in frames]
    assert min(variances) > 100.0, "frames are not blank"
    scene = [frame[:, : 320 - 320 // 3] for frame in frames]
    changes = [float(np.abs(a.astype(int) - b.astype(int)).mean())
               for a, b in zip(scene, scene[1:], strict=False)]
    assert max(changes[: len(changes) // 2]) > 0.5, "the jaw moves: consecutive frames differ"


def test_rendering_failure_keeps_summary_and_figure(tmp_path, monkeypatch, capsys):
    import pso_mujoco.outputs as outputs

    def broken(*_args, **_kwargs):
        raise RuntimeError("simulated GL failure")

    monkeypatch.setattr(outputs, "render_final_grip", broken)
    monkeypatch.setenv("MUJOCO_GL", os.environ.get("MUJOCO_GL", "egl"))
    code = grip.main(["--object", "hard", "--iterations", "1", "--particles", "2",
                      "--out", str(tmp_path)])
    assert code == 1
    assert "rendering failed" in capsys.readouterr().err
    data = json.loads((tmp_path / "hard.json").read_text())
    assert data["video"] is None
    assert (tmp_path / "hard.png").is_file()
    assert not list(tmp_path.glob(".tmp-*")), "no half-written files left behind"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--object", "sofft"], "argument --object: unknown object 'sofft': expected one of "
                                "soft, nominal, hard, sponge, gel; did you mean 'soft'?"),
        (["--force", "0"], "argument --force: expected a force > 0 N"),
        (["--force", "-3"], "argument --force: expected a force > 0 N"),
        (["--force", "200"], "below the load-cell rating 147.1 N, got 200"),
        (["--force", "ten"], "argument --force: expected a number of newtons, got 'ten'"),
        (["--iterations", "0"], "argument --iterations: expected an integer >= 1, got 0"),
        (["--particles", "0"], "argument --particles: expected an integer >= 1, got 0"),
        (["--controller", "hybird"], "did you mean 'hybrid'?"),
        (["--motor", "natve"], "did you mean 'native'?"),
        (["--change-to", "soft"], "argument --change-to/--change-at: give both or neither"),
        (["--change-to", "soft", "--change-at", "99"], "expected an iteration in 1..12"),
        (["--change-to", "soft", "--change-at", "0"], "expected an iteration in 1..12"),
        (["--seed", "-1"], "argument --seed: expected an integer >= 0, got -1"),
        (["--impedance", "0.1", "10", "1"], "argument --impedance: only with --controller fixed"),
        (["--controller", "fixed", "--change-to", "soft", "--change-at", "2"],
         "the fixed controller runs no tuning"),
        (["--object", "hard", "--compare"], "argument --compare: the default change is to "
         "hard, which --object already is: give --change-to and --change-at"),
        (["--compare", "--change-at", "3"], "argument --change-to/--change-at: give both"),
        (["--object", "sponge", "--change-to", "soft", "--change-at", "1"],
         "'sponge' is a flex object"),
        (["--width", "333"], "argument --width: expected an even number of pixels"),
        (["--camera", "front"], "argument --camera: unknown camera 'front'"),
        (["--bogus"], "unrecognized arguments: --bogus"),
        (["--mode", "bach"], "argument --mode: unknown mode 'bach'"),
        (["--threads", "2"], "argument --threads: only with mode='batch', got threads=2"),
        (["--fault", "spiek:load_cell:size=3"], "argument --fault: fault 'spiek:load_cell:size=3'"
                                                ": unknown fault kind 'spiek'"),
        (["--fault", "spike:load_cell:at=-1,size=3"], "Fault.at must be a finite number >= 0"),
        (["--fault", "spike"], "expected KIND:TARGET[:key=value,...]"),
        (["--object", "sponge", "--fault", "stiffness:object:size=900"],
         "argument --fault: fault 'stiffness:object:at=0,size=900': a stiffness change needs "
         "a spring object"),
        (["--fault", "sag:supply:size=30"], "a sag of 30 V must be below the 24 V supply"),
        (["--object", "tests/data/objects/foam_block.xml", "--change-to", "soft",
          "--change-at", "1"], "is a user object; only spring objects"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv, message, capsys, tmp_path):
    code = grip.main([*argv, "--out", str(tmp_path), "--no-video"])
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, "one line"
    assert err.startswith("grip.py: error: ")
    assert message in err
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == [], "nothing left in --out"


def test_unwritable_out_exits_2(tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    code = grip.main(["--out", str(blocker / "videos"), "--no-video"])
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("grip.py: error: argument --out: cannot write to")


def test_no_gl_backend_exits_2(tmp_path, monkeypatch, capsys):
    import pso_mujoco.render as render

    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(render, "probe_gl_backend", lambda name, **_: f"{name} is missing")
    code = grip.main(["--out", str(tmp_path)])
    assert code == 2
    err = capsys.readouterr().err
    assert "no off-screen GL backend works (egl: egl is missing; osmesa: osmesa is missing)" in err
    assert err.count("\n") == 1


def test_help_explains_the_flags():
    done = subprocess.run([sys.executable, SCRIPT, "--help"], capture_output=True, text=True,
                          check=False, timeout=60)
    assert done.returncode == 0
    for flag in ("--object", "--force", "--iterations", "--particles", "--seed", "--controller",
                 "--change-to", "--change-at", "--motor", "--out", "--no-video", "--width",
                 "--height", "--fps", "--summary", "--fault"):
        assert flag in done.stdout
    # The fault syntax: every kind, with its target, is documented.
    from pso_mujoco.evaluate.faults import FAULT_KINDS

    for kind, (target, _) in FAULT_KINDS.items():
        assert f"{kind}:{target}" in done.stdout
    assert "PATH.xml" in done.stdout, "user objects are documented"


def test_grip_with_faults_records_every_fault_and_recovery(tmp_path):
    code = grip.main(["--object", "hard", "--iterations", "2", "--particles", "3", "--no-video",
                      "--out", str(tmp_path), "--fault", "spike:load_cell:cycle=1,at=0.5,size=20",
                      "--fault", "remove:object:cycle=2,at=0,duration=1"])
    assert code == 0
    data = json.loads((tmp_path / "hard.json").read_text())
    _check_summary(data, object="hard", iterations=2)
    faults = {f["fault"]: f for f in data["faults"]}
    assert set(faults) == {"spike:load_cell:cycle=1,at=0.5,size=20",
                           "remove:object:cycle=2,at=0,duration=1"}
    assert all(f["started_s"] is not None and f["ended_s"] is not None for f in faults.values())
    assert faults["remove:object:cycle=2,at=0,duration=1"]["started_in_cycle"] == 2
    assert [r["reason"] for r in data["recoveries"]] == ["no contact"]
    assert data["recoveries"][0]["action"] == "opened"
    assert data["true_peak_force_N"] <= LOAD_CELL_RATING_N
    log = (tmp_path / "hard.log").read_text()
    for spec in faults:
        assert f"fault {spec} started at t=" in log and f"fault {spec} ended at t=" in log
    assert "scored 0: no contact; recovery: opened" in log


def test_bad_fault_leaves_no_output(tmp_path, capsys):
    out = tmp_path / "out"
    code = grip.main(["--fault", "spike:load_cell:sise=3", "--out", str(out), "--no-video"])
    assert code == 2
    assert "did you mean 'size'?" in capsys.readouterr().err
    assert not out.exists()


def test_script_parses_without_importing_mujoco():
    # The name lists come from the library's pure modules (one definition each); parsing a
    # command line must not import mujoco, which reads MUJOCO_GL on import.
    code = ("import sys; sys.argv = ['grip.py']; sys.path.insert(0, 'scripts'); import grip; "
            "args = grip.parse(['--controller', 'impedance', '--mode', 'batch', '--motor', "
            "'native']); assert 'mujoco' not in sys.modules, 'mujoco imported'; "
            "print(grip.CONTROLLER_NAMES, grip.MODE_NAMES, grip.MOTOR_NAMES)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == ("('hybrid', 'impedance', 'fixed', 'pi', 'time-optimal') "
                                   "('online', 'batch') "
                                   "('callback', 'native')")
    assert math.isclose(grip.LOAD_CELL_RATING_N, 147.09975)


def test_the_tuner_flag_and_pm_grip_share_one_validation(tmp_path):
    """--tuner and pso_mujoco.grip(tuner=) are one path: JobConfig checks the name (the one
    registry, tune.tuners.TUNERS) and the tuner's population; the summary names the tuner."""
    code = grip.main(["--object", "soft", "--tuner", "random", "--iterations", "1",
                      "--particles", "2", "--no-video", "--out", str(tmp_path)])
    assert code == 0
    data = json.loads((tmp_path / "soft.json").read_text())
    assert data["tuner"] == {"name": "random", "log_space": True}
    import pso_mujoco as pm

    with pytest.raises(ValueError, match=r"^unknown tuner 'psoo': .*did you mean 'pso'\?$"):
        pm.grip(tuner="psoo")
    with pytest.raises(ValueError, match=r"^particles: the de tuner needs particles >= 4"):
        pm.grip(tuner="de", particles=3)
