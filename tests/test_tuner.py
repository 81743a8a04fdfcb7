"""Online PSO tuning on the MuJoCo plant: contact-force convergence, adaptation, safety."""

from __future__ import annotations

import functools
import json
import math
import os
from dataclasses import dataclass

import numpy as np
import pytest

from pso_mujoco.control import ControllerConfig
from pso_mujoco.control.cycle import GripCycle
from pso_mujoco.control.types import ImpedanceParams, ParameterSpace
from pso_mujoco.evaluate.online import InStepEvaluator
from pso_mujoco.model.analytic import hybrid_peak_force_bound
from pso_mujoco.model.params import (
    DEFAULT_DRIVE,
    LOAD_CELL_RATING_N,
    OBJECTS,
    SPRING_PAD_MASS,
    TABLE_I,
)
from pso_mujoco.model.plant import Plant
from pso_mujoco.tune.pso import PSOConfig
from pso_mujoco.tune.tuner import IterationReport, OnlineTuner, TunerConfig

REFERENCE = os.path.join(os.path.dirname(__file__), "data", "reference_optimum.json")
COMMAND = GripCycle().force_command


@dataclass
class Run:
    reports: list[IterationReport]
    best: ImpedanceParams
    peaks: list[float]


def _tune(plant: Plant, evaluator: InStepEvaluator, *, seed: int, particles: int,
          iterations: int, budget: int | None = None, before=None) -> tuple[OnlineTuner, Run]:
    config = TunerConfig(pso=PSOConfig(particles=particles, iterations=budget or iterations,
                                       log_space=True))
    tuner = OnlineTuner(evaluator=evaluator, rng=np.random.default_rng(seed), config=config)
    peaks: list[float] = []
    reports = []
    for index in range(iterations):
        if before:
            before(index)
        reports.append(tuner.step_iteration(on_cycle=lambda r: peaks.append(r.peak_force)))
    return tuner, Run(reports=reports, best=tuner.best, peaks=peaks)


def _final_grip(plant: Plant, params: ImpedanceParams, hold: float = 3.0):
    """A grip with ``params`` and a long hold; returns (t, force) over the hold."""
    cycle = GripCycle(hold_time=hold)
    with InStepEvaluator(plant=plant, cycle=cycle) as evaluator:
        trace = evaluator.control.record(int(20 * hold * 1000))
        result = evaluator.run_cycle(params)
    t, force = trace.column("t"), trace.column("force")
    start = result.start_time + result.duration - hold
    keep = t >= start
    return t[keep], force[keep], result


def _settling(t: np.ndarray, force: np.ndarray, band: float) -> float:
    """Time after which the force stays within ±band of the command to the end."""
    outside = np.nonzero(np.abs(force - COMMAND) > band)[0]
    if len(outside) == 0:
        return float(t[0])
    if outside[-1] == len(t) - 1:
        return math.inf
    return float(t[outside[-1] + 1])


@pytest.mark.parametrize("name", ["soft", "nominal", "hard"])
def test_tuned_grip_converges_on_every_linear_object(name):
    with Plant.make(object=name) as plant:
        with InStepEvaluator(plant=plant) as evaluator:
            _, run = _tune(plant, evaluator, seed=3, particles=12, iterations=8)
        t, force, result = _final_grip(plant, run.best)
    assert not result.failed
    settle = _settling(t, force, band=0.02 * COMMAND)
    assert t[-1] - settle >= 1.0, f"within ±2 % for only {t[-1] - settle:.2f} s"
    steady = force[t >= t[-1] - 0.5]
    assert abs(np.mean(steady) - COMMAND) <= 0.1


def _reference_ise() -> float:
    with open(REFERENCE) as handle:
        return float(json.load(handle)["ise"])


def test_online_tuning_on_nominal_approaches_the_offline_reference():
    reference = _reference_ise()
    with Plant.make(object="nominal") as plant, InStepEvaluator(plant=plant) as evaluator:
        _, run = _tune(plant, evaluator, seed=0, particles=24, iterations=20)
    best = [r.best_cost for r in run.reports]
    assert np.all(np.diff(best) <= 0), "the global-best ISE never increases"
    assert not any(r.forgot for r in run.reports), "no environment change, no forgetting"
    assert min(best) <= 1.10 * reference, (min(best), reference)


