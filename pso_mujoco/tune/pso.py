"""Global-best particle swarm optimiser with an ask/tell interface (pure numpy).

The swarm *minimises* a cost.  The paper scores a particle by the fitness
``f = 1 / (w1 * ISE)`` and maximises it; for any ``w1 > 0`` the map
``cost -> 1 / (w1 * cost)`` is strictly decreasing on ``cost >= 0``, so
maximising ``f`` selects exactly the same particles as minimising ``cost``.
The caller therefore passes ISE-type costs to :meth:`ParticleSwarm.tell`;
:func:`fitness_from_cost` converts costs to the paper's fitness for reporting.

Update rule (iteration ``t``, particle ``i``, dimension ``d``)::

    v <- w(t) * v + c1 * r1 * (p_i - x) + c2 * r2 * (g - x)
    v <- clip(v, -vmax, vmax)
    x <- x + v, then the boundary rule below

``r1, r2 ~ U[0, 1)`` are drawn afresh per particle and per dimension from the
caller's :class:`numpy.random.Generator` at every update, so the same seed
reproduces the same history exactly.

Paper settings (the defaults of :class:`PSOConfig`): 24 particles, inertia
decreasing linearly from 1.0 to 0.6 over the iteration budget, ``c1 = c2 = 2.1``
and a "velocity divisor" of 2.  We read the divisor as a per-dimension velocity
clamp ``|v_d| <= (upper_d - lower_d) / velocity_divisor``: the paper gives no
other use for it and this is the usual way a range-relative ``vmax`` is set.

Boundary rule ("absorbing wall"): after the position update every coordinate
that left the box (or landed exactly on its wall) is clipped onto the wall and
the velocity component that took it there is set to zero, so the particle rests
on the wall until the attractors pull it back inside.

Log space: with ``log_space=True`` (the default, the one default of the package: the
tuner, the job and the studies take it from here) the swarm flies in ``log10`` coordinates
(the (m, b, k) box [0.01, 1000] spans five decades, and a uniform search would
almost never sample the lowest two).  Bounds, the velocity clamp and the
boundary rule then all apply to the ``log10`` values; :meth:`ParticleSwarm.ask`
and every position the swarm reports are in parameter space (``10 ** x``).
Velocities are always reported in search-space units. The map is :func:`exp10` and
:func:`log10`, element by element through the C library: numpy's own ``np.power`` and
``np.log10`` dispatch on the CPU (AVX-512 code rounds differently from AVX2's), which moved
the swarm's last bits, and after a few iterations its costs, from one machine to another.

Note on stability: with ``c1 + c2 = 4.2`` and ``w >= 0.6`` the classic PSO
recurrence is not order-2 stable (that needs ``c1 + c2 < 24 (1 - w^2) / (7 - 5 w)``,
about 3.84 at ``w = 0.6``), so with the paper's constants the swarm does not
collapse onto a point: the velocity clamp bounds it and the global best keeps
improving by sampling around the attractors.  This suits online re-tuning.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "PSOConfig",
    "ParticleSwarm",
    "SwarmIteration",
    "exp10",
    "fitness_from_cost",
    "log10",
]


def exp10(x: ArrayLike) -> np.ndarray:
    """``10 ** x`` element by element, as Python's float power computes it (the C
    library's ``pow``), the same on every CPU numpy may dispatch to (module docstring)."""
    x = np.asarray(x, dtype=float)
    return np.array([10.0 ** v for v in x.ravel().tolist()], dtype=float).reshape(x.shape)


def log10(x: ArrayLike) -> np.ndarray:
    """``log10(x)`` element by element through ``math.log10``, as :func:`exp10`."""
    x = np.asarray(x, dtype=float)
    return np.array([math.log10(v) for v in x.ravel().tolist()], dtype=float).reshape(x.shape)


