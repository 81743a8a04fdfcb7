"""The controller inside the physics step: ``mjcb_control`` with sample-and-hold.

MuJoCo calls ``mjcb_control`` at every physics step, before it computes the
step's actuation. Every ``control_period / timestep`` steps the handler
samples the load cell and encoder from ``d.sensordata`` (MuJoCo has filled the
position sensors for the present state, so the encoder is current; the load cell
holds the previous step's value, the force of the step that ends at the present
state: docs/physics.md, "Sensors", tests/test_sensor_timing.py), runs one controller tick
and writes the voltage to ``d.ctrl``; in between the voltage is held.
``with InStepControl(plant, tick=...)`` installs the handler for exactly the block, for
that plant's ``MjData`` only.

The runner is anything with ``tick(force, angle) -> voltage`` on floats, a
``command`` (N) and a ``controller`` with ``in_band``: a
:class:`~pso_mujoco.control.cycle.ScalarGripCycleRunner`, for instance. The handler
is the per-step hot path, so it touches only floats and preallocated views.
With a :class:`~pso_mujoco.evaluate.faults.FaultInjector` a second handler runs instead,
which passes the readings through the faults and clamps the voltage to a
sagging supply; without faults that handler is never installed (no cost).

**Safe recovery** (:class:`InStepEvaluator`). A cycle fails (fitness 0, cost inf)
on a force-limit trip, a non-finite reading or state, a MuJoCo warning (bad
qacc: MuJoCo resets the data itself), a MuJoCo error, the runner's travel
guards (no contact, travel end) or the supervisor's own look at the true jaw
travel every ``check_every`` seconds (past the end stop less
:data:`~pso_mujoco.model.params.JAW_END_MARGIN`: "travel end"). After a failed cycle
the evaluator brings the plant back to a safe open state: a non-finite state is
reset (:meth:`Plant.reset_open`: jaw open, zero current, the clock kept), then
the servo opens the jaw to the cycle's open position and the drive is cut
(0 V). Each recovery is a :class:`Recovery` in ``evaluator.recoveries``, and
learning goes on with the next cycle.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Protocol

import mujoco
import numpy as np

from pso_mujoco.control import ControlLaw, ControllerConfig, Impedance, ScalarHybridForceController
from pso_mujoco.control.cycle import GripCycle, Phase, ScalarGripCycleRunner
from pso_mujoco.control.sensors import ScalarSensors, SensorModel
from pso_mujoco.control.types import (
    CycleResult,
    Params,
    Recovery,
    Trace,
    control_steps,
    cycle_failure,
)
from pso_mujoco.evaluate import native_control
from pso_mujoco.evaluate.faults import FaultInjector, objects_seen
from pso_mujoco.model import callbacks
from pso_mujoco.model.params import JAW_END_MARGIN, ObjectParams
from pso_mujoco.model.plant import NAMES, Plant
from pso_mujoco.model.scene import current_address

__all__ = ["InStepControl", "InStepEvaluator", "guarded_cycle"]


class Runner(Protocol):
    """What InStepControl ticks: the cycle runner, or anything with these members."""

    command: float  # N, the force command of the tick
    phase: int  # the cycle's Phase (recorded in the trace)
    controller: ScalarHybridForceController

    def tick(self, force: float, angle: float) -> float: ...


class InStepControl(callbacks.CallbackScope):
    """Runs ``runner.tick`` inside mj_step at the controller's period."""

    def __init__(self, plant: Plant, *, runner: Runner, sensors: SensorModel = SensorModel(),
                 rng: np.random.Generator | None = None,
                 faults: FaultInjector | None = None) -> None:
        control_period = runner.controller.config.control_period
        self.plant = plant
        self.ratio = control_steps(control_period, plant.timestep)
        self.runner = runner
        self.sensors = ScalarSensors(model=sensors, period=control_period, rng=rng)
        self.trace: Trace | None = None
        m = plant.model
        self._force_adr = int(m.sensor_adr[m.sensor(NAMES.load_cell).id])
        self._angle_adr = int(m.sensor_adr[m.sensor(NAMES.encoder).id])
        self._motor = int(m.actuator(NAMES.motor).id)
        self._current_adr = current_address(m, self._motor)  # the (last) activation
        self._travel_adr = int(m.jnt_qposadr[m.joint(NAMES.carriage).id])
        self._sample = self.sensors.sample if not sensors.is_ideal else None
        self._countdown = 0
        if faults is not None and not isinstance(faults, FaultInjector):
            raise TypeError(f"faults must be a FaultInjector, got {faults!r}")
        self.faults = faults if faults else None
        self._handler = self._control
        if self.faults is not None:
            self.faults.bind(plant, control_period=control_period,
                             supply_voltage=runner.controller.config.supply_voltage,
                             encoder_counts=sensors.encoder_counts)
            self._handler = self._control_with_faults

    def __enter__(self) -> InStepControl:
        if not self.plant.active:
            raise RuntimeError("enter the Plant ('with plant:') before its InStepControl")
        stack = contextlib.ExitStack()
        stack.enter_context(callbacks.control_owner(self.plant.data, self._handler))
        self._open(stack)
        self._countdown = 0
        return self

    def record(self, capacity: int | None) -> Trace | None:
        """Record every control tick into a new bounded trace (None: stop recording)."""
        self.trace = None if capacity is None else Trace(capacity)
        return self.trace

    def step(self, n: int) -> None:
        """Advance the plant ``n`` physics steps (the controller ticking inside them)."""
        self.plant.step(n)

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
        if self.trace is not None:
            self._record(d, force, angle, voltage)

    def _record(self, d: mujoco.MjData, force: float, angle: float, voltage: float) -> None:
        """One trace row: what the controller read and wrote, the phase, the true state."""
        runner = self.runner
        self.trace.append(d.time, force, runner.command, voltage, angle,
                          runner.controller.in_band, runner.phase, d.act[self._current_adr],
                          d.qpos[self._travel_adr])

    def _control_with_faults(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        """:meth:`_control` with the faults between the sensors and the controller."""
        if self._countdown:
            self._countdown -= 1
            return
        self._countdown = self.ratio - 1
        sensordata = d.sensordata
        true_force = force = float(sensordata[self._force_adr])
        angle = float(sensordata[self._angle_adr])
        if self._sample is not None:
            force, angle = self._sample(force, angle)
        faults = self.faults
        force, angle = faults.apply(d.time, force, angle, true_force, d)
        runner = self.runner
        voltage = runner.tick(force, angle)
        limit = faults.supply_limit  # a sagging supply cannot give what the controller asks
        voltage = limit if voltage > limit else (-limit if voltage < -limit else voltage)
        d.ctrl[self._motor] = voltage
        if self.trace is not None:
            self._record(d, force, angle, voltage)


def guarded_cycle(cycle: GripCycle, plant: Plant) -> GripCycle:
    """``cycle`` with the travel guards set from ``plant`` where it leaves them None.

    max_travel: the carriage's end stop less JAW_END_MARGIN. search_travel: the
    jaw's contact travel plus the object's max compression (capped at
    max_travel; max_travel alone if the object declares no max compression).
    """
    max_travel = cycle.max_travel
    if max_travel is None:
        max_travel = plant.jaw_range[1] - JAW_END_MARGIN
    search = cycle.search_travel
    if search is None:
        compression = plant.config.object.max_compression
        search = (min(plant.contact_travel + compression, max_travel)
                  if math.isfinite(compression) else max_travel)
    return dataclasses.replace(cycle, max_travel=max_travel, search_travel=search)


class InStepEvaluator:
    """Grip cycles on a running MuJoCo plant, with the controller inside the step.

    The online :class:`~pso_mujoco.evaluate.protocol.Evaluator`: the cycles of
    :meth:`run_cycles` run one after another on the same plant, each opening the jaw
    from wherever the last one left it. ``with InStepEvaluator(plant=plant, rng=rng) as
    evaluator:`` installs the controller as ``mjcb_control`` (inside the plant's own
    ``with`` block). ``law``: the control law inside the band (default: the indirect
    impedance); the controller's gear is the compiled model's actuator gear.
    ``faults``: a :class:`~pso_mujoco.evaluate.faults.FaultInjector` to apply (None: none).
    ``guard``: set the cycle's travel guards from the plant (:func:`guarded_cycle`).
    A failed cycle is followed by a safe recovery (module docstring).

    ``control_code``: "auto" runs the controller and the cycle in C
    (:mod:`~pso_mujoco.evaluate.native_control`) where that covers the configuration (the
    paper's Impedance law, ideal sensors, no faults, a plant with room in its userdata)
    and the library builds, else the Python reference; "c" insists, "python" forces the
    reference. :attr:`control_code` says which runs, :attr:`control_code_reason` why auto
    fell back (None if it did not). The two give the same results bit for bit.
    """

    def __init__(self, *, plant: Plant, rng: np.random.Generator | None = None,
                 controller: ControllerConfig | None = None, law: ControlLaw = Impedance(),
                 cycle: GripCycle = GripCycle(), sensors: SensorModel = SensorModel(),
                 check_every: float = 0.01, faults: FaultInjector | None = None,
                 guard: bool = True, control_code: str = "auto") -> None:
        if not (math.isfinite(check_every) and check_every > 0):
            raise ValueError(f"check_every must be finite and > 0 (s), got {check_every!r}")
        self.plant = plant
        self.cycle = guarded_cycle(cycle, plant) if guard else cycle
        # Servo gains from the plant's motor, ±V from its drive, the load-cell plausibility
        # bound from its jaw speed and the objects it can meet (ControllerConfig.for_plant).
        config = controller or ControllerConfig.for_plant(
            plant.config.motor_params, plant.config.drive,
            moving_mass=plant.config.moving_mass,
            objects=objects_seen(plant.config.object, faults.faults
                                 if isinstance(faults, FaultInjector) else ()))
        self.controller_config = config
        self.controller = ScalarHybridForceController(config=config, gear=plant.gear, law=law)
        self.parameters = self.controller.parameters
        self.runner = ScalarGripCycleRunner(cycle=self.cycle, controller=self.controller)
        self.control = InStepControl(plant, runner=self.runner, sensors=sensors, rng=rng,
                                     faults=faults)
        self.faults = self.control.faults
        self.control_code_requested = control_code
        self.control_code, self.control_code_reason = native_control.choose(
            control_code, law=law, sensors=sensors, faults=self.faults, model=plant.model)
        if self.control_code == "c":
            self._use(native_control.NativeInStepControl(self.control, law=law))
        # Steps between checks for the end of the cycle (and calls of ``observe``).
        self._chunk = max(1, int(round(check_every / plant.timestep)))
        self._end_travel = plant.jaw_range[1] - JAW_END_MARGIN  # m, the supervisor's limit
        self.cycles_run = 0
        self.recoveries: list[Recovery] = []
        self._start_time = plant.time

    def _use(self, control) -> None:
        """Run ``control`` (InStepControl, or its C twin): its runner and controller."""
        self.control = control
        self.runner = control.runner
        self.controller = control.runner.controller

    def __enter__(self) -> InStepEvaluator:
        try:
            self.control.__enter__()
        except native_control.CannotChain as err:  # a Python mjcb_control is installed
            if self.control_code_requested == "c":
                raise
            self.control_code, self.control_code_reason = "python", str(err)
            self._use(self.control.python)
            self.control.__enter__()
        self.controller.reset(self.plant.rotor_angle)
        return self

    def __exit__(self, *exc) -> None:
        self.control.__exit__(*exc)

    # --- the evaluator protocol --------------------------------------------------------
    @property
    def time(self) -> float:
        """s of simulation since this evaluator was made (cycles and recoveries)."""
        return self.plant.time - self._start_time

    def run_cycles(self, params: Sequence[Params]) -> list[CycleResult]:
        """The cycles one after another, on the running plant."""
        return [self.run_cycle(item) for item in params]

    def set_object(self, obj: ObjectParams) -> None:
        """Swap in another spring object now (:meth:`Plant.swap_object`); the load cell's
        next readings, which step with the stiffness, are accepted as they are (rearm)."""
        self.plant.swap_object(obj)
        self.controller.rearm()

    def record(self, capacity: int | None) -> Trace | None:
        """Record every control tick of the following cycles (None: stop)."""
        return self.control.record(capacity)

    def run_cycle(self, params: Params, *,
                  observe: Callable[[], str | None] | None = None) -> CycleResult:
        """One grip cycle with ``params`` on the running plant.

        ``observe()`` is called every ``check_every`` seconds of simulation (to take
        video frames, for instance). A non-empty string it returns stops the cycle as a
        failure with that reason, followed by the safe recovery (the virtual rig's link
        watchdog and a host's abort: :mod:`pso_mujoco.rig.virtual`).
        """
        if not self.control.active:
            raise RuntimeError("run_cycle() outside 'with InStepEvaluator(...)'")
        plant, runner = self.plant, self.runner
        if self.faults is not None:
            self.faults.cycle_started(plant.time)
        self.controller.clear_trip()
        self.controller.set_params(params.as_tuple())
        warnings_before = _warning_count(plant.data)
        start = plant.time
        runner.start()
        failed = ""
        while not runner.done:
            failed = self._advance(observe, warnings_before)
            if not failed and plant.time - start > self.cycle.max_duration:
                failed = "cycle did not finish"
            if failed:
                break
        metrics = runner.metrics()
        failed = cycle_failure(supervisor=failed, finite=plant.state_finite,
                               warned=_warning_count(plant.data) > warnings_before,
                               tripped=bool(metrics.tripped[0]))
        duration = plant.time - start
        index = self.cycles_run
        self.cycles_run += 1
        result = CycleResult.from_metrics(metrics, params=params, failed=failed, start_time=start,
                                          duration=duration)
        recovery = self._recover(result.failed, index) if result.failed else ""
        events = self.faults.drain_log() if self.faults is not None else ()
        if recovery or events:
            result = dataclasses.replace(result, recovery=recovery, faults=events)
        return result

    def _advance(self, observe: Callable[[], None] | None, warnings_before: int) -> str:
        """One chunk of steps, then the supervisor's checks: "" or why the cycle fails."""
        plant = self.plant
        before = plant.time
        try:
            self.control.step(self._chunk)
        except mujoco.FatalError as error:
            return f"MuJoCo error: {' '.join(str(error).split())}"
        if plant.time < before:  # MuJoCo reset the data (bad qacc): keep the clock running
            plant.data.time = before + self._chunk * plant.timestep
        if observe is not None:
            stop = observe()
            if stop:  # the caller stops the cycle (a rig's link lost, a host's abort)
                return stop
        if _warning_count(plant.data) > warnings_before:
            return "MuJoCo warning"
        travel = plant.jaw_position
        if not (math.isfinite(travel) and math.isfinite(plant.current)):
            return "non-finite state"
        if travel > self._end_travel:
            return "travel end"
        return ""

    def _recover(self, reason: str, index: int) -> str:
        """Bring the plant back to a safe open state after a failed cycle (module docstring)."""
        plant, controller, runner = self.plant, self.controller, self.runner
        start = plant.time
        action = "opened"
        if not plant.state_finite or reason.startswith("MuJoCo error"):
            plant.reset_open()
            action = "reset"
        if action == "reset":
            controller.reset(plant.rotor_angle)
        runner.retreat()
        deadline = start + self.cycle.open_timeout + 1.0  # s; a retreat ends by open_timeout
        while True:
            if controller.tripped or controller.diverged:
                # Cut again (force above the limit, or a reading still broken): with the drive
                # off the object back-drives the screw open; re-arm once per check.
                if controller.diverged:
                    controller.reset(plant.rotor_angle)  # drop the broken readings' trace
                controller.clear_trip()
                runner.retreat()
            elif runner.done:
                break
            if plant.time >= deadline:
                break
            try:
                self.control.step(self._chunk)
            except mujoco.FatalError:
                break
            if not plant.state_finite:
                break
        if not plant.state_finite:
            plant.reset_open()
            controller.reset(plant.rotor_angle)
            action = "reset"
        elif not runner.done or controller.tripped or controller.diverged:
            action = "drive cut"  # the servo could not open the jaw in time: the drive is off
        if not runner.done:  # out of time: stop here
            runner.phase = int(Phase.DONE)
        plant.voltage = 0.0  # open and at rest, no contact: nothing needs the drive
        self.recoveries.append(Recovery(time=start, cycle=index, reason=reason, action=action,
                                        duration=plant.time - start,
                                        jaw_position=plant.jaw_position))
        return action


def _warning_count(data: mujoco.MjData) -> int:
    return int(data.warning.number.sum())  # one array (iterating the 7 structs costs ~0.1 ms)