@dataclass
class Memories:
    """The swarm's memories around the first iteration after the change."""

    before: np.ndarray  # personal best costs remembered from the old object
    asked: np.ndarray  # (particles, 3) the positions that iteration evaluated
    personal_positions: np.ndarray  # after it: personal best positions (nan: none)
    personal_costs: np.ndarray  # after it: personal best costs (inf: none)
    best_position: np.ndarray | None  # after it: the global best
    best_cost: float


@functools.cache
def _adaptation(change_to: str, *, seed: int = 1):
    """Tune on nominal, change the object mid-run, keep tuning; compare with frozen params."""
    with Plant.make(object="nominal") as plant:
        with InStepEvaluator(plant=plant) as evaluator:
            tuner, before = _tune(plant, evaluator, seed=seed, particles=12, iterations=6,
                                  budget=12)
            frozen = before.best
            plant.swap_object(change_to)
            swarm = tuner.swarm
            remembered = swarm.personal_best_costs.copy()
            asked = swarm.ask()  # the same positions until the next tell
            reports = [tuner.step_iteration()]
            memories = Memories(before=remembered, asked=asked,
                                personal_positions=swarm.personal_best_positions,
                                personal_costs=swarm.personal_best_costs,
                                best_position=swarm.best_position, best_cost=swarm.best_cost)
            reports += [tuner.step_iteration() for _ in range(5)]
            adapted = tuner.best
            # The same cycles on the new object: three each, alternating.
            adaptive, fixed = [], []
            for _ in range(3):
                adaptive.append(evaluator.run_cycle(adapted).cost)
                fixed.append(evaluator.run_cycle(frozen).cost)
    return reports, float(np.mean(adaptive)), float(np.mean(fixed)), memories


def test_adaptive_beats_non_adaptive_after_nominal_to_soft():
    """The paper's Fig. 5 vs Fig. 6 (1000 → 200 N/m), exactly as the claim reads.

    The gap is small on the physical plant (adaptive/non-adaptive ISE measured 0.97,
    0.86, 0.995 and 0.93 for seeds 1 to 4): see the speed-limit test below.
    """
    reports, adaptive, fixed, _ = _adaptation("soft", seed=2)
    assert reports[0].forgot
    assert adaptive < fixed, (adaptive, fixed)


def test_after_nominal_to_soft_the_tuner_forgets_and_relearns():
    """Memories from the old object do not block adaptation."""
    reports, adaptive, fixed, memories = _adaptation("soft", seed=2)
    assert reports[0].forgot, "the re-run best degraded on the soft object: memories cleared"
    assert not any(r.forgot for r in reports[1:]), "then the environment stays put"
    # Every personal and global memory was cleared: after that iteration each particle
    # remembers only its own fresh soft-object cycle, and the global best is the best of them.
    costs = reports[0].costs
    assert np.any(memories.before < costs), "a kept nominal memory would show: it is lower"
    np.testing.assert_array_equal(memories.personal_costs, np.where(np.isfinite(costs), costs,
                                                                    np.inf))
    fresh = np.isfinite(costs)
    np.testing.assert_array_equal(memories.personal_positions[fresh], memories.asked[fresh])
    assert np.all(np.isnan(memories.personal_positions[~fresh]))
    assert memories.best_cost == np.min(costs)
    np.testing.assert_array_equal(memories.best_position, memories.asked[np.argmin(costs)])
    # The remembered best is now a soft-object cost, not the stale nominal one (about 0.06).
    assert reports[-1].best_cost == pytest.approx(adaptive, rel=0.05)


