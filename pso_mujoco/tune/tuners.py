"""Tuners behind one ask/tell interface: PSO, CMA-ES, differential evolution, TPE, random.

Every tuner minimises a cost over the box ``[lower, upper]``, is seeded from an explicit
:class:`numpy.random.Generator` and is driven the same way::

    tuner = make_tuner("cma", lower=lo, upper=hi, population=24, iterations=12,
                       log_space=True, rng=np.random.default_rng(0))
    for _ in range(12):
        x = tuner.ask()                   # (population, dims), inside [lo, hi]
        tuner.tell([cost(p) for p in x])  # one cost per row, non-finite = worst
    tuner.best_position, tuner.best_cost

:class:`~pso_mujoco.tune.tuner.OnlineTuner` drives any of them (``TunerConfig.tuner``),
with the same re-run of the best and the same forgetting rule.

**One search space for all.** Each tuner searches the unit cube ``u ∈ [0, 1]^dims``
mapped affinely onto ``[lower, upper]``, or onto ``[log10 lower, log10 upper]`` with
``log_space=True`` (then ``10 ** s``); PSO flies in the same coordinates (without the unit
scaling, which does not change its numbers). Every point a tuner returns lies inside
``[lower, upper]``: the unit coordinates are clipped to the cube, the parameters to the
box, and a point on a wall is the exact bound (as :class:`ParticleSwarm` does).

**Costs.** ``tell(costs)`` takes one cost per asked point; nan and ±inf count as the
worst cost (+inf) and never become a best. The best is the lowest cost told since the last
:meth:`Tuner.forget` (ties keep the older point), as in the swarm.

**What forget() means** (the online tuner calls it when the re-run best has degraded: the
environment changed and costs measured before are stale):

* ``pso``: personal and global bests cleared; positions and velocities kept.
* ``cma``: the best record cleared. CMA-ES is not elitist: each update ranks only the
  generation just told, so it holds no stale costs; its mean, step size and covariance
  are kept (they move on with the new costs).
* ``de``: the population's stored costs set to +inf, and the best record cleared: at the
  next ``tell`` every trial (measured in the new environment) replaces its target, so the
  population is re-measured without extra evaluations. Positions are kept.
* ``tpe``: the trial history cleared (a new study with the same, seeded sampler); the
  points asked before ``forget`` and told after it are kept as the new history's first
  trials (they were measured in the new environment). TPE then samples at random until it
  has ``n_startup_trials`` again.
* ``random``: the best record cleared (it has no other memory).

``update_best_cost(cost)`` (a fresh measurement of the best point) replaces the best
record's cost for every tuner; only PSO's swarm also steers by it.

**Members only PSO has a use for.** ``current_inertia`` is PSO's inertia weight for the
next update; the others report nan (the job's fixed controller reports nan too).

**CMA-ES and numpy's global random state.** The ``cma`` package draws its samples from
numpy's global ``np.random`` by default, and seeds that global state from its ``seed``
option. :class:`CMAES` does neither: cma's ``randn`` option is given a private
Generator seeded from the caller's (so ``seed`` is not used and the global state is never
seeded), and every call into cma (construction, ask, tell) also runs on a private copy of
the global state, swapped in before and the caller's swapped back after
(:func:`_private_global_rng`), for any draw cma makes from ``np.random`` directly. Runs
are therefore reproducible and independent even when interleaved, ``copy.deepcopy`` of a
tuner continues exactly as the original, and numpy's global state is left exactly as it
was. The swap is not thread-safe against other threads that use the global ``np.random``
at the same moment.

**Differential evolution** is the classic DE/rand/1/bin generation loop written here on
the Generator (scipy's ``differential_evolution`` has no ask/tell and its solver class is
private): the first ``ask`` is the initial population, each later one a generation of
trial vectors; greedy one-to-one selection at ``tell``. A mutant coordinate outside the
cube is redrawn uniformly inside it (scipy's rule).

Imports no mujoco; ``cma`` and ``optuna`` are imported only when their tuner is built.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from pso_mujoco.model.params import _unknown_name_message
from pso_mujoco.tune.pso import (
    ParticleSwarm,
    PSOConfig,
    _as_bound,
    _frozen,
    _require_int,
    _require_real,
    _sanitise_costs,
    exp10,
    log10,
)

__all__ = [
    "CMAES",
    "MIN_POPULATION",
    "TUNERS",
    "DifferentialEvolution",
    "RandomSearch",
    "SearchBox",
    "TPE",
    "Tuner",
    "TunerIteration",
    "make_tuner",
]

#: The tuners :func:`make_tuner` builds, by name (the one registry: the job's --tuner,
#: pso_mujoco.grip's tuner=, a study grid's tuners).
TUNERS = ("pso", "cma", "de", "tpe", "random")
#: The smallest population (particles) a tuner runs with, where it needs more than one.
MIN_POPULATION = {"de": 4, "cma": 2}


@runtime_checkable
class Tuner(Protocol):
    """What :class:`~pso_mujoco.tune.tuner.OnlineTuner` needs of a tuner.

    * ``dim``, ``lower``, ``upper``: the number of parameters and the box (parameter
      space);
    * ``ask()``: the points to evaluate next, shape (population, dim), inside the box;
      repeated calls without ``tell`` return the same points;
    * ``tell(costs)``: the costs of the points last asked (one each; non-finite = worst);
      returns a snapshot with at least ``iteration``, ``inertia``, ``positions``,
      ``costs``, ``best_position`` and ``best_cost`` (:class:`TunerIteration`; PSO's
      :class:`~pso_mujoco.tune.pso.SwarmIteration` adds the velocities);
    * ``best_position`` (None while no finite cost is known) and ``best_cost`` (+inf then);
    * ``forget()``: clear the memories of costs (what that means per tuner: module doc);
    * ``update_best_cost(cost)``: a fresh measurement of the best point replaces its cost;
    * ``iteration``: completed ``tell`` calls; ``current_inertia``: PSO's inertia weight for
      the next ``tell`` (nan for the tuners without one).
    """

    @property
    def dim(self) -> int: ...

    @property
    def lower(self) -> np.ndarray: ...

    @property
    def upper(self) -> np.ndarray: ...

    @property
    def iteration(self) -> int: ...

    @property
    def current_inertia(self) -> float: ...

    @property
    def best_position(self) -> np.ndarray | None: ...

    @property
    def best_cost(self) -> float: ...

    def ask(self) -> np.ndarray: ...

    def tell(self, costs: ArrayLike) -> TunerIteration: ...

    def forget(self) -> None: ...

    def update_best_cost(self, cost: float) -> None: ...


@dataclass(frozen=True, eq=False)
class TunerIteration:
    """Snapshot returned by ``tell``; arrays are read-only copies (cf. ``SwarmIteration``)."""

    iteration: int  # 0-based index of the tell this snapshot describes
    inertia: float  # PSO's inertia weight; nan for the other tuners
    positions: np.ndarray  # (population, dim) points that were evaluated, parameter space
    costs: np.ndarray  # (population,) costs told for them; non-finite entries stored as +inf
    best_position: np.ndarray | None  # best after this tell, parameter space; None if none
    best_cost: float  # best cost after this tell (+inf if no finite cost seen yet)


class SearchBox:
    """The box ``[lower, upper]`` and the unit cube every tuner but PSO searches.

    ``u ∈ [0, 1]^dim`` maps affinely onto the search coordinates ``s ∈ [lo, hi]`` (the box,
    or its log10 with ``log_space``), and ``s`` onto the parameters (``10 ** s`` in log
    space), clipped into the box with points on a wall snapped onto the exact bound.
    """

    def __init__(self, *, lower: ArrayLike, upper: ArrayLike, log_space: bool) -> None:
        lower_arr = _as_bound("lower", lower)
        upper_arr = _as_bound("upper", upper)
        if lower_arr.shape != upper_arr.shape:
            raise ValueError(f"lower and upper must have the same shape, got {lower_arr.shape} "
                             f"and {upper_arr.shape}")
        if not np.all(lower_arr < upper_arr):
            raise ValueError(f"lower must be strictly below upper in every dimension, got "
                             f"lower={lower_arr.tolist()}, upper={upper_arr.tolist()}")
        if not isinstance(log_space, (bool, np.bool_)):
            raise ValueError(f"log_space must be a bool, got {log_space!r}")
        if log_space and not np.all(lower_arr > 0.0):
            raise ValueError(f"log_space=True requires lower > 0 in every dimension, got "
                             f"lower={lower_arr.tolist()}")
        self.lower, self.upper, self.log_space = lower_arr, upper_arr, bool(log_space)
        if self.log_space:
            self.lo, self.hi = log10(lower_arr), log10(upper_arr)
        else:
            self.lo, self.hi = lower_arr.copy(), upper_arr.copy()

    @property
    def dim(self) -> int:
        return int(self.lower.size)

    def to_parameters(self, unit: np.ndarray) -> np.ndarray:
        """Unit-cube points (n, dim) -> parameter-space points inside the box (a new array)."""
        u = np.clip(np.asarray(unit, dtype=float), 0.0, 1.0)
        s = self.lo + u * (self.hi - self.lo)
        params = exp10(s) if self.log_space else s
        params = np.clip(params, self.lower, self.upper)
        params = np.where(u <= 0.0, self.lower, params)
        return np.where(u >= 1.0, self.upper, params)


class _BoxTuner:
    """Shared bookkeeping of the tuners other than PSO: box, ask cache, best record.

    A subclass implements ``_propose() -> (n, dim)`` unit-cube points and
    ``_observe(unit, costs)`` (costs sanitised: non-finite = +inf), and may extend
    :meth:`forget`.
    """

    def __init__(self, *, box: SearchBox, population: int, rng: np.random.Generator) -> None:
        _require_int("population", population, minimum=1)
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator (e.g. "
                            f"numpy.random.default_rng(seed)), got {type(rng).__name__}: {rng!r}")
        self._box = box
        self._population = int(population)
        self._rng = rng
        self._iteration = 0
        self._pending: np.ndarray | None = None  # unit-cube points asked, not yet told
        self._best_x: np.ndarray | None = None  # parameter space
        self._best_cost = math.inf

    # ----------------------------------------------------------------- queries
    @property
    def population(self) -> int:
        """Points per ask."""
        return self._population

    @property
    def dim(self) -> int:
        return self._box.dim

    @property
    def lower(self) -> np.ndarray:
        return _frozen(self._box.lower)

    @property
    def upper(self) -> np.ndarray:
        return _frozen(self._box.upper)

    @property
    def log_space(self) -> bool:
        return self._box.log_space

    @property
    def iteration(self) -> int:
        """Number of completed :meth:`tell` calls."""
        return self._iteration

    @property
    def current_inertia(self) -> float:
        """Not applicable (PSO's inertia weight): nan."""
        return math.nan

    @property
    def best_position(self) -> np.ndarray | None:
        return None if self._best_x is None else _frozen(self._best_x)

    @property
    def best_cost(self) -> float:
        return float(self._best_cost)

    # --------------------------------------------------------------- ask/tell
    def ask(self) -> np.ndarray:
        """Points to evaluate next, (population, dim), parameter space, inside the box."""
        if self._pending is None:
            unit = np.clip(np.asarray(self._propose(), dtype=float), 0.0, 1.0)
            if unit.shape != (self._population, self.dim):  # a bug here, not the caller's
                raise AssertionError(f"{type(self).__name__} proposed shape {unit.shape}")
            self._pending = unit
        return self._box.to_parameters(self._pending)

    def tell(self, costs: ArrayLike) -> TunerIteration:
        """Report the costs of the points last asked; returns a snapshot of this iteration."""
        if self._pending is None:
            raise RuntimeError("tell() called without a preceding ask(); call ask() first")
        values = self._validate_costs(costs)
        unit = self._pending
        evaluated = self._box.to_parameters(unit)
        leader = int(np.argmin(values))
        if values[leader] < self._best_cost:  # strict: ties keep the older best
            self._best_cost = float(values[leader])
            self._best_x = evaluated[leader].copy()
        self._observe(unit, values)
        snapshot = TunerIteration(iteration=self._iteration, inertia=math.nan,
                                  positions=_frozen(evaluated), costs=_frozen(values),
                                  best_position=self.best_position, best_cost=self.best_cost)
        self._iteration += 1
        self._pending = None
        return snapshot

    # ------------------------------------------------------- memory management
    def forget(self) -> None:
        """Clear the best record (subclasses clear their own memories too)."""
        self._best_x, self._best_cost = None, math.inf

    def update_best_cost(self, cost: float) -> None:
        """Replace the best record's cost with a fresh measurement of the same point.

        A non-finite measurement drops the best altogether (as the swarm does).
        """
        if isinstance(cost, bool) or not isinstance(cost, (int, float, np.integer, np.floating)):
            raise ValueError(f"cost must be a real number, got {cost!r}")
        if self._best_x is None:
            raise RuntimeError("update_best_cost() called while no best is stored")
        if math.isfinite(float(cost)):
            self._best_cost = float(cost)
        else:
            self._best_x, self._best_cost = None, math.inf

    # ---------------------------------------------------------------- helpers
    def _validate_costs(self, costs: ArrayLike) -> np.ndarray:
        expected = (self._population,)
        try:
            values = np.array(costs, dtype=float, copy=True)
        except (TypeError, ValueError):
            raise ValueError(f"costs must be real numbers of shape {expected}, "
                             f"got {costs!r}") from None
        if values.shape != expected:
            raise ValueError(f"costs must have shape {expected} (one per asked point), "
                             f"got shape {values.shape}")
        return _sanitise_costs(values)

    def _propose(self) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def _observe(self, unit: np.ndarray, costs: np.ndarray) -> None:  # pragma: no cover
        raise NotImplementedError


class RandomSearch(_BoxTuner):
    """Uniform samples in the (log) box: the floor every tuner must beat."""

    def _propose(self) -> np.ndarray:
        return self._rng.random((self._population, self.dim))

    def _observe(self, unit: np.ndarray, costs: np.ndarray) -> None:
        pass


class DifferentialEvolution(_BoxTuner):
    """Classic DE/rand/1/bin, one generation per ask/tell (see the module doc).

    ``mutation`` is the differential weight F, ``crossover`` the crossover rate CR
    (Storn & Price's usual 0.8 and 0.9). Needs a population of at least 4 (a target and
    three other distinct members).
    """

    def __init__(self, *, box: SearchBox, population: int, rng: np.random.Generator,
                 mutation: float = 0.8, crossover: float = 0.9) -> None:
        _require_int("population", population, minimum=1)
        if population < 4:
            raise ValueError(f"differential evolution needs population >= 4 (a target and three "
                             f"distinct others), got {population!r}")
        _require_real("mutation", mutation, minimum=0.0, strict=True)
        _require_real("crossover", crossover, minimum=0.0, strict=False)
        if crossover > 1.0:
            raise ValueError(f"crossover must be in [0, 1], got {crossover!r}")
        super().__init__(box=box, population=population, rng=rng)
        self.mutation, self.crossover = float(mutation), float(crossover)
        self._members = rng.random((population, box.dim))  # unit cube
        self._member_costs = np.full(population, np.inf)
        self._measured = False  # has the initial population been told?

    @property
    def members(self) -> np.ndarray:
        """(population, dim) the current population, parameter space."""
        return _frozen(self._box.to_parameters(self._members))

    @property
    def member_costs(self) -> np.ndarray:
        """(population,) their stored costs (+inf: unknown or forgotten)."""
        return _frozen(self._member_costs)

    def _propose(self) -> np.ndarray:
        if not self._measured:
            return self._members.copy()
        n, d = self._members.shape
        rng = self._rng
        trials = np.empty_like(self._members)
        for i in range(n):
            others = rng.choice(n - 1, size=3, replace=False)
            r1, r2, r3 = others + (others >= i)  # three distinct members, none of them i
            mutant = self._members[r1] + self.mutation * (self._members[r2] - self._members[r3])
            cross = rng.random(d) < self.crossover
            cross[rng.integers(d)] = True  # at least one coordinate from the mutant
            trial = np.where(cross, mutant, self._members[i])
            outside = (trial < 0.0) | (trial > 1.0)
            redraw = rng.random(d)  # drawn always, so the stream does not depend on `outside`
            trials[i] = np.where(outside, redraw, trial)
        return trials

    def _observe(self, unit: np.ndarray, costs: np.ndarray) -> None:
        if not self._measured:
            self._member_costs = costs.copy()
            self._measured = True
            return
        better = costs <= self._member_costs  # '<=': trials drift across plateaus
        self._members[better] = unit[better]
        self._member_costs = np.where(better, costs, self._member_costs)

    def forget(self) -> None:
        """Stored costs to +inf (every next trial replaces its target); positions kept."""
        super().forget()
        self._member_costs = np.full(self._population, np.inf)


@contextmanager
def _private_global_rng(owner: CMAES) -> Iterator[None]:
    """Run the body on ``owner``'s private copy of numpy's global random state.

    The caller's global state is saved and restored whatever happens inside; the private
    state the body leaves is kept on ``owner`` for its next call.
    """
    # The legacy global state is the very thing isolated here (cma uses it): hence NPY002.
    outside = np.random.get_state()  # noqa: NPY002
    np.random.set_state(owner._global_state)  # noqa: NPY002
    try:
        yield
    finally:
        owner._global_state = np.random.get_state()  # noqa: NPY002
        np.random.set_state(outside)  # noqa: NPY002


class _Randn:
    """``np.random.randn``'s signature (``randn(d0, d1, ...)``) on a private Generator."""

    def __init__(self, generator: np.random.Generator) -> None:
        self.generator = generator

    def __call__(self, *shape: int):
        return self.generator.standard_normal(shape if shape else None)


class CMAES(_BoxTuner):
    """CMA-ES from the ``cma`` package on the unit cube, one generation per ask/tell.

    Starts at a mean drawn uniformly from the middle half of the cube ([0.25, 0.75] per
    coordinate, from the Generator) with step size ``sigma0`` (cube units, default 0.25);
    cma's ``BoundTransform`` keeps its samples in the cube, and cma's own termination
    criteria are switched off (an online run goes on as long as it is asked). Its
    random numbers come from a private Generator seeded from the caller's (``seed``),
    never from numpy's global state (module doc). Needs ``dim >= 2`` (the ``cma`` package
    does not run bounded 1-D problems) and ``population >= 2``. Non-finite costs are told
    to cma as a finite worst value for their generation (twice the largest finite
    magnitude plus one, 1 if none is finite): CMA-ES uses only the ranks within a
    generation, and cma's bookkeeping needs finite values.
    """

    def __init__(self, *, box: SearchBox, population: int, rng: np.random.Generator,
                 sigma0: float = 0.25) -> None:
        _require_int("population", population, minimum=2)
        if box.dim < 2:
            raise ValueError(f"cma needs at least 2 parameters (the cma package does not run "
                             f"bounded 1-D problems), got {box.dim}")
        _require_real("sigma0", sigma0, minimum=0.0, strict=True)
        super().__init__(box=box, population=population, rng=rng)
        import cma  # lazy: heavy, and only this tuner needs it

        self.sigma0 = float(sigma0)
        self.seed = int(rng.integers(2**32))
        private = np.random.default_rng(self.seed)
        self._global_state = np.random.RandomState(  # noqa: NPY002 - see _private_global_rng
            private.integers(2**32)).get_state()
        x0 = rng.uniform(0.25, 0.75, size=box.dim)
        options = {"bounds": [0.0, 1.0], "popsize": self._population,
                   "randn": _Randn(private), "seed": math.nan,  # nan: cma seeds nothing
                   "verbose": -9, "verb_log": 0, "verb_disp": 0,
                   "tolfun": 0.0, "tolfunhist": 0.0, "tolflatfitness": math.inf,
                   "tolx": 0.0, "tolstagnation": math.inf, "tolconditioncov": math.inf}
        with _private_global_rng(self):
            self._es = cma.CMAEvolutionStrategy(x0, self.sigma0, options)
        self._asked: list | None = None

    @property
    def strategy(self):
        """The underlying ``cma.CMAEvolutionStrategy`` (read it; calling it bypasses the
        global-state swap)."""
        return self._es

    def _propose(self) -> np.ndarray:
        with _private_global_rng(self):
            self._asked = self._es.ask()
        return np.array(self._asked, dtype=float)

    def _observe(self, unit: np.ndarray, costs: np.ndarray) -> None:
        finite = np.isfinite(costs)
        worst = 2.0 * float(np.max(np.abs(costs[finite]))) + 1.0 if finite.any() else 1.0
        told = np.where(finite, costs, worst)
        with _private_global_rng(self):
            self._es.tell(self._asked, told.tolist())
        self._asked = None


class TPE(_BoxTuner):
    """Optuna's TPE sampler through ``study.ask()`` / ``study.tell()``, ``population``
    trials per ask, on the unit cube (``x0``, ``x1``, ... uniform in [0, 1]).

    The sampler is seeded from the Generator; multivariate TPE with the constant liar (the
    trials of one ask see each other as pending), as optuna 5 does by default but set
    explicitly. Non-finite costs are told as +inf (optuna keeps them as complete trials,
    the worst). Optuna's INFO logging is silenced (raised to WARNING) when one is built.
    """

    def __init__(self, *, box: SearchBox, population: int, rng: np.random.Generator,
                 n_startup_trials: int = 10) -> None:
        _require_int("n_startup_trials", n_startup_trials, minimum=0)
        super().__init__(box=box, population=population, rng=rng)
        import optuna  # lazy: heavy, and only this tuner needs it

        if optuna.logging.get_verbosity() < optuna.logging.WARNING:
            optuna.logging.set_verbosity(optuna.logging.WARNING)
        self.seed = int(rng.integers(2**32))
        self._sampler = optuna.samplers.TPESampler(seed=self.seed, multivariate=True,
                                                   constant_liar=True,
                                                   n_startup_trials=n_startup_trials)
        self._distributions = {f"x{i}": optuna.distributions.FloatDistribution(0.0, 1.0)
                               for i in range(box.dim)}
        self._study = self._new_study()
        self._trials: list | None = None  # asked, not yet told
        self._trials_study = None  # the study they were asked from

    def _new_study(self):
        import optuna

        return optuna.create_study(direction="minimize", sampler=self._sampler)

    @property
    def study(self):
        """The current optuna study (its trials are the TPE's memory)."""
        return self._study

    def _propose(self) -> np.ndarray:
        self._trials = [self._study.ask(self._distributions) for _ in range(self._population)]
        self._trials_study = self._study
        return np.array([[trial.params[name] for name in self._distributions]
                         for trial in self._trials], dtype=float)

    def _observe(self, unit: np.ndarray, costs: np.ndarray) -> None:
        study, trials = self._trials_study, self._trials
        for trial, cost in zip(trials, costs, strict=True):
            study.tell(trial, float(cost))
        if study is not self._study:  # forgotten after the ask: the fresh costs stay
            import optuna

            for trial, cost in zip(trials, costs, strict=True):
                self._study.add_trial(optuna.trial.create_trial(
                    params=dict(trial.params), distributions=dict(self._distributions),
                    value=float(cost)))
        self._trials = self._trials_study = None

    def forget(self) -> None:
        """A new study (empty history) with the same sampler; see the module doc."""
        super().forget()
        self._study = self._new_study()


def make_tuner(name: str, *, lower: ArrayLike, upper: ArrayLike, population: int,
               iterations: int, log_space: bool, rng: np.random.Generator,
               pso: PSOConfig | None = None) -> Tuner:
    """Build the tuner ``name`` (one of :data:`TUNERS`) over ``[lower, upper]``.

    ``population``: points per ask (PSO's particles); ``iterations``: the budget in
    asks, which only PSO reads (its inertia ramp); ``log_space``: search log10 of the box.
    ``pso``: PSO's other hyper-parameters (c1, c2, inertia, velocity divisor; the paper's
    by default), whose ``particles``, ``iterations`` and ``log_space`` are replaced by the
    arguments. ``rng`` seeds the tuner; the tuner keeps drawing from it.
    """
    if name not in TUNERS:
        raise ValueError(_unknown_name_message("tuner", name, TUNERS))
    _require_int("iterations", iterations, minimum=1)
    if name == "pso":
        config = dataclasses.replace(pso if pso is not None else PSOConfig(),
                                     particles=population, iterations=iterations,
                                     log_space=log_space)
        return ParticleSwarm(lower=lower, upper=upper, config=config, rng=rng)
    box = SearchBox(lower=lower, upper=upper, log_space=log_space)
    kinds = {"cma": CMAES, "de": DifferentialEvolution, "tpe": TPE, "random": RandomSearch}
    return kinds[name](box=box, population=population, rng=rng)