def _require_int(name: str, value: object, *, minimum: int) -> None:
    """Raise unless ``value`` is an integer (not a bool) of at least ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")


def _require_real(name: str, value: object, *, minimum: float, strict: bool) -> None:
    """Raise unless ``value`` is a finite real number above (or at) ``minimum``."""
    relation = ">" if strict else ">="
    allowed = f"a finite number {relation} {minimum}"
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be {allowed}, got {value!r}")
    number = float(value)
    too_small = number <= minimum if strict else number < minimum
    if not math.isfinite(number) or too_small:
        raise ValueError(f"{name} must be {allowed}, got {value!r}")


@dataclass(frozen=True)
class PSOConfig:
    """Swarm hyper-parameters; the defaults are the paper's settings but for the search
    space: log10 of the box (the paper searched linearly: ``log_space=False``), which needs
    a box with lower > 0 (a swarm over one that is not says so)."""

    particles: int = 24  # swarm size (number of candidate parameter vectors per iteration)
    iterations: int = 12  # iteration budget [updates]: sets the length of the inertia ramp
    inertia_start: float = 1.0  # inertia weight used by the first update [-]
    inertia_end: float = 0.6  # inertia weight of the last update within the budget [-]
    c1: float = 2.1  # cognitive acceleration constant (pull to personal best) [-]
    c2: float = 2.1  # social acceleration constant (pull to global best) [-]
    velocity_divisor: float = 2.0  # |v_d| <= (upper_d - lower_d) / velocity_divisor
    # Search log10 of the parameters (needs lower > 0): the (m, b, k) box spans five decades
    # and a linear search almost never samples the lowest two (docs/reports/reproduction.md
    # measures both). The package's one default: TunerConfig, JobConfig and the study Grid
    # read it from here.
    log_space: bool = True

    def __post_init__(self) -> None:
        _require_int("particles", self.particles, minimum=1)
        _require_int("iterations", self.iterations, minimum=1)
        _require_real("inertia_start", self.inertia_start, minimum=0.0, strict=False)
        _require_real("inertia_end", self.inertia_end, minimum=0.0, strict=False)
        _require_real("c1", self.c1, minimum=0.0, strict=False)
        _require_real("c2", self.c2, minimum=0.0, strict=False)
        _require_real("velocity_divisor", self.velocity_divisor, minimum=0.0, strict=True)
        if not isinstance(self.log_space, (bool, np.bool_)):
            raise ValueError(f"log_space must be a bool, got {self.log_space!r}")

    def inertia(self, iteration: int) -> float:
        """Inertia weight used by update number ``iteration`` (0-based).

        ``w(t) = start + (end - start) * t / (iterations - 1)`` for
        ``t < iterations``; the first update uses exactly ``inertia_start`` and
        the last one in the budget exactly ``inertia_end``.  Beyond the budget
        (the online tuner may run longer) the final scheduled value is held.
        With ``iterations == 1`` the schedule is a single step, so the weight is
        ``inertia_start`` throughout.
        """
        try:
            t = operator.index(iteration)
        except TypeError:
            raise ValueError(f"iteration must be an integer >= 0, got {iteration!r}") from None
        if isinstance(iteration, bool) or t < 0:
            raise ValueError(f"iteration must be an integer >= 0, got {iteration!r}")
        last = self.iterations - 1
        if last == 0:
            return float(self.inertia_start)
        if t >= last:
            # Returned directly so the final weight is exact, not start + (end - start) * 1.
            return float(self.inertia_end)
        return float(self.inertia_start + (self.inertia_end - self.inertia_start) * t / last)


@dataclass(frozen=True, eq=False)
class SwarmIteration:
    """Snapshot returned by :meth:`ParticleSwarm.tell`; all arrays are read-only copies.

    The swarm keeps no history itself: callers that want one store these
    snapshots (in a bounded container if the run is open-ended).
    """

    iteration: int  # 0-based index of the update this snapshot describes
    inertia: float  # inertia weight w(iteration) used by that update [-]
    positions: np.ndarray  # (particles, dim) positions that were evaluated, parameter space
    costs: np.ndarray  # (particles,) costs told for them; non-finite entries stored as +inf
    velocities: np.ndarray  # (particles, dim) velocities after the update, search-space units
    best_position: np.ndarray | None  # global best after this tell, parameter space; None if none
    best_cost: float  # global best cost after this tell (+inf if no finite cost seen yet)


def _frozen(array: np.ndarray) -> np.ndarray:
    """Read-only copy, so snapshots and properties cannot alias swarm state."""
    out = np.array(array, dtype=float, copy=True)
    out.setflags(write=False)
    return out


def _as_bound(name: str, value: ArrayLike) -> np.ndarray:
    """Convert a bound to a finite, non-empty 1-D float array or raise naming it."""
    try:
        array = np.array(value, dtype=float, copy=True)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 1-D array of finite numbers, got {value!r}") from None
    if array.ndim != 1 or array.size == 0:
        raise ValueError(
            f"{name} must be a non-empty 1-D array, got shape {array.shape} ({value!r})"
        )
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must contain only finite numbers, got {array.tolist()}")
    return array


def _sanitise_costs(costs: np.ndarray) -> np.ndarray:
    """Map every non-finite cost (nan, +inf, -inf) to +inf, the worst possible value.

    ``-inf`` is included on purpose: it would become an unbeatable global best
    and usually comes from a numerical failure rather than a perfect controller.
    """
    return np.where(np.isfinite(costs), costs, np.inf)


class ParticleSwarm:
    """Global-best PSO over the box ``[lower, upper]`` driven by ``ask`` / ``tell``.

    Typical loop::

        swarm = ParticleSwarm(lower=lo, upper=hi, config=PSOConfig(), rng=rng)  # lo > 0
        for _ in range(swarm.config.iterations):
            x = swarm.ask()                  # (particles, dim), inside [lo, hi]
            swarm.tell([cost(p) for p in x])  # moves the swarm
        swarm.best_position, swarm.best_cost
    """

    def __init__(
        self,
        *,
        lower: ArrayLike,
        upper: ArrayLike,
        config: PSOConfig,
        rng: np.random.Generator,
    ) -> None:
        if not isinstance(config, PSOConfig):
            raise TypeError(f"config must be a PSOConfig, got {type(config).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise TypeError(
                f"rng must be a numpy.random.Generator (e.g. numpy.random.default_rng(seed)), "
                f"got {type(rng).__name__}: {rng!r}"
            )
        lower_arr = _as_bound("lower", lower)
        upper_arr = _as_bound("upper", upper)
        if lower_arr.shape != upper_arr.shape:
            raise ValueError(
                f"lower and upper must have the same shape, got {lower_arr.shape} "
                f"and {upper_arr.shape}"
            )
        if not np.all(lower_arr < upper_arr):
            raise ValueError(
                f"lower must be strictly below upper in every dimension, got "
                f"lower={lower_arr.tolist()}, upper={upper_arr.tolist()}"
            )
        if config.log_space and not np.all(lower_arr > 0.0):
            raise ValueError(
                f"log_space=True (PSOConfig's default) requires lower > 0 in every dimension, "
                f"got lower={lower_arr.tolist()}: for a linear search pass "
                f"PSOConfig(log_space=False)"
            )

        self._config = config
        self._rng = rng
        self._lower = lower_arr
        self._upper = upper_arr
        if config.log_space:
            self._lo, self._hi = log10(lower_arr), log10(upper_arr)
        else:
            self._lo, self._hi = lower_arr.copy(), upper_arr.copy()
        self._vmax = (self._hi - self._lo) / config.velocity_divisor

        shape = (config.particles, lower_arr.size)
        self._x = rng.uniform(self._lo, self._hi, size=shape)
        self._v = rng.uniform(-self._vmax, self._vmax, size=shape)
        self._iteration = 0
        self._asked = False
        self._clear_memories()

    # ----------------------------------------------------------------- queries
    @property
    def config(self) -> PSOConfig:
        """The hyper-parameters this swarm was built with."""
        return self._config

    @property
    def dim(self) -> int:
        """Number of optimised parameters."""
        return int(self._lower.size)

    @property
    def lower(self) -> np.ndarray:
        """Lower bound, parameter space (read-only copy)."""
        return _frozen(self._lower)

    @property
    def upper(self) -> np.ndarray:
        """Upper bound, parameter space (read-only copy)."""
        return _frozen(self._upper)

    @property
    def max_velocity(self) -> np.ndarray:
        """Per-dimension velocity clamp, search-space units (read-only copy)."""
        return _frozen(self._vmax)

    @property
    def iteration(self) -> int:
        """Number of completed :meth:`tell` calls (= index of the next update)."""
        return self._iteration

    @property
    def current_inertia(self) -> float:
        """Inertia weight the next :meth:`tell` will use."""
        return self._config.inertia(self._iteration)

    def inertia(self, iteration: int) -> float:
        """Inertia weight of update ``iteration``; see :meth:`PSOConfig.inertia`."""
        return self._config.inertia(iteration)

    @property
    def velocities(self) -> np.ndarray:
        """Current velocities, search-space units (read-only copy)."""
        return _frozen(self._v)

    @property
    def best_position(self) -> np.ndarray | None:
        """Global best position in parameter space, or None if no finite cost is known."""
        if not np.isfinite(self._best_cost):
            return None
        return _frozen(self._to_parameters(self._best_x))

    @property
    def best_cost(self) -> float:
        """Global best cost (+inf while no finite cost is known)."""
        return float(self._best_cost)

    @property
    def personal_best_positions(self) -> np.ndarray:
        """(particles, dim) personal bests, parameter space; rows are nan without a memory."""
        known = np.isfinite(self._pbest_cost)[:, None]
        return _frozen(np.where(known, self._to_parameters(self._pbest_x), np.nan))

    @property
    def personal_best_costs(self) -> np.ndarray:
        """(particles,) personal best costs (+inf without a memory)."""
        return _frozen(self._pbest_cost)

    # --------------------------------------------------------------- ask/tell
    def ask(self) -> np.ndarray:
        """Positions to evaluate next, shape (particles, dim), parameter space.

        Always inside ``[lower, upper]``.  Repeated calls without :meth:`tell`
        return the same positions.
        """
        self._asked = True
        return self._to_parameters(self._x)

    def tell(self, costs: ArrayLike) -> SwarmIteration:
        """Report the costs of the positions last returned by :meth:`ask`, then move.

        Non-finite costs are treated as +inf (worst) and never become a best.
        Returns a snapshot of this iteration; the swarm keeps no history.
        """
        if not self._asked:
            raise RuntimeError("tell() called without a preceding ask(); call ask() first")
        values = self._validate_costs(costs)
        evaluated = self._to_parameters(self._x)
        self._remember(values)
        inertia = self.current_inertia
        self._move(inertia)
        snapshot = SwarmIteration(
            iteration=self._iteration,
            inertia=inertia,
            positions=_frozen(evaluated),
            costs=_frozen(values),
            velocities=_frozen(self._v),
            best_position=self.best_position,
            best_cost=self.best_cost,
        )
        self._iteration += 1
        self._asked = False
        return snapshot

    # ------------------------------------------------------- memory management
    def forget(self) -> None:
        """Clear personal and global best memories; positions and velocities are kept.

        For the online tuner when the environment changes: costs measured in
        the old environment would otherwise block every new, higher cost.
        """
        self._clear_memories()

    def update_best_cost(self, cost: float) -> None:
        """Replace the stored global-best cost with a fresh measurement of the same position.

        A non-finite measurement drops the global best altogether.  Personal
        memories are untouched; use :meth:`forget` to clear everything.
        """
        if isinstance(cost, bool) or not isinstance(cost, (int, float, np.integer, np.floating)):
            raise ValueError(f"cost must be a real number, got {cost!r}")
        if not np.isfinite(self._best_cost):
            raise RuntimeError("update_best_cost() called while no global best is stored")
        self._best_cost = float(cost) if math.isfinite(float(cost)) else math.inf

    # ---------------------------------------------------------------- helpers
    def _clear_memories(self) -> None:
        n, d = self._x.shape
        self._pbest_x = self._x.copy()
        self._pbest_cost = np.full(n, np.inf)
        self._best_x = np.full(d, np.nan)
        self._best_cost = math.inf

    def _to_parameters(self, x: np.ndarray) -> np.ndarray:
        """Search space -> parameter space (a copy; never a view of the swarm state)."""
        if not self._config.log_space:
            return x.copy()  # already inside the box: the boundary rule clips every move
        # 10**log10(b) can miss b by an ulp either way (e.g. b = 0.3, 7.7 or 400): clip so
        # nothing lies outside the box, and snap particles on a wall to the exact bound.
        params = np.clip(exp10(x), self._lower, self._upper)
        params = np.where(x <= self._lo, self._lower, params)
        return np.where(x >= self._hi, self._upper, params)

    def _validate_costs(self, costs: ArrayLike) -> np.ndarray:
        expected = (self._config.particles,)
        try:
            values = np.array(costs, dtype=float, copy=True)
        except (TypeError, ValueError):
            raise ValueError(
                f"costs must be real numbers of shape {expected}, got {costs!r}"
            ) from None
        if values.shape != expected:
            raise ValueError(
                f"costs must have shape {expected} (one per particle), got shape {values.shape}"
            )
        return _sanitise_costs(values)

    def _remember(self, costs: np.ndarray) -> None:
        """Update personal and global bests; strict '<' keeps the older memory on ties."""
        improved = costs < self._pbest_cost
        self._pbest_cost = np.where(improved, costs, self._pbest_cost)
        self._pbest_x[improved] = self._x[improved]
        leader = int(np.argmin(costs))
        if costs[leader] < self._best_cost:
            self._best_cost = float(costs[leader])
            self._best_x = self._x[leader].copy()

    def _move(self, inertia: float) -> None:
        """Velocity update, clamp, position update and absorbing-wall boundary rule."""
        cfg = self._config
        # Drawn unconditionally so the random stream does not depend on which memories exist.
        r1 = self._rng.random(self._x.shape)
        r2 = self._rng.random(self._x.shape)
        # A particle (or the swarm) without a finite memory feels no pull towards it.
        own = np.where(np.isfinite(self._pbest_cost)[:, None], self._pbest_x, self._x)
        leader = self._best_x if np.isfinite(self._best_cost) else self._x
        v = inertia * self._v + cfg.c1 * r1 * (own - self._x) + cfg.c2 * r2 * (leader - self._x)
        v = np.clip(v, -self._vmax, self._vmax)
        x = self._x + v
        # Inclusive comparison: a coordinate that lands exactly on the wall is absorbed
        # too, so "on the wall after a move" always means "zero velocity there".
        at_wall = (x <= self._lo) | (x >= self._hi)
        self._x = np.clip(x, self._lo, self._hi)
        self._v = np.where(at_wall, 0.0, v)


def fitness_from_cost(cost: ArrayLike, *, w1: float = 1.0) -> np.ndarray | float:
    """The paper's fitness ``f = 1 / (w1 * cost)``, vectorised.

    ``cost == 0`` gives ``inf``; ``cost`` inf or nan gives ``0`` (a failed
    evaluation is the worst).  Costs must be >= 0 (ISE-type), since only there
    is maximising ``f`` equivalent to minimising ``cost``.  Returns a float for
    scalar input and an array otherwise.
    """
    _require_real("w1", w1, minimum=0.0, strict=True)
    try:
        values = np.asarray(cost, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"cost must be real numbers >= 0, got {cost!r}") from None
    if np.any(values < 0.0):
        raise ValueError(f"cost must be >= 0 (ISE-type), got {cost!r}")
    with np.errstate(divide="ignore", over="ignore"):
        fitness = np.where(np.isfinite(values), 1.0 / (w1 * values), 0.0)
    if fitness.ndim == 0:
        return float(fitness)
    return fitness
