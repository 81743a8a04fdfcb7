"""The controller inside the physics step: ``mjcb_control`` with sample-and-hold.

MuJoCo calls ``mjcb_control`` at every physics step, before it computes the
step's actuation. Every ``control_period / timestep`` steps the handler
samples the load cell and encoder from ``d.sensordata`` (which MuJoCo filled at
the previous step: a one-physics-step sampling delay, 0.5 ms, like a real
sampler), runs one controller tick and writes the voltage to ``d.ctrl``; in
between the voltage is held. ``with InStepControl(plant, tick=...)`` installs
the handler for exactly the block, for that plant's ``MjData`` only.

The runner is anything with ``tick(force, angle) -> voltage`` on floats, a
``command`` (N) and a ``controller`` with ``in_band``: a
:class:`~pso_mujoco.cycle.ScalarGripCycleRunner`, for instance. The handler
is the per-step hot path, so it touches only floats and preallocated views.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from typing import Protocol

import mujoco
import numpy as np

from pso_mujoco import callbacks
from pso_mujoco.control import ControllerConfig, ScalarHybridForceController
from pso_mujoco.cycle import GripCycle, ScalarGripCycleRunner
from pso_mujoco.plant import NAMES, Plant
from pso_mujoco.sensors import ScalarSensors, SensorModel
from pso_mujoco.tuner import CycleResult, ImpedanceParams

__all__ = ["InStepControl", "InStepEvaluator", "Trace"]



class Runner(Protocol):
    command: float
    controller: ScalarHybridForceController

    def tick(self, force: float, angle: float) -> float: ...


class Trace:
    """A bounded recording of control ticks (preallocated; stops when full)."""

    FIELDS = ("t", "force", "command", "voltage", "angle", "in_band")

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity!r}")
        self._rows = np.zeros((capacity, len(self.FIELDS)))
        self.size = 0

    def append(self, *values: float) -> None:
        if self.size < len(self._rows):
            self._rows[self.size] = values
            self.size += 1

    @property
    def full(self) -> bool:
        return self.size == len(self._rows)

    def clear(self) -> None:
        self.size = 0

    def column(self, name: str) -> np.ndarray:
        return self._rows[: self.size, self.FIELDS.index(name)].copy()


class InStepControl:
    """Runs ``runner.tick`` inside mj_step at the controller's period."""

    def __init__(self, plant: Plant, *, runner: Runner, sensors: SensorModel = SensorModel(),
                 rng: np.random.Generator | None = None) -> None:
        control_period = runner.controller.config.control_period
        ratio = control_period / plant.timestep
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(
                f"control_period must be a whole number of physics steps ({plant.timestep} s), "
                f"got {control_period!r} s"
            )
        self.plant = plant
        self.ratio = int(round(ratio))
        self.runner = runner
        self.sensors = ScalarSensors(model=sensors, period=control_period, rng=rng)
        self.trace: Trace | None = None
        m = plant.model
        self._force_adr = int(m.sensor_adr[m.sensor(NAMES.load_cell).id])
        self._angle_adr = int(m.sensor_adr[m.sensor(NAMES.encoder).id])
        self._motor = int(m.actuator(NAMES.motor).id)
        self._sample = self.sensors.sample if not sensors.is_ideal else None
        self._countdown = 0
        self._stack: contextlib.ExitStack | None = None

    def __enter__(self) -> InStepControl:
        if not self.plant.active:
            raise RuntimeError("enter the Plant ('with plant:') before its InStepControl")
        stack = contextlib.ExitStack()
        stack.enter_context(callbacks.control_owner(self.plant.data, self._control))
        self._stack = stack
        self._countdown = 0
        return self

    def __exit__(self, *exc) -> None:
        stack, self._stack = self._stack, None
        if stack is not None:
            stack.close()

    def record(self, capacity: int) -> Trace:
        """Start recording every control tick into a new bounded trace."""
        self.trace = Trace(capacity)
        return self.trace

    def _control(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        if self._countdown:
            self._countdown -= 1
            return
        self._countdown = self.ratio - 1
        sensordata = d.sensordata
        force = float(sensordata[self._force_adr])
        angle = float(sensordata[self._angle_adr])
        if self._sample is not None:
            force, angle = self._sample(force, angle)
        runner = self.runner
        voltage = runner.tick(force, angle)
        d.ctrl[self._motor] = voltage
        trace = self.trace
        if trace is not None:
            trace.append(d.time, force, runner.command, voltage, angle,
                         runner.controller.in_band)


class InStepEvaluator:
    """Grip cycles on a running MuJoCo plant, with the controller inside the step.

    ``with InStepEvaluator(plant=plant, rng=rng) as evaluator:`` installs the
    controller as ``mjcb_control`` (inside the plant's own ``with`` block).
    """

    def __init__(self, *, plant: Plant, rng: np.random.Generator | None = None,
                 controller: ControllerConfig | None = None, cycle: GripCycle = GripCycle(),
                 sensors: SensorModel = SensorModel(), check_every: float = 0.01) -> None:
        self.plant = plant
        self.cycle = cycle
        drive = plant.config.drive
        config = controller or ControllerConfig(supply_voltage=drive.supply_voltage,
                                                gear=drive.gear)
        self.controller = ScalarHybridForceController(config=config)
        self.runner = ScalarGripCycleRunner(cycle=cycle, controller=self.controller)
        self.control = InStepControl(plant, runner=self.runner, sensors=sensors, rng=rng)
        # Steps between checks for the end of the cycle (and calls of ``observe``).
        self._chunk = max(1, int(round(check_every / plant.timestep)))
        self._max_cycle_time = cycle.open_timeout + cycle.close_timeout + cycle.hold_time + 1.0
        self.cycles_run = 0

    def __enter__(self) -> InStepEvaluator:
        self.control.__enter__()
        self.controller.reset(self.plant.rotor_angle)
        return self

    def __exit__(self, *exc) -> None:
        self.control.__exit__(*exc)

    @property
    def time(self) -> float:
        return self.plant.time

    def run_cycle(self, params: ImpedanceParams, *,
                  observe: Callable[[], None] | None = None) -> CycleResult:
        """One grip cycle with ``params`` on the running plant.

        ``observe()`` is called every ``check_every`` seconds of simulation (to take
        video frames, for instance).
        """
        if self.control._stack is None:
            raise RuntimeError("run_cycle() outside 'with InStepEvaluator(...)'")
        plant, runner = self.plant, self.runner
        self.controller.clear_trip()
        self.controller.set_impedance(params.m, params.b, params.k)
        warnings_before = _warning_count(plant.data)
        start = plant.time
        runner.start()
        failed = ""
        while not runner.done:
            plant.step(self._chunk)
            if observe is not None:
                observe()
            if plant.time - start > self._max_cycle_time:
                failed = "cycle did not finish"
                break
        if not (np.all(np.isfinite(plant.data.qpos)) and np.all(np.isfinite(plant.data.act))):
            failed = "non-finite state"
        elif _warning_count(plant.data) > warnings_before:
            failed = "MuJoCo warning"
        metrics = runner.metrics()
        tripped = bool(metrics.tripped[0])
        if tripped:
            failed = "force limit"
        self.cycles_run += 1
        return CycleResult.from_metrics(metrics, params=params, failed=failed, start_time=start,
                                        duration=plant.time - start)


def _warning_count(data: mujoco.MjData) -> int:
    return int(sum(w.number for w in data.warning))
