"""One run of a grid study (:class:`~pso_mujoco.studies.grid.RunConfig`): its plant and
evaluator, the tuning, the measured cycle, its record's metrics.

**One run** (:func:`execute`) builds its plant and evaluator, tunes online with the tuner
(the scenario's change mid-run), then measures one recorded cycle with the best
parameters on the object the run ends on: final ISE, ISE / the speed-limited floor, settle
time, peak; and over the learning the peak force, trips, failures and every cycle's cost
(the learning curve, in grip cycles). Its random numbers come only from numpy Generators
spawned from ``SeedSequence(seed, spawn_key=(crc32(scenario),))`` (the plant's noise, the
faults, the tuner): the runs of one seed and scenario share the noise (paired runs), and a
run gives the same numbers in any process, on any backend.

Imports no mujoco until a MuJoCo run is executed.
"""

from __future__ import annotations

import contextlib
import math
import zlib
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING

import numpy as np

from pso_mujoco.control.controller import ControllerConfig
from pso_mujoco.control.types import IMPEDANCE_SPACE, NOMINAL_OPTIMUM, CycleResult
from pso_mujoco.evaluate.factory import open_evaluator
from pso_mujoco.evaluate.metrics import best_iteration
from pso_mujoco.studies.engine import StudyError

if TYPE_CHECKING:  # the type only: grid imports this module
    from pso_mujoco.studies.grid import RunConfig
from pso_mujoco.studies.measure import measured_cycle
from pso_mujoco.tune.pso import PSOConfig
from pso_mujoco.tune.tuner import Change, OnlineTuner, TunerConfig

__all__ = [
    "execute",
    "simulate",
]

def _plant_spec(source: str, text: str):
    """A run's PlantSpec from its plant file's text (StudyError, one line, if it is bad)."""
    from pso_mujoco.model.plantfile import PlantSpec, parse_plant

    if not text:
        return PlantSpec()
    try:
        return parse_plant(text, source=source)
    except ValueError as error:
        raise StudyError(str(error)) from None


# --- one run -------------------------------------------------------------------------------
def _streams(config: RunConfig) -> tuple[np.random.Generator, ...]:
    """(plant noise, faults, tuner) Generators, from the seed and the scenario only."""
    root = np.random.SeedSequence(config.seed,
                                  spawn_key=(zlib.crc32(config.scenario.name.encode()),))
    return tuple(np.random.default_rng(child) for child in root.spawn(3))


@contextlib.contextmanager
def _evaluator(config: RunConfig, noise: np.random.Generator, faults: np.random.Generator
               ) -> Iterator[tuple[object, float, object, Callable[[], float]]]:
    """(evaluator, floor N²·s, fault injector or None, the winding's temperature °C now:
    nan without motor heating) for the run's plant and mode."""
    s, c = config.scenario, config.study_controller
    if config.plant == "toy":
        from pso_mujoco.studies.toy import ToyRig

        yield (ToyRig(stiffness=s.first_object.stiffness, law=c.law, bang_bang=c.bang_bang),
               ToyRig.floor(s.final_object.stiffness), None, _no_winding)
        return
    spec = _plant_spec(config.plant_file, config.plant_text)
    controller = ControllerConfig.for_spec(spec, bang_bang=c.bang_bang)
    sensors = s.sensors
    if spec.sensors and not s.realistic_sensors:  # the plant's own, unless the scenario's
        from pso_mujoco.control.sensors import SensorModel

        sensors = SensorModel(**spec.sensor_settings())
    floor = s.floor(drive=spec.drive, motor=spec.motor, band=spec.rig.force_band)
    from pso_mujoco.control.cycle import GripCycle

    cycle = GripCycle(force_command=spec.rig.force_command)  # the [rig]'s (10 N: the paper's)
    law = c.law_for(spec.motor)  # the time-optimal reference's feed-forward: the plant's motor
    if config.mode == "batch":
        warm_up = c.given if c.given is not None else (
            NOMINAL_OPTIMUM if c.law.parameters == IMPEDANCE_SPACE else None)
        with open_evaluator(mode="batch", object=s.first_object, controller=controller,
                            law=law, sensors=sensors, rng=noise, warm_up=warm_up, cycle=cycle,
                            spec=spec if config.plant_text else None) as evaluator:
            yield evaluator, floor, None, _no_winding  # batch: many plants, not one winding
        return
    from pso_mujoco.evaluate.faults import FaultInjector

    injector = FaultInjector(faults=s.fault_list(), rng=faults) if s.faults else None
    with open_evaluator(object=s.first_object, spec=spec, rng=noise, controller=controller,
                        law=law, sensors=sensors, faults=injector, cycle=cycle) as evaluator:
        plant = evaluator.plant
        yield evaluator, floor, injector, (
            (lambda: plant.winding_temperature) if spec.thermal is not None else _no_winding)