def test_soft_hold_is_speed_limited_for_both_controllers():
    """Why the soft object shows only a small adaptation gap.

    The hold starts when the error enters the band, e0 = E_U = 2 N short of the
    command. The last 2 N need e0/K = 10 mm more squeeze, and the jaw moves at most
    v_max = Km·(V/R)/(B·N). Even a controller that keeps full speed to the command and
    stops dead collects ∫(e0 − K v_max t)² dt = e0³/(3 K v_max). Both controllers are
    above that floor, and the re-tuned one ends within 25 % of it: whatever the frozen
    parameters do, adaptation can win at most the distance to the floor.
    """
    _, adaptive, fixed, _ = _adaptation("soft", seed=2)
    motor, drive = TABLE_I, DEFAULT_DRIVE
    v_max = motor.torque_constant * drive.supply_voltage / motor.resistance / (
        motor.viscous_friction * drive.gear)
    e0 = ControllerConfig().error_upper
    floor = e0**3 / (3.0 * OBJECTS["soft"].stiffness * v_max)
    assert floor <= adaptive <= 1.25 * floor, (adaptive, floor)
    assert floor <= fixed, (fixed, floor)


def _peak_bound(name: str) -> float:
    obj = OBJECTS[name]
    config = ControllerConfig()
    with Plant.make(object=name) as plant:
        jaw_mass = float(plant.model.body_subtreemass[plant.model.body("gripper/carriage").id])
        timestep = plant.timestep
    return hybrid_peak_force_bound(
        motor=TABLE_I, drive=DEFAULT_DRIVE, stiffness=obj.stiffness, object_damping=obj.damping,
        pad_mass=SPRING_PAD_MASS,
        jaw_mass=TABLE_I.rotor_inertia * DEFAULT_DRIVE.gear**2 + jaw_mass,
        force_command=COMMAND, error_lower=config.error_lower,
        control_period=config.control_period, sensor_delay=timestep)


def _learning_peaks(name: str, *, bang_bang: bool, seed: int) -> list[float]:
    controller = ControllerConfig(bang_bang=bang_bang)
    cycle = GripCycle(close_timeout=2.0)
    with Plant.make(object=name) as plant:
        with InStepEvaluator(plant=plant, controller=controller, cycle=cycle) as evaluator:
            _, run = _tune(plant, evaluator, seed=seed, particles=12, iterations=3)
    return run.peaks


@pytest.mark.parametrize("name", ["soft", "nominal", "hard"])
def test_hybrid_learning_stays_under_the_derived_peak_bound(name):
    bound = _peak_bound(name)
    assert bound < 0.2 * LOAD_CELL_RATING_N, "the bound itself is far inside the rating"
    hybrid, impedance = [], []
    for seed in (0, 1):
        hybrid += _learning_peaks(name, bang_bang=True, seed=seed)
        impedance += _learning_peaks(name, bang_bang=False, seed=seed)
    assert max(hybrid) <= bound, (max(hybrid), bound)
    assert max(hybrid) < max(impedance), (max(hybrid), max(impedance))


def test_same_seed_same_learning_history():
    def history(seed):
        with Plant.make(object="hard") as plant, InStepEvaluator(plant=plant) as evaluator:
            _, run = _tune(plant, evaluator, seed=seed, particles=6, iterations=2)
        return np.concatenate([r.costs for r in run.reports])

    first, again, other = history(5), history(5), history(6)
    assert np.array_equal(first, again)
    assert not np.array_equal(first, other)


def test_force_limit_trip_scores_zero_and_learning_goes_on():
    controller = ControllerConfig(force_limit=10.5)  # the approach overshoots this
    with Plant.make(object="hard") as plant:
        with InStepEvaluator(plant=plant, controller=controller) as evaluator:
            tripped = evaluator.run_cycle(ImpedanceParams(m=0.01, b=2.0, k=0.01))
            assert tripped.tripped and tripped.failed == "force limit"
            assert tripped.cost == math.inf
            assert plant.voltage == 0.0, "the drive is cut"
            _, run = _tune(plant, evaluator, seed=0, particles=4, iterations=2)
    assert sum(r.trips for r in run.reports) >= 1
    # Learning went on: cycles after the trips scored finite costs, and the tuner holds a
    # best no worse than any of them.
    costs = np.concatenate([r.costs for r in run.reports])
    assert np.isfinite(costs[-4:]).any(), costs
    assert run.best is not None
    assert math.isfinite(run.reports[-1].best_cost)
    assert run.reports[-1].best_cost <= np.min(costs)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"w1": -1.0}, "w1 must be finite and > 0"),
        ({"degrade_tolerance": -0.1}, "degrade_tolerance must be finite and >= 0"),
    ],
)
def test_bad_tuner_config_is_reported(kwargs, message):
    with pytest.raises(ValueError, match=message):
        TunerConfig(**kwargs)


