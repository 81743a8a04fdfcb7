"""Online tuning of (m, b, k) on a running plant, one grip cycle per candidate.

The tuner is the paper's PSO by default; ``TunerConfig.tuner`` (or a ``tuner=`` built by
:func:`~pso_mujoco.tune.tuners.make_tuner`) swaps in CMA-ES, differential evolution, TPE or
random search behind the same ask/tell interface, with the same loop, re-run of the best
and forgetting (what ``forget()`` clears per tuner: :mod:`pso_mujoco.tune.tuners`).

As on hardware, the particles are evaluated one after another on the same
simulation, with no reset between them: each grip cycle opens the jaw from
wherever the previous one left it (see :mod:`pso_mujoco.control.cycle`).

**Adaptation.** A swarm's memories (personal and global bests) were measured
in the environment of their time. From the second iteration on, the tuner
first re-runs the global best for one cycle. If that fresh ISE is worse than
the remembered one by more than ``degrade_tolerance`` (25 % by default; a
nominal → soft change makes it about 5× worse), the environment has changed:
every memory is cleared (:meth:`ParticleSwarm.forget`) and the swarm goes on
from where its particles are, now learning the new environment. Otherwise the
remembered best is kept (or lowered, if the fresh cycle did better), so the
global-best ISE never increases while the environment stays the same.

**Safety.** A cycle in which the force limit tripped, the state stopped being
finite, MuJoCo raised a warning, a reading was not finite or the travel guards
stopped the drive (no contact, travel end) scores fitness 0 (ISE = inf); the
reason is reported in the cycle's result (``failed``, ``stopped``) and the
iteration report. The evaluator brings the plant back to a safe open state
(``recovery``) and learning goes on.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from pso_mujoco.control.types import CycleResult, Params
from pso_mujoco.evaluate.protocol import Evaluator
from pso_mujoco.model.params import ObjectParams, _unknown_name_message
from pso_mujoco.tune.pso import PSOConfig, fitness_from_cost
from pso_mujoco.tune.tuners import TUNERS, Tuner, make_tuner

__all__ = [
    "Change",
    "IterationReport",
    "OnlineTuner",
    "TunerConfig",
]


@dataclass(frozen=True)
class Change:
    """An environment change in a tuning run (:meth:`OnlineTuner.run`)."""

    at: int  # the iteration (numbered from 1) before which the object changes
    to: ObjectParams  # the object from then on
    adapt: bool = True  # False: tuning stops at the change, the best so far frozen
    fallback: Params | None = None  # frozen when nothing scored before the change


@dataclass(frozen=True)
class TunerConfig:
    # The paper's swarm (24 particles, w 1.0 → 0.6, c 2.1), flying in log10(m, b, k):
    # PSOConfig's defaults, so a PSOConfig given for a budget searches the same space.
    # The box is the evaluator's controller's (Evaluator.parameters: the paper's
    # [0.01, 1000] for m, b and k).
    pso: PSOConfig = PSOConfig()
    w1: float = 1.0  # fitness weight: f = 1 / (w1 ∫e² dt)
    reevaluate_best: bool = True  # re-run the global best each iteration (adaptation)
    degrade_tolerance: float = 0.25  # forget memories when the fresh best is this much worse
    # Which tuner (pso_mujoco.tune.tuners.TUNERS). Every tuner takes its budget and search
    # space from ``pso``: ``particles`` points per iteration, ``iterations`` (PSO's inertia
    # ramp; the others ignore it) and ``log_space``; only PSO reads the rest of ``pso``.
    tuner: str = "pso"

    def __post_init__(self) -> None:
        if self.tuner not in TUNERS:
            raise ValueError(_unknown_name_message("TunerConfig.tuner", self.tuner, TUNERS))
        if not (math.isfinite(self.w1) and self.w1 > 0):
            raise ValueError(f"TunerConfig.w1 must be finite and > 0, got {self.w1!r}")
        if not (math.isfinite(self.degrade_tolerance) and self.degrade_tolerance >= 0):
            raise ValueError(
                "TunerConfig.degrade_tolerance must be finite and >= 0, got "
                f"{self.degrade_tolerance!r}"
            )


@dataclass(frozen=True)
class IterationReport:
    iteration: int  # 0-based
    inertia: float  # PSO's inertia weight for this iteration; nan for the other tuners
    best_cost: float  # N²·s, global-best ISE after this iteration
    best_fitness: float  # 1 / (w1 · best_cost)
    best: Params | None
    bangbang_fraction: float  # over this iteration's cycles
    peak_force: float  # N, highest force in this iteration's cycles
    trips: int  # cycles cut by the force limit
    failures: int  # cycles that scored 0 for any reason
    forgot: bool  # memories cleared: the re-run best had degraded
    reevaluated_cost: float | None  # fresh ISE of the previous best, if re-run
    costs: np.ndarray = field(repr=False)  # (particles,) ISE of each particle (candidate)
    sim_time: float = 0.0  # s, simulation time at the end of the iteration


class OnlineTuner:
    """A tuner (the paper's PSO by default) over the evaluator's controller parameters
    ((m, b, k) by default).

    Talks to the evaluator through :class:`~pso_mujoco.evaluate.protocol.Evaluator`
    only: online, an iteration's cycles run one after another on one running plant;
    in batch mode the evaluator may run them at once. ::

        with Plant.make(object="nominal") as plant, \
                InStepEvaluator(plant=plant, rng=rng) as evaluator:
            reports = OnlineTuner(evaluator=evaluator, rng=rng).run(12)
            # or CMA-ES, DE, TPE, random search on the same loop:
            OnlineTuner(evaluator=evaluator, rng=rng, config=TunerConfig(tuner="cma"))

    The tuner is built by :func:`~pso_mujoco.tune.tuners.make_tuner` from
    ``config.tuner`` and ``config.pso`` over the evaluator's box, seeded by ``rng``; or
    pass one as ``tuner=`` (any :class:`~pso_mujoco.tune.tuners.Tuner` over the same box),
    which then takes the place of ``config.tuner`` and ``config.pso`` (``rng`` is unused).
    It is ``self.swarm`` (the name from when it could only be PSO), also ``self.tuner``.
    """

    def __init__(self, *, evaluator: Evaluator, rng: np.random.Generator,
                 config: TunerConfig = TunerConfig(), tuner: Tuner | None = None) -> None:
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {rng!r}")
        self.evaluator = evaluator
        self.config = config
        self.space = evaluator.parameters
        lower, upper = self.space.bounds
        if tuner is None:
            pso = config.pso
            tuner = make_tuner(config.tuner, lower=lower, upper=upper,
                               population=pso.particles, iterations=pso.iterations,
                               log_space=pso.log_space, rng=rng, pso=pso)
        elif not isinstance(tuner, Tuner):
            raise TypeError(f"tuner must have the Tuner members (pso_mujoco.tune.tuners.Tuner), "
                            f"got {type(tuner).__name__}")
        elif not (np.array_equal(tuner.lower, lower) and np.array_equal(tuner.upper, upper)):
            raise ValueError(f"the tuner's box [{np.asarray(tuner.lower).tolist()}, "
                             f"{np.asarray(tuner.upper).tolist()}] is not the evaluator's "
                             f"[{lower.tolist()}, {upper.tolist()}]")
        self.swarm: Tuner = tuner
        self.frozen: Params | None = None  # what run() froze at a non-adaptive change

    @property
    def tuner(self) -> Tuner:
        """The tuner this loop drives (the same object as ``self.swarm``)."""
        return self.swarm

    # --- the loop --------------------------------------------------------------------------
    def step_iteration(self, on_cycle: Callable[[CycleResult], None] | None = None
                       ) -> IterationReport:
        """Evaluate every candidate once (after re-running the best); tell the tuner."""
        swarm = self.swarm
        forgot, fresh = False, None
        recheck = self.config.reevaluate_best and swarm.best_position is not None
        best = [self.space.make(swarm.best_position)] if recheck else []
        # ask() can come before the re-run decides on the memories: costs told after a
        # forget() are fresh, and every tuner keeps them (pso_mujoco.tune.tuners).
        candidates = [self.space.make(row) for row in swarm.ask()]
        # The best's re-run first, then the particles (online: one after another).
        results = list(self.evaluator.run_cycles(best + candidates))
        if recheck:
            fresh = results[0].cost
            if fresh > swarm.best_cost * (1.0 + self.config.degrade_tolerance):
                swarm.forget()
                forgot = True
            elif fresh < swarm.best_cost:
                swarm.update_best_cost(fresh)
        swarm_results = results[len(best):]
        costs = np.array([result.cost for result in swarm_results])
        if on_cycle:
            for result in results:
                on_cycle(result)
        snapshot = swarm.tell(costs)
        best = swarm.best_position
        return IterationReport(
            iteration=snapshot.iteration, inertia=snapshot.inertia, best_cost=swarm.best_cost,
            best_fitness=float(fitness_from_cost(swarm.best_cost, w1=self.config.w1)),
            best=None if best is None else self.space.make(best),
            bangbang_fraction=float(np.mean([r.bangbang_fraction for r in results])),
            peak_force=max(r.peak_force for r in results),
            trips=sum(r.tripped for r in results),
            failures=sum(bool(r.failed) for r in results),
            forgot=forgot, reevaluated_cost=fresh, costs=costs, sim_time=self.evaluator.time,
        )

    def run(self, iterations: int, *, change: Change | None = None,
            on_cycle: Callable[[CycleResult], None] | None = None,
            on_iteration: Callable[[IterationReport], None] | None = None,
            on_change: Callable[[int, Params | None], None] | None = None
            ) -> list[IterationReport]:
        """Run ``iterations`` tuner iterations (numbered from 1); their reports. The one
        tuning loop of the job, the studies and the reproduction.

        ``change``: the environment changes before iteration ``change.at`` (the evaluator's
        ``set_object``); with ``change.adapt`` False, tuning stops there: each later
        iteration runs one cycle with the best found before it (``change.fallback`` if
        none), frozen (non-adaptive means fixed gains). ``on_change(iteration, frozen)``
        is told after the swap (``frozen``: None when adapting).
        """
        if not (isinstance(iterations, int) and iterations >= 1):
            raise ValueError(f"iterations must be an int >= 1, got {iterations!r}")
        reports, frozen = [], None
        for number in range(1, iterations + 1):
            if change is not None and number == change.at:
                if not change.adapt:
                    frozen = self.best or change.fallback
                self.evaluator.set_object(change.to)
                if on_change:
                    on_change(number, frozen)
            if frozen is None:
                report = self.step_iteration(on_cycle=on_cycle)
            else:
                report = self._frozen_iteration(number - 1, frozen, on_cycle)
            reports.append(report)
            if on_iteration:
                on_iteration(report)
        self.frozen = frozen
        return reports

    def _frozen_iteration(self, index: int, params: Params,
                          on_cycle: Callable[[CycleResult], None] | None) -> IterationReport:
        """One cycle with the frozen parameters: the non-adaptive controller after a change."""
        (result,) = self.evaluator.run_cycles([params])
        if on_cycle:
            on_cycle(result)
        cost = result.cost
        return IterationReport(
            iteration=index, inertia=math.nan, best_cost=cost,
            best_fitness=1.0 / cost if cost > 0 else math.inf, best=params,
            bangbang_fraction=result.bangbang_fraction, peak_force=result.peak_force,
            trips=int(result.tripped), failures=int(bool(result.failed)), forgot=False,
            reevaluated_cost=None, costs=np.array([cost]), sim_time=self.evaluator.time)

    @property
    def best(self) -> Params | None:
        best = self.swarm.best_position
        return None if best is None else self.space.make(best)
