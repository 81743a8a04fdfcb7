"""The newcomer's path (issue 12): traps a new user fell into, and the compare command."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from pso_mujoco.job import JobConfig, run_job
from pso_mujoco.model.params import DEFAULT_DRIVE, TABLE_I
from pso_mujoco.outputs import write_outputs

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "scripts", "grip.py")


def _grip(*argv: str, env: dict | None = None, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, SCRIPT, *argv], capture_output=True, text=True,
                          cwd=ROOT, env=env, check=False, **kwargs)


def test_unknown_mujoco_gl_is_one_line_and_exit_2(tmp_path):
    out = tmp_path / "out"
    for video in ([], ["--no-video"]):  # mujoco reads MUJOCO_GL on import, video or not
        done = _grip("--out", str(out), *video, env=dict(os.environ, MUJOCO_GL="bogus"))
        assert done.returncode == 2, done.stderr
        assert done.stderr.count("\n") == 1 and "Traceback" not in done.stderr
        assert "MUJOCO_GL: unknown backend 'bogus'" in done.stderr
        assert not out.exists() or list(out.iterdir()) == []


def test_ctrl_c_during_tuning_keeps_the_log_and_writes_nothing_else(tmp_path):
    out = tmp_path / "out"
    process = subprocess.Popen(
        [sys.executable, SCRIPT, "--object", "nominal", "--iterations", "12", "--particles",
         "6", "--no-video", "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, env=dict(os.environ, MUJOCO_GL="egl"),
        # A background job (CI runs us as one) inherits SIGINT ignored, and Python then
        # installs no KeyboardInterrupt: give the child the terminal's default, as Ctrl-C has.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    log = out / "nominal.log"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:  # interrupt once the first iteration is logged
        if log.exists() and "iteration 1:" in log.read_text():
            break
        time.sleep(0.1)
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr
    last = stderr.strip().splitlines()[-1]
    assert last.startswith("grip.py: interrupted after ") and "of 12 iterations" in last
    assert sorted(os.listdir(out)) == ["nominal.log"], "no partial summary, figure or video"
    assert "interrupted after" in log.read_text()


def test_write_outputs_creates_its_folder(tmp_path):
    result = run_job(JobConfig(object="hard", controller="fixed", final_hold=0.3))
    folder = tmp_path / "not" / "yet"
    data = write_outputs(result, out_dir=str(folder), video=False)
    assert os.path.isfile(data["figure"]) and data["video"] is None
    assert json.loads((folder / "hard.json").read_text())["controller"] == "fixed"


def test_compare_writes_one_figure_video_and_summary(tmp_path):
    done = _grip("--object", "nominal", "--change-to", "soft", "--change-at", "2",
                 "--iterations", "3", "--particles", "3", "--compare", "--out", str(tmp_path),
                 "--width", "320", "--height", "180", "--fps", "10",
                 env=dict(os.environ, MUJOCO_GL="egl"))
    assert done.returncode == 0, done.stderr
    data = json.loads((tmp_path / "nominal-to-soft-compare.json").read_text())
    assert data["change"]["to"] == "soft" and data["change"]["at_iteration"] == 2
    adaptive, frozen = data["adaptive"], data["non_adaptive"]
    # The same seed: identical before the change; the non-adaptive keeps its gains after.
    assert adaptive["best_ise_per_iteration"][0] == frozen["best_ise_per_iteration"][0]
    speed = DEFAULT_DRIVE.jaw_speed(TABLE_I)  # m/s, the jaw's top speed at 24 V
    assert speed == pytest.approx(0.0466, abs=1e-4)
    assert data["speed_limited_floor_N2s"] == pytest.approx(2.0**3 / (3 * 200.0 * speed),
                                                            rel=1e-12)
    assert data["speed_limited_floor_N2s"] == pytest.approx(0.286, abs=5e-4)  # the issue's
    for run in (adaptive, frozen):
        assert run["final"]["object"] == "soft"
        assert run["final"]["ise"] >= data["speed_limited_floor_N2s"] * 0.999
    # The console's lines: the final grip's ratio to the floor (the figure's headline is the
    # same number, outputs.compare_line) and the settle time in ms, not 1.2839999999696374 s.
    floor = data["speed_limited_floor_N2s"]
    for label, run in (("adaptive", adaptive), ("non-adaptive (frozen)", frozen)):
        line = next(line for line in done.stdout.splitlines() if line.strip().startswith(label))
        assert f"({run['final']['ise'] / floor:.2f}× the floor)" in line, line
        settle = run["final"]["settle_time_s"]
        assert line.endswith("not settled" if settle is None else f"settle {settle:.3f} s")
    assert os.path.getsize(data["figure"]) > 10_000
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(data["video"])
    meta = next(reader)
    frames = [np.frombuffer(frame, dtype=np.uint8) for frame in reader]
    assert meta["size"] == (320, 180) and len(frames) > 10
    log = (tmp_path / "nominal-to-soft-compare.log").read_text()
    frozen_line = next(line for line in log.splitlines() if "tuning stops (non-adaptive)" in line)
    best = frozen["best"]
    assert frozen_line.endswith(f"m={best['m']:.4g} b={best['b']:.4g} k={best['k']:.4g}")


def test_bench_quick_is_a_smoke_run_without_verdicts():
    from pso_mujoco.benchmark import targets

    swarm = {"us_per_sim_step": 9.0, "rollout_us_per_sim_step": 1.0}
    tuned = {"wall_s": 99.0, "limit_s": 1.0}
    results = {"online": {"realtime_factor": 5.0, "over_rollout": 5.0},
               "batch": {"1": swarm, "2": swarm, "particles": 4},
               "rollout": {"1": {"us_per_sim_step": 1.0}, "2": {"us_per_sim_step": 1.0}},
               "tuning": {"particles": 4, "iterations": 2, "online": tuned, "batch_1": tuned,
                          "batch_2": tuned},
               "lti_peer": {"available": True, "wall_s": 9.9, "particles": 4, "iterations": 2}}
    full = targets(results)
    assert [row["pass"] for row in full] == [False] * 9 + [None]  # every figure misses
    assert any("paper-size tuning (4×2)" in row["target"] for row in full)
    assert full[-1]["reported"] and full[-1]["measured"] == "10.0x / 10.0x / 10.0x"
    smoke = targets(results, quick=True)
    assert [row["pass"] for row in smoke] == [None] * 10
    assert not any("paper-size" in row["target"] for row in smoke)
    # without the bench extra the peer's row says so, never a number
    results["lti_peer"] = {"available": False, "reason": "not installed"}
    assert targets(results)[-1]["measured"] == "not installed (pip install -e '.[bench]')"
