"""Rules the docs state that only a pinned file checked before.

* The job summary's ``best_iteration`` is the first iteration (numbered from 1) at which
  the final best ISE was reached: ``best_ise_per_iteration`` may stay at that value for
  several iterations, or rise and come back after a re-evaluation; it names the first.
  The study runner's records use the same rule (``evaluate.metrics.best_iteration``).
  (The reproduction's ``found``, ``last_gain_iteration``, the paper's Fig. 4 reading, is
  another rule: the last iteration that bettered the previous best by more than
  FOUND_TOLERANCE; tested here too, beside it.)
* The PSO keeps the older personal and global best on ties (strict '<',
  ``ParticleSwarm._remember``): a later particle that only equals a memory does not replace it.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from pso_mujoco.control.types import ImpedanceParams
from pso_mujoco.evaluate.metrics import FOUND_TOLERANCE, last_gain_iteration
from pso_mujoco.job import JobConfig, JobResult
from pso_mujoco.outputs import summary
from pso_mujoco.tune.pso import ParticleSwarm, PSOConfig

INF = math.inf


def _summary(best_ise: list[float]) -> dict:
    """The job's summary of a run whose iterations ended at these global-best ISEs."""
    final = SimpleNamespace(metrics=lambda force: {"ise": 1.0}, result=SimpleNamespace(glitches=0))
    result = JobResult(
        config=JobConfig(iterations=max(len(best_ise), 1)),
        reports=[SimpleNamespace(best_cost=value) for value in best_ise],
        best=ImpedanceParams(m=0.01, b=15.0, k=5.0), final=final, learning_peak_force=10.0,
        learning_bangbang_fraction=0.5, learning_trips=0, learning_glitches=0, sim_time=1.0,
        wall_time=1.0, model=None)
    return summary(result, video=None, figure="figure.png")


@pytest.mark.parametrize(("curve", "expected"), [
    ([3.0, 2.0, 1.5], 3),  # improved every iteration: the last
    ([3.0, 2.0, 2.0, 1.5, 1.5, 1.5], 4),  # the best found at 4, kept to the end
    ([1.0, 1.0, 1.0], 1),  # found at once
    ([INF, INF, 2.0, 2.0], 3),  # no finite cost before iteration 3
    ([1.0, 0.5, 0.8, 0.8], 3),  # re-evaluated: the best rose to 0.8 at 3, the final best
    ([0.5, 0.7, 0.5], 1),  # the final best's value first seen at 1
    ([2.0, 1.0, INF], 2),  # a last iteration without a finite best: the last finite one
], ids=["improving", "kept", "at-once", "inf-first", "re-evaluated", "came-back", "inf-last"])
def test_best_iteration_is_the_first_iteration_at_the_final_best(curve, expected):
    data = _summary(curve)
    assert data["best_iteration"] == expected
    per = data["best_ise_per_iteration"]
    assert per == [v if math.isfinite(v) else None for v in curve]
    final = [v for v in per if v is not None][-1]
    assert per[expected - 1] == final, "it names an iteration at the final best"
    assert final not in per[:expected - 1], "and the first of them"


@pytest.mark.parametrize("curve", [[], [INF, INF]], ids=["no-tuning", "never-finite"])
def test_best_iteration_is_null_without_a_finite_best(curve):
    assert _summary(curve)["best_iteration"] is None


@pytest.mark.parametrize(("curve", "expected"), [
    ([3.0, 2.0, 2.0, 1.5, 1.5], 4),
    ([1.0, 1.0 - FOUND_TOLERANCE / 2, 1.0 - FOUND_TOLERANCE / 2], 1),  # within the tolerance
    ([1.0, 0.5, 0.8, 0.8], 2),  # a rise is no improvement: where best_iteration says 3
    ([1.0], 1),
])
def test_last_gain_iteration_is_the_last_improvement_beyond_the_tolerance(curve, expected):
    assert last_gain_iteration(curve) == expected


# --- the PSO's tie rule ---------------------------------------------------------------------
def test_the_pso_keeps_the_older_personal_and_global_best_on_ties():
    swarm = ParticleSwarm(lower=[1.0, 1.0], upper=[10.0, 10.0],
                          config=PSOConfig(particles=4, iterations=5),
                          rng=np.random.default_rng(3))
    first = swarm.ask().copy()
    costs = np.array([4.0, 3.0, 2.0, 1.0])
    swarm.tell(costs)
    np.testing.assert_array_equal(swarm.personal_best_positions, first)
    np.testing.assert_array_equal(swarm.best_position, first[3])
    second = swarm.ask().copy()
    assert (np.abs(second - first) > 1e-9).all(), "every particle moved: a swap would show"
    swarm.tell(costs)  # the same costs at new positions: every memory ties
    np.testing.assert_array_equal(swarm.personal_best_positions, first)
    np.testing.assert_array_equal(swarm.personal_best_costs, costs)
    np.testing.assert_array_equal(swarm.best_position, first[3])
    assert swarm.best_cost == 1.0
    # Strictly better replaces: particle 0 improves, the others tie again.
    third = swarm.ask().copy()
    swarm.tell([np.nextafter(4.0, 0.0), 3.0, 2.0, 1.0])
    np.testing.assert_array_equal(swarm.personal_best_positions[0], third[0])
    np.testing.assert_array_equal(swarm.personal_best_positions[1:], first[1:])
    np.testing.assert_array_equal(swarm.best_position, first[3])
    fourth = swarm.ask().copy()
    swarm.tell([0.5, 3.0, 2.0, 1.0])
    assert swarm.best_cost == 0.5
    np.testing.assert_array_equal(swarm.best_position, fourth[0])
