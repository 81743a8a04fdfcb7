"""The tuners behind one ask/tell interface (pso_mujoco.tune.tuners, issue 13 item 1).

Each tuner: seeded reruns are identical; it converges on a known quadratic in log space;
its points never leave the box; it drives the unchanged OnlineTuner on a user's
pure-numpy rig and on the nominal MuJoCo plant. "pso" is the frozen ParticleSwarm, bit for
bit; CMA-ES neither reads nor disturbs numpy's global random state.
"""

from __future__ import annotations

import copy
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pso_mujoco.evaluate.online import InStepEvaluator
from pso_mujoco.model.params import object_params
from pso_mujoco.model.plant import Plant
from pso_mujoco.studies.toy import ToyRig
from pso_mujoco.tune.pso import ParticleSwarm, PSOConfig
from pso_mujoco.tune.tuner import OnlineTuner, TunerConfig
from pso_mujoco.tune.tuners import TPE, TUNERS, DifferentialEvolution, Tuner, make_tuner

LOWER, UPPER = np.full(3, 0.01), np.full(3, 1000.0)  # the paper's (m, b, k) box
INFORMED = ("pso", "cma", "de", "tpe")  # the tuners that must beat random search


def build(name: str, *, seed: int, population: int = 12, iterations: int = 20,
          lower=LOWER, upper=UPPER, log_space: bool = True) -> Tuner:
    return make_tuner(name, lower=lower, upper=upper, population=population,
                      iterations=iterations, log_space=log_space,
                      rng=np.random.default_rng(seed))


def log_quadratic(points: np.ndarray, optimum=(0.1, 20.0, 3.0)) -> np.ndarray:
    """Squared distance in decades to ``optimum``: the (m, b, k) box's natural metric."""
    return np.sum((np.log10(points) - np.log10(optimum)) ** 2, axis=1)


def history(tuner: Tuner, objective, iterations: int) -> tuple[list, list]:
    asked, bests = [], []
    for _ in range(iterations):
        points = tuner.ask()
        asked.append(points)
        tuner.tell(objective(points))
        bests.append((tuner.best_cost, tuner.best_position))
    return asked, bests


# --- names -------------------------------------------------------------------------------
def test_names_and_unknown_names():
    assert TUNERS == ("pso", "cma", "de", "tpe", "random")
    with pytest.raises(ValueError, match=r"unknown tuner 'cmaes'.*did you mean 'cma'\?"):
        build("cmaes", seed=0)
    with pytest.raises(ValueError, match=r"did you mean 'pso'\?"):
        TunerConfig(tuner="psoo")
    for name in TUNERS:
        assert isinstance(build(name, seed=0, population=4), Tuner)