@pytest.mark.parametrize(("lower", "upper"), [(10.0, 1.0), (1.0, float("nan")), (1.0, 1.0)])
def test_bad_search_box_is_reported(lower, upper):
    # The box is the law's ParameterSpace now (the tuner reads it from the evaluator).
    with pytest.raises(ValueError, match=r"ParameterSpace bounds of 'm' must be finite with "
                                         r"lower < upper"):
        ParameterSpace(names=("m",), units=("kg",), lower=(lower,), upper=(upper,),
                       type=ImpedanceParams)


def test_tuner_needs_a_generator_and_positive_iterations():
    with Plant.make(object="hard") as plant, InStepEvaluator(plant=plant) as evaluator:
        with pytest.raises(TypeError, match="rng must be a numpy.random.Generator"):
            OnlineTuner(evaluator=evaluator, rng=np.random)
        tuner = OnlineTuner(evaluator=evaluator, rng=np.random.default_rng(0))
        with pytest.raises(ValueError, match="iterations must be an int >= 1, got 0"):
            tuner.run(0)


def test_a_budget_given_as_a_pso_config_keeps_the_log10_search():
    # Issue 22's trap: PSOConfig() searched linearly and TunerConfig() log10, so setting a
    # budget with TunerConfig(pso=PSOConfig(...)) switched the hybrid to a linear search
    # (0.21 against 0.063 N²·s). One default now, PSOConfig's, which every layer reads.
    from pso_mujoco.job import JobConfig
    from pso_mujoco.studies.grid import Grid, RunConfig
    from pso_mujoco.studies.toy import ToyRig

    budget = TunerConfig(pso=PSOConfig(particles=24, iterations=12))
    assert budget.pso.log_space is True and budget == TunerConfig()
    for layer in (JobConfig, Grid, RunConfig):
        assert layer.__dataclass_fields__["log_space"].default is PSOConfig.log_space, layer
    tuners = [OnlineTuner(evaluator=ToyRig(), rng=np.random.default_rng(5), config=config)
              for config in (budget, TunerConfig(), TunerConfig(pso=PSOConfig(log_space=True)))]
    assert all(t.swarm.config.log_space for t in tuners)
    asks = [t.swarm.ask() for t in tuners]
    assert all(np.array_equal(asks[0], other) for other in asks[1:])
    # log10: the first swarm is uniform in the exponents, so it samples every decade of
    # [0.01, 1000]; a linear search would put about none of 24 × 3 values below 10.
    assert (asks[0] < 1.0).sum() >= 10
    linear = OnlineTuner(evaluator=ToyRig(), rng=np.random.default_rng(5),
                         config=TunerConfig(pso=PSOConfig(log_space=False))).swarm.ask()
    assert (linear < 10.0).sum() <= 2


def test_a_log10_swarm_over_a_box_that_reaches_zero_says_how_to_search_linearly():
    from pso_mujoco.tune.pso import ParticleSwarm

    with pytest.raises(ValueError, match=r"log_space=True \(PSOConfig's default\) requires "
                                         r"lower > 0 in every dimension, got lower=\[0.0, "
                                         r"1.0\]: for a linear search pass "
                                         r"PSOConfig\(log_space=False\)"):
        ParticleSwarm(lower=[0.0, 1.0], upper=[1.0, 2.0], config=PSOConfig(),
                      rng=np.random.default_rng(0))
