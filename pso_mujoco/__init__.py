"""pso_mujoco: a MuJoCo testbed for the PSO-based adaptive hybrid force controller.

The plant is a lead-screw gripper driven by the PMDC motor of Table I of the
paper (``shared/paper``); see the README for the physics and the controller.
"""

__version__ = "0.1.0"