def test_tuners_import_no_mujoco_and_load_cma_and_optuna_lazily():
    code = ("import sys, pso_mujoco.tune.tuners, pso_mujoco.tune.tuner\n"
            "print(sorted(m for m in ('mujoco', 'cma', 'optuna') if m in sys.modules))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert done.stdout.strip() == "[]"


# --- seeding -----------------------------------------------------------------------------
@pytest.mark.parametrize("name", TUNERS)
def test_seeded_reruns_are_identical(name):
    runs = [history(build(name, seed=seed, population=6), log_quadratic, 5)
            for seed in (11, 11, 12)]
    (asked_a, best_a), (asked_b, best_b), (asked_c, _) = runs
    assert all(np.array_equal(a, b) for a, b in zip(asked_a, asked_b, strict=True))
    assert [c for c, _ in best_a] == [c for c, _ in best_b]
    assert all(np.array_equal(a, b) for (_, a), (_, b) in zip(best_a, best_b, strict=True))
    assert not np.array_equal(asked_a[-1], asked_c[-1])  # another seed, another run


@pytest.mark.parametrize("name", TUNERS)
def test_a_deep_copy_goes_on_as_the_original(name):
    # The reproduction study restarts each mid-run change from a deep copy of the tuner.
    tuner = build(name, seed=8, population=6)
    history(tuner, log_quadratic, 2)
    twin = copy.deepcopy(tuner)
    (asked, bests), (twin_asked, twin_bests) = (history(t, log_quadratic, 3)
                                                for t in (tuner, twin))
    assert all(np.array_equal(a, b) for a, b in zip(asked, twin_asked, strict=True))
    assert [c for c, _ in bests] == [c for c, _ in twin_bests]


def test_pso_tuner_is_the_particle_swarm_bit_for_bit():
    config = PSOConfig(particles=7, iterations=6, log_space=True, c1=1.9)
    swarm = ParticleSwarm(lower=LOWER, upper=UPPER, config=config,
                          rng=np.random.default_rng(4))
    tuner = make_tuner("pso", lower=LOWER, upper=UPPER, population=7, iterations=6,
                       log_space=True, rng=np.random.default_rng(4),
                       pso=PSOConfig(c1=1.9))
    assert type(tuner) is ParticleSwarm and tuner.config == config
    for _ in range(6):
        points = swarm.ask()
        assert np.array_equal(points, tuner.ask())
        a, b = swarm.tell(log_quadratic(points)), tuner.tell(log_quadratic(points))
        assert np.array_equal(a.velocities, b.velocities) and a.inertia == b.inertia
    assert swarm.best_cost == tuner.best_cost
    assert np.array_equal(swarm.best_position, tuner.best_position)
    # OnlineTuner's default builds the swarm of TunerConfig().pso exactly.
    rig = ToyRig()
    default = OnlineTuner(evaluator=rig, rng=np.random.default_rng(0))
    assert type(default.swarm) is ParticleSwarm and default.tuner is default.swarm
    assert default.swarm.config == TunerConfig().pso
    reference = ParticleSwarm(lower=rig.parameters.bounds[0], upper=rig.parameters.bounds[1],
                              config=TunerConfig().pso, rng=np.random.default_rng(0))
    assert np.array_equal(default.swarm.ask(), reference.ask())


def test_cma_runs_are_independent_and_leave_numpys_global_state_alone():
    np.random.seed(1234)  # noqa: NPY002 - the global state is what this test is about
    before = np.random.get_state()  # noqa: NPY002
    alone = history(build("cma", seed=5, population=6), log_quadratic, 6)
    assert _same_state(np.random.get_state(), before)  # noqa: NPY002
    # Two runs with the same seed, interleaved with each other and with global draws.
    a, b = build("cma", seed=5, population=6), build("cma", seed=5, population=6)
    other = build("cma", seed=6, population=6)
    np.random.seed(99)  # noqa: NPY002 - a caller reseeding between cma calls changes nothing
    draws = []
    runs = {id(a): [], id(b): []}
    for _ in range(6):
        for tuner in (a, other, b):
            points = tuner.ask()
            draws.append(np.random.random())  # noqa: NPY002
            tuner.tell(log_quadratic(points))
            if id(tuner) in runs:
                runs[id(tuner)].append(points)
    for run in runs.values():
        assert all(np.array_equal(x, y) for x, y in zip(run, alone[0], strict=True))
    assert a.best_cost == b.best_cost == alone[1][-1][0]
    np.random.seed(99)  # noqa: NPY002
    assert draws == [np.random.random() for _ in draws]  # noqa: NPY002


def _same_state(x, y) -> bool:
    return x[0] == y[0] and np.array_equal(x[1], y[1]) and tuple(x[2:]) == tuple(y[2:])


# --- convergence and bounds --------------------------------------------------------------
#: 12 points × 20 iterations = 240 evaluations. Tolerance: squared distance to the
#: optimum (0.1, 20, 3) in decades, 0.1 (|Δ log10| ≤ 0.32 summed in quadrature, each
#: coordinate within about a factor of 2). Random search gets 0.13 to 0.23 on this budget
#: (seeds 0 to 2): it is held only to beating the mean of the box (0.5) and losing to
#: every other tuner.
QUADRATIC_TOLERANCE = 0.1


@pytest.fixture(scope="module")
def quadratic_bests() -> dict[str, float]:
    bests = {}
    for name in TUNERS:
        tuner = build(name, seed=0)
        history(tuner, log_quadratic, 20)
        assert np.all((tuner.best_position >= LOWER) & (tuner.best_position <= UPPER))
        bests[name] = tuner.best_cost
    return bests


@pytest.mark.parametrize("name", INFORMED)
def test_converges_on_a_log_space_quadratic(name, quadratic_bests):
    assert quadratic_bests[name] <= QUADRATIC_TOLERANCE, quadratic_bests
    assert quadratic_bests[name] < quadratic_bests["random"], quadratic_bests


def test_random_search_is_the_floor_on_the_quadratic(quadratic_bests):
    assert QUADRATIC_TOLERANCE < quadratic_bests["random"] < 0.5, quadratic_bests


#: A box whose walls 10 ** log10(wall) misses by an ulp (0.3, 7.7, 400: see pso.py).
ODD_LOWER, ODD_UPPER = np.array([0.01, 0.3, 1e-3]), np.array([1000.0, 7.7, 400.0])
LINEAR_LOWER, LINEAR_UPPER = np.array([-5.0, 0.0, 1e-3]), np.array([5.0, 0.3, 2.0])


@pytest.mark.parametrize("name", TUNERS)
@settings(max_examples=5, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), log_space=st.booleans(),
       pull=st.sampled_from(["lower corner", "upper corner", "mixed", "noise"]))
