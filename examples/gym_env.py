"""A Gymnasium wrapper of the dm_control environment (pip install -e '.[gym]').

``GripperGymEnv`` wraps ``pso_mujoco.env.load(...)``: its spaces come from the dm_env
specs (the action's BoundedArray -> Box, each observation Array -> a Box in a Dict),
``reset(seed=...)`` seeds the task's one numpy Generator (the initial jaw travel), and
``step`` returns (obs, reward, terminated, truncated, info): terminated when the task ends
the episode (discount 0: the load cell's rating exceeded), truncated at the time limit.
Run, it passes ``gymnasium.utils.env_checker.check_env`` and grips once with a 10 N command.
"""

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pso_mujoco.env import load


def _box(spec) -> spaces.Box:
    low = getattr(spec, "minimum", -np.inf)
    high = getattr(spec, "maximum", np.inf)
    return spaces.Box(low=np.broadcast_to(low, spec.shape).astype(spec.dtype),
                      high=np.broadcast_to(high, spec.shape).astype(spec.dtype),
                      shape=spec.shape, dtype=spec.dtype)


class GripperGymEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, render_mode=None, **load_kwargs):
        # One bit generator, shared by the task (its initial travel) and self.np_random.
        self._bits = np.random.PCG64()
        self._np_random = np.random.Generator(self._bits)
        self._env = load(random=self._np_random, **load_kwargs)
        self.action_space = _box(self._env.action_spec())
        self.observation_space = spaces.Dict(
            {name: _box(spec) for name, spec in self._env.observation_spec().items()})
        self.render_mode = render_mode

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None:  # gymnasium's seeding, into the generator the task draws from
            self._bits.state = self.np_random.bit_generator.state
            self._np_random = np.random.Generator(self._bits)
        return self._obs(self._env.reset().observation), {}

    def step(self, action):
        timestep = self._env.step(np.asarray(action, dtype=np.float64))
        ended = timestep.last()
        terminated = bool(ended and timestep.discount == 0.0)
        info = {"discount": float(timestep.discount), "time_s": self._env.physics.time()}
        return (self._obs(timestep.observation), float(timestep.reward), terminated,
                bool(ended and not terminated), info)

    def render(self):
        if self.render_mode == "rgb_array":
            return self._env.physics.render(height=240, width=320, camera_id="overview")
        return None

    def close(self):
        self._env.close()  # idempotent: removes the MuJoCo callbacks

    @staticmethod
    def _obs(observation) -> dict:
        return {name: np.array(value, dtype=np.float64) for name, value in observation.items()}


gym.register(id="pso_mujoco/Grip-v0", entry_point=GripperGymEnv, disable_env_checker=True)

if __name__ == "__main__":
    from gymnasium.utils.env_checker import check_env

    options = {"action": "force", "object": "nominal", "control_timestep": 0.01,
               "time_limit": 1.0}
    with_spec = gym.make("pso_mujoco/Grip-v0", render_mode="rgb_array", **options)
    check_env(with_spec.unwrapped)  # the spec: reset-seed determinism and render modes too
    with_spec.close()
    env = gym.make("pso_mujoco/Grip-v0", **options)
    obs, _ = env.reset(seed=0)
    total, steps, done = 0.0, 0, False
    while not done:
        obs, reward, terminated, truncated, info = env.step(np.array([10.0]))  # 10 N command
        total, steps, done = total + reward, steps + 1, terminated or truncated
    force = float(obs["contact_force"][0])
    assert math.isfinite(total) and truncated and not terminated
    print(f"check_env passed; one episode: {steps} steps to {info['time_s']:.2f} s, return "
          f"{total:.1f} of {steps}, load cell {force:.2f} N at the end")
    env.close()
