"""A toy plant in pure numpy, for exercising studies fast: the hybrid controller on an
integrator, θ̇ = K0·V, F = K·(θ − θc)⁺.

:class:`ToyRig` is an :class:`~pso_mujoco.evaluate.protocol.Evaluator` written as a user's
rig driver would be (``tests/test_protocols.py`` has the same one): the project's scalar
controller (any law) and cycle runner around its own plant, so it has the same grip
cycles, guards, force limit and metrics as the MuJoCo evaluators, at a few milliseconds
a cycle. The study runner runs it as ``plant="toy"``: its tests, and the runner's
throughput and overhead measurements, use it where MuJoCo's physics would only add time.
It grips a spring object's stiffness in N/rad (gear 1); it has no sensor model and no
faults. Imports no mujoco.
"""

from __future__ import annotations

import math

from pso_mujoco.control.controller import (
    ControllerConfig,
    ScalarHybridForceController,
    force_rise_bound,
)
from pso_mujoco.control.cycle import GripCycle, ScalarGripCycleRunner
from pso_mujoco.control.impedance import Impedance
from pso_mujoco.control.protocol import ControlLaw
from pso_mujoco.control.types import CycleResult, Recovery, Trace, cycle_failure
from pso_mujoco.evaluate.metrics import speed_limited_floor
from pso_mujoco.model.params import OBJECTS, ObjectParams

__all__ = ["ToyRig"]


class ToyRig:
    """The hybrid controller (any law) on θ̇ = K0·V, F = K·(θ − θc)⁺ (module doc)."""

    K0 = 0.5  # rad/(V·s)
    CONTACT = 0.05  # rad from the open position to the contact point
    SUPPLY = 3.0  # V

    def __init__(self, *, stiffness: float = 1000.0, law: ControlLaw = Impedance(),
                 bang_bang: bool = True) -> None:
        # The load-cell plausibility bound of this plant: F rises at most K·K0·V per second,
        # for the stiffest object it can be given (no pad).
        stiffest = max([float(stiffness)] + [obj.stiffness for obj in OBJECTS.values()
                                             if obj.kind == "spring"])
        bound = force_rise_bound(stiffest, 0.0, self.K0 * self.SUPPLY,
                                 ControllerConfig.control_period)
        self.controller_config = ControllerConfig(supply_voltage=self.SUPPLY, kp=30.0, kd=0.0,
                                                  bang_bang=bang_bang, force_rate_bound=bound)
        self.cycle = GripCycle(open_position=0.0)
        self.controller = ScalarHybridForceController(config=self.controller_config, gear=1.0,
                                                      law=law)
        self.parameters = self.controller.parameters
        self.runner = ScalarGripCycleRunner(cycle=self.cycle, controller=self.controller)
        self.stiffness = float(stiffness)
        self.theta = 0.0
        self._time = 0.0
        self.recoveries: list[Recovery] = []
        self._trace: Trace | None = None

    @classmethod
    def floor(cls, stiffness: float, band: float = 2.0) -> float:
        """N²·s: the rig's speed-limited floor, e0³/(3 K K0 V)."""
        return speed_limited_floor(stiffness=stiffness, band=band, jaw_speed=cls.K0 * cls.SUPPLY)

    @property
    def time(self) -> float:
        return self._time

    def set_object(self, obj: ObjectParams) -> None:
        self.stiffness = obj.stiffness
        self.controller.rearm()  # the force steps with K: accepted as it is

    def record(self, capacity: int | None) -> Trace | None:
        self._trace = None if capacity is None else Trace(capacity)
        return self._trace

    def run_cycles(self, params) -> list[CycleResult]:
        return [self._cycle(item) for item in params]

    def _cycle(self, params) -> CycleResult:
        h = self.controller_config.control_period
        controller, runner = self.controller, self.runner
        controller.clear_trip()
        controller.set_params(params.as_tuple())
        start = self._time
        runner.start()
        while not runner.done and self._time - start < self.cycle.max_duration:
            force = self.stiffness * max(self.theta - self.CONTACT, 0.0)
            voltage = runner.tick(force, self.theta)
            if self._trace is not None:
                self._trace.append(self._time, force, runner.command, voltage, self.theta,
                                   controller.in_band, runner.phase, math.nan, math.nan)
            self.theta += h * self.K0 * voltage
            self._time += h
        metrics = runner.metrics()
        failed = cycle_failure(supervisor="" if runner.done else "cycle did not finish",
                               tripped=bool(metrics.tripped[0]))
        return CycleResult.from_metrics(metrics, params=params, failed=failed,
                                        start_time=start, duration=self._time - start)