def test_points_never_leave_the_box(name, seed, log_space, pull):
    lower, upper = (ODD_LOWER, ODD_UPPER) if log_space else (LINEAR_LOWER, LINEAR_UPPER)
    tuner = build(name, seed=seed, population=6, lower=lower, upper=upper,
                  log_space=log_space)
    noise = np.random.default_rng(seed)
    signs = {"lower corner": [1, 1, 1], "upper corner": [-1, -1, -1],
             "mixed": [1, -1, 1], "noise": [0, 0, 0]}[pull]

    def pulled(points):  # drives the tuner onto walls; failures (inf, nan) mixed in
        unit = (points - lower) / (upper - lower)
        cost = unit @ np.array(signs, dtype=float) + noise.random(len(points))
        cost[noise.random(len(points)) < 0.2] = noise.choice([np.inf, np.nan])
        return cost

    for _ in range(8):
        points = tuner.ask()
        assert points.shape == (6, 3)
        assert np.all((points >= lower) & (points <= upper)), (name, points)
        tuner.tell(pulled(points))
    best = tuner.best_position
    assert best is None or np.all((best >= lower) & (best <= upper))


# --- forgetting --------------------------------------------------------------------------
@pytest.mark.parametrize("name", TUNERS)
def test_forget_between_ask_and_tell_keeps_only_the_fresh_costs(name):
    # The online tuner's order: ask, re-run the best, forget, tell.
    tuner = build(name, seed=3, population=6)
    history(tuner, log_quadratic, 3)
    assert math.isfinite(tuner.best_cost)
    points = tuner.ask()
    tuner.forget()
    assert tuner.best_position is None and tuner.best_cost == math.inf
    fresh = log_quadratic(points) + 10.0  # a changed environment: every cost higher
    tuner.tell(fresh)
    assert tuner.best_cost == fresh.min()
    assert np.array_equal(tuner.best_position, points[np.argmin(fresh)])
    if isinstance(tuner, DifferentialEvolution):
        assert np.array_equal(np.sort(tuner.member_costs), np.sort(fresh))
    if isinstance(tuner, TPE):
        assert sorted(t.value for t in tuner.study.trials) == sorted(fresh.tolist())
    tuner.update_best_cost(fresh.min() - 1.0)
    assert tuner.best_cost == fresh.min() - 1.0
    tuner.update_best_cost(math.nan)  # a failed re-run drops the best
    assert tuner.best_position is None


