"""The gripper environment in an interactive viewer.

``pso_mujoco.env.load`` returns a ``dm_control.rl.control.Environment``, so dm_control's
viewer applies: ``dm_control.viewer.launch(environment_loader=loader, policy=policy)``
resets it through the loader (Backspace reloads) and steps it with the policy, reward and
all. ``--mujoco`` opens MuJoCo's own viewer instead, ``mujoco.viewer.launch(loader=...)``
with the environment's MjModel and MjData: the raw physics (the motor and the in-step
controller's callbacks still run in mj_step), without the task or the policy.

Without a display it says so in one line and steps the same loader's environment with
the policy for a few steps instead.
"""

import os
import sys

import numpy as np

HAS_DISPLAY = sys.platform in ("darwin", "win32") or bool(
    os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
if HAS_DISPLAY:
    os.environ["MUJOCO_GL"] = "glfw"  # the viewers draw in a window: before mujoco loads

from pso_mujoco.env import load  # noqa: E402 (MUJOCO_GL first)


def loader():
    """A fresh environment: the hybrid controller in the step, commanded in newtons."""
    return load(object="nominal", action="force", random=np.random.default_rng(0))


def policy(timestep):
    """Close on the object with a 10 N command (the paper's test command)."""
    return np.array([10.0])


def main(argv):
    if not HAS_DISPLAY:
        print("no display (DISPLAY unset): stepping the viewer's environment headless instead")
        with loader() as env:
            timestep = env.reset()
            for _ in range(300):  # 0.3 s at the controller's 1 ms
                timestep = env.step(policy(timestep))
            force = timestep.observation["contact_force"][0]
            print(f"after {env.physics.time():.3f} s: load cell {force:.2f} N, reward "
                  f"{timestep.reward:.3f}")
        return 0
    if "--mujoco" in argv:
        import mujoco.viewer

        env = loader()
        env.reset()
        # The environment's own MjModel and MjData: its callbacks are keyed on them.
        mujoco.viewer.launch(loader=lambda: (env.physics.model.ptr, env.physics.data.ptr))
        env.close()
        return 0
    from dm_control import viewer

    viewer.launch(environment_loader=loader, policy=policy)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
