"""examples/viewer.py and examples/gym_env.py (issue 22, item 6): each runs headless as
``python examples/X.py`` and exits 0; the Gymnasium wrapper keeps the dm_env contract."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXAMPLES = os.path.join(ROOT, "examples")
HEADLESS = {key: value for key, value in os.environ.items()
            if key not in ("DISPLAY", "WAYLAND_DISPLAY")} | {"MUJOCO_GL": "egl"}


def _run(name: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, os.path.join(EXAMPLES, name)], cwd=ROOT,
                          env=HEADLESS, capture_output=True, text=True, timeout=120,
                          check=False)


def _module(name: str):
    spec = importlib.util.spec_from_file_location(f"example_{name}",
                                                  os.path.join(EXAMPLES, f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_viewer_example_without_a_display_says_so_and_steps_its_loader():
    done = _run("viewer.py")
    assert done.returncode == 0, done.stderr
    first, second = done.stdout.splitlines()
    assert first.startswith("no display (DISPLAY unset)")
    # The loader's environment gripped: 0.3 s of a 10 N command, contact made.
    assert second.startswith("after 0.300 s: load cell ")
    assert float(second.split("load cell ")[1].split(" N")[0]) > 1.0


def test_viewer_loader_is_the_dm_control_environment_the_viewer_takes():
    from dm_control.rl import control

    viewer = _module("viewer")
    with viewer.loader() as env:
        assert isinstance(env, control.Environment)  # what dm_control.viewer.launch steps
        action = viewer.policy(env.reset())
        spec = env.action_spec()
        assert action.shape == spec.shape and np.all(spec.minimum <= action)
        assert np.all(action <= spec.maximum)


def test_gym_example_passes_check_env_and_grips():
    done = _run("gym_env.py")
    assert done.returncode == 0, done.stderr
    line = done.stdout.strip().splitlines()[-1]
    assert line.startswith("check_env passed; one episode: 100 steps to 1.00 s"), line
    assert 9.0 < float(line.split("load cell ")[1].split(" N")[0]) < 11.0


@pytest.fixture(scope="module")
def gym_example():
    pytest.importorskip("gymnasium")
    return _module("gym_env")


def test_gym_wrapper_spaces_come_from_the_dm_env_specs(gym_example):
    from pso_mujoco.env import load

    env = gym_example.GripperGymEnv(object="nominal", action="voltage")
    with load(object="nominal", action="voltage", random=0) as reference:
        spec = reference.action_spec()
        assert np.array_equal(env.action_space.low, spec.minimum)
        assert np.array_equal(env.action_space.high, spec.maximum)
        assert env.action_space.high[0] == 24.0  # V, the supply
        assert set(env.observation_space.spaces) == set(reference.observation_spec())
    env.close()
    env.close()  # twice: allowed


def test_gym_reset_seed_is_the_numpy_generator_of_that_seed(gym_example):
    from pso_mujoco.env import load

    env = gym_example.GripperGymEnv(object="nominal", action="voltage", time_limit=0.05,
                                    control_timestep=0.01)
    first, _ = env.reset(seed=3)
    again, _ = env.reset(seed=3)
    other, _ = env.reset(seed=4)
    assert first["jaw_position"][0] == again["jaw_position"][0]
    assert first["jaw_position"][0] != other["jaw_position"][0]
    # gymnasium seeds PCG64 from SeedSequence(seed), as numpy's default_rng(seed) does: the
    # dm_control environment loaded with that Generator starts the jaw at the same travel.
    with load(object="nominal", action="voltage", random=np.random.default_rng(3)) as ref:
        assert ref.reset().observation["jaw_position"][0] == first["jaw_position"][0]
    env.reset(seed=3)
    results = [env.step(np.array([0.0])) for _ in range(5)]  # 5 × 10 ms = the time limit
    assert [r[3] for r in results] == [False] * 4 + [True]  # truncated at the time limit
    assert not any(r[2] for r in results)
    assert all(isinstance(r[1], float) and 0.0 <= r[1] <= 1.0 for r in results)
    env.close()


def test_gym_terminated_when_the_task_ends_the_episode(gym_example):
    from pso_mujoco.env import GripTaskConfig

    env = gym_example.GripperGymEnv(object="nominal", action="force", control_timestep=0.01,
                                    task=GripTaskConfig(force_limit=12.0))
    env.reset(seed=0)
    for _ in range(300):
        obs, _, terminated, truncated, info = env.step(np.array([20.0]))  # over the limit
        if terminated or truncated:
            break
    assert terminated and not truncated and info["discount"] == 0.0
    assert obs["contact_force"][0] > 12.0
    env.close()