def _no_winding() -> float:
    return math.nan


def _number(value) -> float:
    return math.nan if value is None else float(value)


def simulate(config: RunConfig) -> dict:
    """One run: its metrics and learning costs, as plain data (no timing)."""
    s, c = config.scenario, config.study_controller
    noise, fault_rng, tuner_rng = _streams(config)
    cycles: list[CycleResult] = []
    change_cycle = None
    reports = []
    with _evaluator(config, noise, fault_rng) as (evaluator, floor, injector, winding):
        if c.tuned:
            pso = PSOConfig(particles=config.particles, iterations=config.iterations,
                            log_space=config.log_space)
            tuner = OnlineTuner(evaluator=evaluator, rng=tuner_rng,
                                config=TunerConfig(pso=pso, tuner=config.tuner,
                                                   reevaluate_best=config.reevaluate_best))
            at = s.change_iteration(config.iterations)
            changed: list[int] = []  # the cycles run before the change
            reports = tuner.run(config.iterations, on_cycle=cycles.append,
                                change=None if at is None else Change(at=at, to=s.final_object),
                                on_change=lambda _number, _frozen: changed.append(len(cycles)))
            change_cycle = changed[0] if changed else None
            best, best_ise = tuner.best, tuner.swarm.best_cost
        else:
            cycles = list(evaluator.run_cycles([c.given] * config.fixed_cycles))
            if s.change_to is not None:
                evaluator.set_object(s.final_object)
                change_cycle = len(cycles)
            best, best_ise = c.given, math.nan
        if best is None:  # no finite cost since the memories were last cleared
            final = {"ise": math.inf, "settle": math.inf, "peak": math.nan}
        else:
            final = measured_cycle(evaluator, best, keep_trace=False)
        sim_time = evaluator.time
        recoveries = len(evaluator.recoveries)
        winding_c = winding()
    curve = [r.best_cost for r in reports]
    change = s.change_iteration(config.iterations) if reports else None
    after = reports[change - 1:] if change else []
    forgot = [i + 1 for i, r in enumerate(after) if r.forgot]  # 1-based, after the change
    names = evaluator.parameters.names
    metrics = {
        "final_ise": float(final["ise"]),
        "floor": float(floor),
        "final_ise_over_floor": float(final["ise"]) / float(floor),
        "final_settle_s": float(final["settle"]),
        "final_peak_N": _number(final["peak"]),
        "best_ise": float(best_ise),
        "best_iteration": _number(best_iteration(curve)),
        "learning_peak_N": max(r.peak_force for r in cycles) if cycles else math.nan,
        "learning_max_error_N": max(r.max_abs_error for r in cycles) if cycles else math.nan,
        "true_peak_N": injector.peak_force if injector is not None else math.nan,
        "bangbang_fraction": float(np.mean([r.bangbang_fraction for r in cycles])),
        "trips": sum(r.tripped for r in cycles),
        "failures": sum(bool(r.failed) for r in cycles),
        "recoveries": recoveries,
        "forgot_at": forgot[0] if forgot else math.nan,
        "cycles": len(cycles),
        "sim_s": float(sim_time),
        "winding_C": float(winding_c),
        "best": "" if best is None else ";".join(
            f"{n}={v:.6g}" for n, v in zip(names, best.as_tuple(), strict=True)),
    }
    return {"metrics": metrics, "costs": [r.cost for r in cycles], "change_cycle": change_cycle}


def execute(config: RunConfig) -> dict:
    """The default run function: :func:`simulate`."""
    return simulate(config)
