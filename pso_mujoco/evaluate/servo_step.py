"""The closed inner loop's step, simulated in MuJoCo (issue 21).

The plant's position servo (the hybrid controller in position mode, inside the physics
step as every evaluator runs it) holds the jaw in free motion and is given a set-point
step; the encoder angle it reads at each tick is the response. :func:`servo_step` runs it;
:func:`~pso_mujoco.control.servo.fit_dominant` measures the dominant pole from it, to be
compared with the design's (tests/test_servo.py, ``scripts/plant.py check --measure``).
"""

from __future__ import annotations

import numpy as np

from pso_mujoco.control.controller import ControllerConfig, ScalarHybridForceController
from pso_mujoco.control.servo import ServoDesign
from pso_mujoco.evaluate.online import InStepControl
from pso_mujoco.model.plant import Plant
from pso_mujoco.model.scene import set_jaw_travel

__all__ = ["servo_step"]


class _Hold:
    """A runner for InStepControl: the controller in position mode, no grip cycle."""

    command = 0.0
    phase = 0

    def __init__(self, controller: ScalarHybridForceController) -> None:
        self.controller = controller
        self.angles: list[float] = []

    def tick(self, force: float, angle: float) -> float:
        self.angles.append(angle)
        return self.controller.update(0.0, 0.0, angle)


def servo_step(scene_options: dict, design: ServoDesign, *, step: float | None = None,
               duration: float | None = None, start: float = 0.003
               ) -> tuple[np.ndarray, np.ndarray, float]:
    """(t s from the step, θ − θ_0 rad at each tick, the step in m) of the servo given a
    set-point step from rest at ``start`` m of travel (free motion: the objects' faces are
    at 10 mm). ``step`` defaults to a fifth of the servo's linear range (it stays linear);
    ``duration`` to ten time constants 1/(ζωn) of the dominant pole."""
    step = 0.2 * design.linear_range if step is None else step
    pole = design.dominant
    duration = 10.0 / -pole.real if duration is None else duration
    config = ControllerConfig(kp=design.kp, kd=design.kd,
                              control_period=design.control_period,
                              supply_voltage=scene_options["drive"].supply_voltage,
                              force_limit=1e9, force_rate_bound=float("inf"))
    with Plant.make(object="soft", **scene_options) as plant:
        set_jaw_travel(plant.model, plant.data, start)
        import mujoco

        mujoco.mj_forward(plant.model, plant.data)
        controller = ScalarHybridForceController(gear=plant.gear, config=config)
        angle0 = plant.rotor_angle
        controller.reset(angle0)
        controller.force_mode = False
        controller.position_target = start + step
        runner = _Hold(controller)
        with InStepControl(plant, runner=runner) as control:
            ticks = int(round(duration / design.control_period))
            control.step(ticks * control.ratio)
    angles = np.asarray(runner.angles) - angle0
    return np.arange(len(angles)) * design.control_period, angles, step
