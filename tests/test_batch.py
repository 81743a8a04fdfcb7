"""Batch mode equals the sequential evaluation of each particle, and plugs into the tuner."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pso_mujoco.control import ControllerConfig
from pso_mujoco.control.cycle import GripCycle
from pso_mujoco.control.sensors import SensorModel
from pso_mujoco.control.types import CycleResult, ImpedanceParams
from pso_mujoco.evaluate.batch import BatchEvaluator, run_sequential
from pso_mujoco.model.params import DEFAULT_DRIVE, object_params
from pso_mujoco.model.plant import Plant
from pso_mujoco.tune.pso import PSOConfig
from pso_mujoco.tune.tuner import OnlineTuner, TunerConfig

#: Short cycles keep the file fast: 0.3 s of hold after a ~0.3 s close.
CYCLE = GripCycle(hold_time=0.3)

#: The nominal optimum, a sluggish particle and a stiff one: three different responses.
PARTICLES = [
    ImpedanceParams(m=0.01, b=14.0, k=2.5),
    ImpedanceParams(m=1.0, b=1.0, k=1.0),
    ImpedanceParams(m=100.0, b=500.0, k=900.0),
]

def _assert_same(batch: CycleResult, sequential: CycleResult) -> None:
    """The batch result is the sequential one bit for bit: every field exactly equal (the
    README's promise; a float by ==, nan only where the sequential one is nan)."""
    for field in dataclasses.fields(CycleResult):
        got, want = getattr(batch, field.name), getattr(sequential, field.name)
        if isinstance(want, float) and math.isnan(want):
            assert isinstance(got, float) and math.isnan(got), (field.name, got, want)
        else:
            assert got == want, (field.name, got, want)


@pytest.fixture(scope="module")
def evaluator() -> BatchEvaluator:
    return BatchEvaluator(object="nominal", threads=2, cycle=CYCLE)


def test_batch_equals_sequential_per_particle(evaluator):
    results = evaluator.run_cycles(PARTICLES)
    assert len(results) == len(PARTICLES)
    for params, result in zip(PARTICLES, results, strict=True):
        reference = run_sequential(params, start=evaluator.start, object="nominal",
                                   cycle=evaluator.cycle)
        assert reference.failed == "" and reference.reached_band
        _assert_same(result, reference)
    # The particles really differ, so a batch that mixed them up would fail above.
    assert len({round(result.ise, 6) for result in results}) == len(PARTICLES)


def test_per_simulation_objects_match_their_own_models(evaluator):
    params = PARTICLES[0]
    soft, hard = evaluator.run_cycles([params, params], objects=["soft", "hard"])
    for name, result in (("soft", soft), ("hard", hard)):
        # The reference compiles that object's own model: the per-simulation fields
        # written into the nominal batch must give exactly its physics.
        _assert_same(result, run_sequential(params, start=evaluator.start,
                                            object=name, cycle=evaluator.cycle))
    assert soft.ise > 2 * hard.ise  # the speed-limited soft object scores far worse
    # The soft cycle closes longer: the hard simulation finished first and was frozen.
    assert soft.duration > hard.duration + 0.1
    # A later call of the same size without objects grips the evaluator's object again.
    nominal = run_sequential(params, start=evaluator.start, object="nominal",
                             cycle=evaluator.cycle)
    for result in evaluator.run_cycles([params, params]):
        _assert_same(result, nominal)


def test_swap_object_changes_what_later_calls_grip():
    swapped = BatchEvaluator(object="nominal", cycle=CYCLE)
    swapped.set_object(object_params("hard"))
    (result,) = swapped.run_cycles(PARTICLES[:1])
    _assert_same(result, run_sequential(PARTICLES[0], start=swapped.start, object="hard",
                                        cycle=swapped.cycle))
    with pytest.raises(ValueError, match="only spring objects .*can be swapped"):
        swapped.set_object(object_params("sponge"))
    with pytest.raises(ValueError, match="did you mean 'hard'"):
        object_params("hardd")


def test_run_cycle_is_a_batch_of_one_at_any_thread_count(evaluator):
    single = BatchEvaluator(object="nominal", threads=1, cycle=CYCLE)
    assert np.array_equal(single.start.physics, evaluator.start.physics)
    result = single.run_cycle(PARTICLES[1], object="soft")
    _assert_same(result, run_sequential(PARTICLES[1], start=single.start,
                                        object="soft", cycle=single.cycle))
    assert single.cycles_run == 1
    assert single.time == pytest.approx(result.duration)


def test_a_held_start_resumes_plant_and_controller_as_in_sequence(evaluator):
    held = BatchEvaluator(object="nominal", threads=2, cycle=CYCLE, warm_up=PARTICLES[0])
    assert held.start.controller is not None and held.start.time > evaluator.start.time
    results = held.run_cycles(PARTICLES[:2])
    for params, result in zip(PARTICLES[:2], results, strict=True):
        _assert_same(result, run_sequential(params, start=held.start, object="nominal",
                                            cycle=held.cycle))
    # Every cycle opens from the held grip first: longer than from the open state.
    (from_open,) = evaluator.run_cycles(PARTICLES[:1])
    assert results[0].duration > from_open.duration + 0.1


def test_the_cycle_is_guarded_as_online_unless_told_not_to(evaluator):
    assert evaluator.cycle.max_travel is not None and evaluator.cycle.search_travel is not None
    assert evaluator.cycle.max_travel > evaluator.cycle.search_travel > CYCLE.open_position
    assert BatchEvaluator(object="nominal", cycle=CYCLE, guard=False).cycle == CYCLE


def test_a_mujoco_warning_stops_and_fails_that_simulation_only():
    # A 1e12 N/m object under Euler (contact="soft"): the explicit spring blows up at
    # contact, MuJoCo warns and resets. (The discrete integrator of the default interface
    # holds it: the next test.)
    evaluator = BatchEvaluator(object="nominal", threads=2, cycle=CYCLE, contact="soft")
    brick = dataclasses.replace(object_params("nominal"), name="brick", stiffness=1e12)
    objects = [brick, "nominal"]
    results = evaluator.run_cycles(PARTICLES[:2], objects=objects)
    for params, obj, result in zip(PARTICLES[:2], objects, results, strict=True):
        _assert_same(result, run_sequential(params, start=evaluator.start, object=obj,
                                            cycle=evaluator.cycle, contact="soft",
                                            controller=evaluator.controller_config))
    broken, healthy = results
    assert broken.failed == "MuJoCo warning" and broken.cost == math.inf
    assert 0 < broken.duration < healthy.duration  # stopped at the supervisor's next look
    assert healthy.failed == "" and healthy.reached_band
    # The warning counters start from zero at every call: a second blow-up shows too
    # (a reset leaves a count of 1), and a call without the brick is healthy again.
    assert [r.failed for r in evaluator.run_cycles(PARTICLES[:2], objects=objects)] == [
        "MuJoCo warning", ""]
    assert all(result.failed == "" for result in evaluator.run_cycles(PARTICLES[:2]))


def test_the_default_interface_holds_a_rigid_object_and_trips_as_in_sequence(evaluator):
    """The same brick under the default contact (MuJoCo's discrete integrator, issue 23):
    no warning; its first touch exceeds the controller's force limit, in batch and in
    sequence alike (with the batch's controller: its limits come from the evaluator's
    object)."""
    brick = dataclasses.replace(object_params("nominal"), name="brick", stiffness=1e12)
    (result,) = evaluator.run_cycles(PARTICLES[:1], objects=[brick])
    assert result.failed == "force limit" and result.tripped
    _assert_same(result, run_sequential(PARTICLES[0], start=evaluator.start, object=brick,
                                        cycle=evaluator.cycle,
                                        controller=evaluator.controller_config))


def test_a_force_limit_trip_fails_the_cycle_as_in_sequence():
    config = ControllerConfig(supply_voltage=DEFAULT_DRIVE.supply_voltage,
                              force_limit=5.0)  # N, below the command
    tripping = BatchEvaluator(object="hard", controller=config, cycle=CYCLE)
    (result,) = tripping.run_cycles(PARTICLES[:1])
    assert result.tripped and result.failed == "force limit" and result.cost == math.inf
    _assert_same(result, run_sequential(PARTICLES[0], start=tripping.start,
                                        object="hard", controller=config,
                                        cycle=tripping.cycle))


def test_online_tuner_runs_the_swarm_through_run_cycles(monkeypatch):
    evaluator = BatchEvaluator(object="nominal", threads=2, cycle=CYCLE)
    sizes: list[int] = []
    run_cycles = evaluator.run_cycles

    def spy(params, **options):
        sizes.append(len(params))
        return run_cycles(params, **options)

    monkeypatch.setattr(evaluator, "run_cycles", spy)
    rng = np.random.default_rng(3)
    tuner = OnlineTuner(evaluator=evaluator, rng=rng,
                        config=TunerConfig(pso=PSOConfig(particles=4, iterations=2,
                                                         log_space=True)))
    reports = tuner.run(2)
    # Swarm; then the best's re-run (a batch of one) and the swarm, or both in one batch
    # if the tuner folds the re-run into the swarm's call.
    assert sizes in ([4, 1, 4], [4, 5])
    best = [report.best_cost for report in reports]
    assert all(math.isfinite(cost) for cost in best)
    assert best[1] <= best[0]
    # Every cycle starts from the same state: the best's re-run repeats its cost exactly.
    assert reports[1].reevaluated_cost == reports[0].best_cost and not reports[1].forgot
    assert evaluator.cycles_run == 9


@pytest.mark.parametrize("threads", [0, -1, 1.5, True, "2"])
def test_bad_thread_counts_are_refused(threads):
    with pytest.raises(ValueError, match=r"threads .* must be an int >= 1") as caught:
        BatchEvaluator(threads=threads)
    assert str(caught.value).endswith(f"got {threads!r}")


def test_bad_cycle_arguments_are_refused(evaluator):
    with pytest.raises(ValueError, match="at least one ImpedanceParams"):
        evaluator.run_cycles([])
    with pytest.raises(TypeError, match="sequence of ImpedanceParams"):
        evaluator.run_cycles(PARTICLES[0])
    with pytest.raises(TypeError, match=r"params\[1\] must be an ImpedanceParams"):
        evaluator.run_cycles([PARTICLES[0], (1.0, 2.0, 3.0)])
    with pytest.raises(ValueError, match=r"one object per entry of params \(2\), got 1"):
        evaluator.run_cycles(PARTICLES[:2], objects=["soft"])
    with pytest.raises(ValueError, match="did you mean 'soft'"):
        evaluator.run_cycles(PARTICLES[:1], objects=["sofft"])
    with pytest.raises(ValueError, match="only spring objects"):
        evaluator.run_cycles(PARTICLES[:1], objects=["sponge"])
    with pytest.raises(TypeError, match="rng must be a numpy.random.Generator"):
        BatchEvaluator(sensors=SensorModel.realistic())


def test_a_python_callback_gives_a_clear_error_and_leaves_the_evaluator_usable(evaluator):
    # The Python motor callback (the C one, the default where it builds, holds no GIL and
    # mujoco.batch accepts it).
    with Plant.make(object="nominal", motor="callback", motor_code="python"):
        with pytest.raises(RuntimeError, match="Python MuJoCo callback"):
            evaluator.run_cycles(PARTICLES[:1])
    (result,) = evaluator.run_cycles(PARTICLES[:1])
    assert result.failed == "" and result.reached_band