# --- the online loop ---------------------------------------------------------------------
@pytest.mark.parametrize("name", TUNERS)
def test_each_tuner_drives_the_online_tuner_on_a_users_rig(name):
    rig = ToyRig()
    config = TunerConfig(tuner=name, pso=PSOConfig(particles=6, iterations=3))
    tuner = OnlineTuner(evaluator=rig, rng=np.random.default_rng(2), config=config)
    reports = tuner.run(2)
    rig.set_object(object_params("soft"))  # a change: the re-run best may degrade
    reports += tuner.run(1)
    assert all(math.isfinite(r.best_cost) and r.costs.shape == (6,) for r in reports)
    assert reports[0].best_cost >= reports[1].best_cost  # no forgetting without a change
    assert [r.iteration for r in reports] == [0, 1, 2]
    assert all(math.isnan(r.inertia) != (name == "pso") for r in reports)
    assert rig.time == pytest.approx(reports[-1].sim_time)
    assert tuner.best is not None


def test_a_tuner_built_by_make_tuner_is_passed_in():
    rig = ToyRig()
    lower, upper = rig.parameters.bounds
    de = make_tuner("de", lower=lower, upper=upper, population=5, iterations=2,
                    log_space=True, rng=np.random.default_rng(0))
    tuner = OnlineTuner(evaluator=rig, rng=np.random.default_rng(1), tuner=de)
    assert tuner.tuner is de and math.isfinite(tuner.run(2)[-1].best_cost)
    with pytest.raises(ValueError, match="is not the evaluator's"):
        OnlineTuner(evaluator=rig, rng=np.random.default_rng(1),
                    tuner=build("random", seed=0, lower=lower, upper=upper * 2))
    with pytest.raises(TypeError, match="Tuner members"):
        OnlineTuner(evaluator=rig, rng=np.random.default_rng(1), tuner=object())


#: The nominal MuJoCo plant, online: 8 candidates × 8 iterations (+ 7 re-runs of the best),
#: about 70 grip cycles and 5 s per tuner here.
ONLINE_PARTICLES, ONLINE_ITERATIONS, ONLINE_SEED = 8, 8, 0


def test_every_tuner_tunes_the_nominal_plant_online():
    """The weaker, honest claim: the informed tuners beat random search as a group.

    "Each of PSO, CMA-ES, DE and TPE beats random search's best" does not hold at any
    budget this test can afford. Measured (best ISE, N²·s; the offline optimum re-measures
    0.062 to 0.063; random search reaches 0.067 to 0.11): at 8 × 8, seeds 0 to 6, PSO lost
    to random on 2 seeds (by 3 % and 1 %), DE on 1 (3 %), CMA-ES and TPE on none; at
    12 × 12, seeds 0 to 2, PSO lost on 1 (0.5 %) and CMA-ES on 1 (21 %: a slow start on
    the m, b ≈ 0.01 plateau). Near the optimum the nominal ISE is flat and an online re-run
    differs from the first by a few per cent. What held on every one of those 10 runs,
    and is asserted here: the median of the four informed tuners' bests beats random's,
    and none of them is more than 1.5 × random's (the worst ratio seen was 1.21).
    """
    bests = {}
    for name in TUNERS:
        rng = np.random.default_rng(ONLINE_SEED)
        config = TunerConfig(tuner=name, pso=PSOConfig(particles=ONLINE_PARTICLES,
                                                       iterations=ONLINE_ITERATIONS,
                                                       log_space=True))
        with Plant.make(object="nominal") as plant, \
                InStepEvaluator(plant=plant, rng=rng) as evaluator:
            reports = OnlineTuner(evaluator=evaluator, rng=rng, config=config).run(
                ONLINE_ITERATIONS)
        bests[name] = reports[-1].best_cost
    assert all(math.isfinite(cost) and cost > 0 for cost in bests.values()), bests
    informed = [bests[name] for name in INFORMED]
    assert np.median(informed) < bests["random"], bests
    assert max(informed) <= 1.5 * bests["random"], bests
