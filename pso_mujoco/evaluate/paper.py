"""The paper's plant behind the evaluator protocol: :class:`PaperEvaluator`.

The model (eq. 4–6, exact ZOH) is :mod:`pso_mujoco.model.paper_plant`, whose
docstring gives the physics; here are the controller settings for it, the grip
cycle on it and the evaluator, which runs the same
:class:`~pso_mujoco.control.cycle.ScalarGripCycleRunner` and
:class:`~pso_mujoco.control.ScalarHybridForceController` as the MuJoCo plant's
:class:`~pso_mujoco.evaluate.online.InStepEvaluator`.

**Sensors and delay.** :class:`PaperEvaluator` hands the controller the force and
angle of one plant step before the tick, as
:class:`~pso_mujoco.evaluate.online.InStepControl` does on the MuJoCo plant (whose
sensors hold the previous physics step; issue 23 found the load cell's to be the
force of the step ending at the tick, so this is one step more: kept until the
jaw-object interface's default flips, docs/physics.md "Sensors"): with the default 0.5 ms
step that is the MuJoCo plant's delay; with ``timestep`` equal to the control period it is one
control tick.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from pso_mujoco.control import (
    ControlLaw,
    ControllerConfig,
    Impedance,
    ScalarHybridForceController,
    force_rise_bound,
    inner_loop_gains,
)
from pso_mujoco.control.cycle import GripCycle, ScalarGripCycleRunner
from pso_mujoco.control.sensors import ScalarSensors, SensorModel
from pso_mujoco.control.types import (
    CycleResult,
    Params,
    Recovery,
    Trace,
    control_steps,
    cycle_failure,
)
from pso_mujoco.model.paper_plant import (
    PAPER_SUPPLY_VOLTAGE,
    PaperPlant,
    PaperPlantConfig,
    paper_equivalent_motor,
)
from pso_mujoco.model.params import (
    OBJECTS,
    TABLE_I,
    MotorParams,
    ObjectParams,
    _require_positive,
    check_swap,
)

__all__ = [
    "DEFAULT_FORM",
    "PAPER_CYCLE",
    "PaperEvaluator",
    "paper_controller_config",
    "reversal_peak_force",
]

#: The grip cycle on this plant: the encoder's zero is the open position (gear 1: rad, rad/s).
PAPER_CYCLE = GripCycle(open_position=0.0)
#: The impedance form used on this plant unless told otherwise
#: (:mod:`pso_mujoco.model.paper_plant`, "Controller form").
DEFAULT_FORM = "indirect"
#: The controller's gear on this plant: the angle *is* the position (x_r in rad, k in N/rad).
PAPER_GEAR = 1.0



def paper_controller_config(*, bang_bang: bool = True, motor: MotorParams = TABLE_I,
                            paper_denominator: bool = True, **options) -> ControllerConfig:
    """The hybrid controller on the paper's plant: servo placed for eq. (4), 3 V.

    The position servo (used to open, and by the indirect form) gets the project's
    60 rad/s, ζ 0.8 placement (:func:`~pso_mujoco.control.inner_loop_gains`) on this
    plant's K0 = Km/(B R + Kb) and τ = (J R + B L)/(B R + Kb). The load-cell plausibility
    bound is this plant's: F = K1 θ rises at most K1 ω_max per second, ω_max the free speed
    (0.6 rad/s at 3 V), for the stiffest spring object K1 can become (5000 N/rad), with no
    pad: 2 × 5000 × 0.6 × 1 ms = 6 N per tick. ``options`` are further
    :class:`~pso_mujoco.control.ControllerConfig` fields.
    """
    model_motor = paper_equivalent_motor(motor) if paper_denominator else motor
    kp, kd = inner_loop_gains(motor=model_motor)
    settings = dict(bang_bang=bang_bang, kp=kp, kd=kd, supply_voltage=PAPER_SUPPLY_VOLTAGE)
    settings.update(options)
    if settings.get("force_rate_bound") is None:
        speed = model_motor.no_load_speed(settings["supply_voltage"])  # rad/s, gear 1
        period = settings.get("control_period", ControllerConfig.control_period)
        stiffest = max(obj.stiffness for obj in OBJECTS.values() if obj.kind == "spring")
        settings["force_rate_bound"] = force_rise_bound(stiffest, 0.0, speed, period)
    return ControllerConfig(**settings)


class PaperEvaluator:
    """Grip cycles on a running :class:`PaperPlant`: an online
    :class:`~pso_mujoco.evaluate.protocol.Evaluator`.

    The same :class:`~pso_mujoco.control.cycle.ScalarGripCycleRunner` and
    :class:`~pso_mujoco.control.ScalarHybridForceController` as the MuJoCo plant's
    :class:`~pso_mujoco.evaluate.online.InStepEvaluator`, ticked every control period
    with the readings of one plant step earlier (module docstring). Usable as a
    context manager like the MuJoCo evaluator (it installs nothing). An object change
    (:meth:`set_object`) sets K1 to the spring object's stiffness; no cycle here needs
    a recovery (the plant is linear and cannot diverge), so :attr:`recoveries` stays
    empty.
    """

    def __init__(self, *, plant: PaperPlant, rng: np.random.Generator | None = None,
                 controller: ControllerConfig | None = None,
                 law: ControlLaw = Impedance(form=DEFAULT_FORM), cycle: GripCycle = PAPER_CYCLE,
                 sensors: SensorModel = SensorModel()) -> None:
        if not isinstance(plant, PaperPlant):
            raise TypeError(f"plant must be a PaperPlant, got {plant!r}")
        config = controller or paper_controller_config(
            motor=plant.config.motor, paper_denominator=plant.config.paper_denominator)
        self.plant = plant
        self.cycle = cycle
        self.controller_config = config
        self.ratio = control_steps(config.control_period, plant.timestep)
        self.controller = ScalarHybridForceController(config=config, gear=PAPER_GEAR, law=law)
        self.parameters = self.controller.parameters
        self.recoveries: list[Recovery] = []
        self.runner = ScalarGripCycleRunner(cycle=cycle, controller=self.controller)
        self.sensors = ScalarSensors(model=sensors, period=config.control_period, rng=rng)
        self._sample = self.sensors.sample if not sensors.is_ideal else None
        self.trace: Trace | None = None
        self.cycles_run = 0
        self.controller.reset(plant.rotor_angle)
        self._reading = (plant.contact_force, plant.rotor_angle)
        self._start_time = plant.time

    def __enter__(self) -> PaperEvaluator:
        return self

    def __exit__(self, *exc) -> None:
        return None

    # --- the evaluator protocol --------------------------------------------------------
    @property
    def time(self) -> float:
        """s of simulation since this evaluator was made."""
        return self.plant.time - self._start_time

    def record(self, capacity: int | None) -> Trace | None:
        """Record every control tick into a new bounded trace (None: stop recording)."""
        self.trace = None if capacity is None else Trace(capacity)
        return self.trace

    def set_object(self, obj: ObjectParams) -> None:
        """K1 becomes the spring object's stiffness, now (the rotor's state carries on)."""
        check_swap(obj, obj, what="set_object")
        self.plant.set_stiffness(obj.stiffness)
        self.controller.rearm()  # the force steps with K1: accepted as it is

    def run_cycles(self, params: Sequence[Params]) -> list[CycleResult]:
        """The cycles one after another, on the running plant."""
        return [self.run_cycle(item) for item in params]

    def run_cycle(self, params: Params) -> CycleResult:
        """One grip cycle with ``params`` on the running plant."""
        plant, runner, controller = self.plant, self.runner, self.controller
        controller.clear_trip()
        controller.set_params(params.as_tuple())
        start = plant.time
        runner.start()
        failed = ""
        while not runner.done:
            self._tick()
            if plant.time - start > self.cycle.max_duration:
                failed = "cycle did not finish"
                break
        metrics = runner.metrics()
        failed = cycle_failure(supervisor=failed,
                               finite=all(math.isfinite(v) for v in plant.state),
                               tripped=bool(metrics.tripped[0]))
        self.cycles_run += 1
        return CycleResult.from_metrics(metrics, params=params, failed=failed, start_time=start,
                                        duration=plant.time - start)

    def _tick(self) -> None:
        """One control period: the controller on the delayed reading, then the held voltage."""
        plant, runner = self.plant, self.runner
        force, angle = self._reading
        if self._sample is not None:
            force, angle = self._sample(force, angle)
        t = plant.time
        plant.voltage = voltage = runner.tick(force, angle)
        if self.ratio > 1:
            plant.step(self.ratio - 1)
        # The next tick reads the state one plant step before it, as MuJoCo's sensors do.
        self._reading = (plant.contact_force, plant.rotor_angle)
        plant.step(1)
        trace = self.trace
        if trace is not None:
            trace.append(t, force, runner.command, voltage, angle, runner.controller.in_band,
                         runner.phase, math.nan, math.nan)  # no current in eq. (4)


def reversal_peak_force(*, voltage: float, config: PaperPlantConfig = PaperPlantConfig(),
                        control_period: float = 1e-3, entry_force: float | None = None) -> float:
    """Peak force (N) when a full reverse is applied as the sampled force enters the band.

    Closes from the open position at +``voltage``; at the first control tick whose
    reading (one plant step old, as :class:`PaperEvaluator` samples) is at least
    ``entry_force`` (default: the 10 N command less E_U = 2 N) the drive reverses to
    −``voltage``. Returns the highest force before the rotor turns back. The hybrid
    controller can hand over inside the band only if this stays below the band's far
    edge (12 N).
    """
    _require_positive("voltage", voltage, "V")
    _require_positive("control_period", control_period, "s")
    defaults = ControllerConfig()
    entry = (PAPER_CYCLE.force_command - defaults.error_upper if entry_force is None
             else float(entry_force))
    plant = PaperPlant(config)
    ratio = int(round(control_period / plant.timestep))
    plant.voltage = voltage
    reading, peak = plant.contact_force, 0.0
    while plant.time < 10.0:
        if plant.voltage > 0 and reading >= entry:
            plant.voltage = -voltage
        plant.step(ratio - 1)
        reading = plant.contact_force
        plant.step(1)
        peak = max(peak, plant.contact_force)
        if plant.voltage < 0 and plant.rotor_speed <= 0:
            return peak
    raise RuntimeError(f"the force never reached {entry} N within 10 s at {voltage} V")
