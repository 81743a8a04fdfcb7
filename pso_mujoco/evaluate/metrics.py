"""The measures of a grip and of a learning curve: pure numerics (numpy only, no mujoco).

* :func:`settle_time`: **the** settle time of the testbed (the job's summary, the
  reproduction, the benchmark): seconds from the force command's step (the close
  command) until the load cell stays within ±:data:`SETTLE_TOLERANCE` of the command
  to the end of the record. The textbook 2 % criterion, measured from the step, as a
  user of a force controller reads it; it includes closing the 5 mm gap (the same for
  every controller), so differences between controllers are differences in how they
  settle the force.
* :func:`speed_limited_floor`: the least hold ISE any controller can reach.
* :func:`best_iteration`: **the** iteration the best was found at (the job's summary and
  every study record, ``best_iteration``): the first iteration at the final best ISE.
* :func:`last_gain_iteration`: the paper's Fig. 4 reading, used by the reproduction only
  (its ``found`` record): the last iteration that bettered the best by more than
  :data:`FOUND_TOLERANCE`.

They sit below the job and the studies, which both import them.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["FOUND_TOLERANCE", "SETTLE_TOLERANCE", "best_iteration", "last_gain_iteration",
           "settle_time", "speed_limited_floor"]

#: |F − F_cmd| within this share of the command counts as settled.
SETTLE_TOLERANCE = 0.02
#: A relative improvement of the global-best ISE larger than this counts as "found".
FOUND_TOLERANCE = 0.01


def settle_time(t: np.ndarray, force: np.ndarray, command: np.ndarray, *,
                tolerance: float = SETTLE_TOLERANCE) -> float:
    """s from the command's step until |force − command| ≤ tolerance·command for good.

    ``t``, ``force`` and ``command`` are per control tick (a :class:`Trace`'s columns);
    the step is the first tick with a positive command. ``inf`` if the force is outside
    the tolerance at the last tick, ``nan`` if the command never stepped.
    """
    t, force, command = (np.asarray(a, dtype=float) for a in (t, force, command))
    on = command > 0
    if not on.any():
        return math.nan
    start = int(np.argmax(on))
    outside = np.abs(force[start:] - command[start:]) > tolerance * command[start:]
    if outside[-1]:
        return math.inf
    late = np.flatnonzero(outside)
    settled = start if len(late) == 0 else start + int(late[-1]) + 1
    return float(t[settled] - t[start])


def last_gain_iteration(curve: list[float], *, tolerance: float = FOUND_TOLERANCE) -> int:
    """1-based iteration of the last improvement of the global best by more than ``tolerance``.

    1 if the best of the first iteration was never bettered by that much.
    """
    found = 1
    for i in range(1, len(curve)):
        if curve[i] < curve[i - 1] * (1.0 - tolerance):
            found = i + 1
    return found


def best_iteration(curve: list[float]) -> int | None:
    """1-based iteration at which the final best ISE was first reached (None: no finite best).

    ``curve`` is the global-best ISE after each iteration; the final best is the last
    finite one. The curve may stay at that value for several iterations, or rise and come
    back after a re-evaluation: the first iteration at that value is the one named.
    """
    finite = [i for i, value in enumerate(curve) if math.isfinite(value)]
    if not finite:
        return None
    final_best = curve[finite[-1]]
    return next(i for i in finite if curve[i] == final_best) + 1


def speed_limited_floor(*, stiffness: float, band: float, jaw_speed: float) -> float:
    """The least hold ISE any controller can reach (N²·s): e0³ / (3 K v_max).

    The hold starts where the error enters the band, e0 = ``band`` (N) short of the
    command; the force can then rise no faster than K·v_max (``stiffness`` N/m times the
    jaw's top speed ``jaw_speed`` m/s), so e(t) ≥ e0 − K v_max t and ∫e² ≥ e0³/(3 K v_max).
    Soft 0.286, nominal 0.057, hard 0.0114 N²·s with the 24 V drive's 46.6 mm/s.
    """
    return band**3 / (3.0 * stiffness * jaw_speed)
