"""The measures studies take, on any :class:`~pso_mujoco.evaluate.protocol.Evaluator`.

The pure measures (the settle time, the speed-limited floor, the iterations a tuner
found its best at) are one layer down, in :mod:`pso_mujoco.evaluate.metrics`.

* :func:`learn`, :func:`measured_cycle`, :func:`adapt`: online learning, one recorded
  cycle, and an environment change met by a frozen and by an adapting controller.
"""

from __future__ import annotations

import math

import numpy as np

from pso_mujoco.control.types import CycleResult, Params, Trace
from pso_mujoco.evaluate.metrics import last_gain_iteration, settle_time
from pso_mujoco.evaluate.protocol import Evaluator
from pso_mujoco.model.params import ObjectParams, object_params
from pso_mujoco.tune.tuner import OnlineTuner, TunerConfig

__all__ = ["adapt", "learn", "measured_cycle"]

def measured_cycle(evaluator: Evaluator, params: Params, *, keep_trace: bool) -> dict:
    """One grip cycle with ``params``, recorded: its ISE, settle time, peak and (optionally)
    its trace from the close command on."""
    trace = evaluator.record(Trace.capacity_for(evaluator.cycle,
                                                evaluator.controller_config.control_period))
    (result,) = evaluator.run_cycles([params])
    evaluator.record(None)
    t, force, command = (trace.column(name) for name in ("t", "force", "command"))
    out = {"ise": result.cost, "settle": settle_time(t, force, command),
           "peak": result.peak_force}
    if keep_trace:
        on = int(np.argmax(command > 0))  # the force command's step: t = 0 of the plot
        out["trace"] = {"t": (t[on:] - t[on]).tolist(), "force": force[on:].tolist()}
    return out


def learn(evaluator: Evaluator, *, rng: np.random.Generator, config: TunerConfig,
          iterations: int) -> tuple[OnlineTuner, dict]:
    """``iterations`` of online PSO; the best-ISE curve and the learning's safety figures."""
    tuner = OnlineTuner(evaluator=evaluator, rng=rng, config=config)
    cycles: list[CycleResult] = []
    curve = [r.best_cost for r in tuner.run(iterations, on_cycle=cycles.append)]
    return tuner, {
        "curve": curve,
        "found": last_gain_iteration(curve),
        "best_ise": curve[-1],
        "best": tuner.best.as_tuple() if tuner.best else None,
        "peak": max(c.peak_force for c in cycles),
        "max_error": max(c.max_abs_error for c in cycles),
        "trips": sum(c.tripped for c in cycles),
        "failures": sum(bool(c.failed) for c in cycles),
        "cycles": len(cycles),
    }


def adapt(evaluator: Evaluator, tuner: OnlineTuner, best: Params, *, change: ObjectParams,
          iterations: int, keep_trace: bool, start: ObjectParams | None = None) -> dict:
    """Change the environment: the frozen ``best`` (the paper's Fig. 5), then the tuner
    going on (Fig. 6).

    Every change starts from a hold on ``start`` (default: the nominal object) with
    ``best``: from the soft object's 50 mm squeeze, a swap to the hard one would crush
    it past the force limit, and the latched trip would keep the drive cut.
    """
    evaluator.set_object(start or object_params("nominal"))
    evaluator.run_cycles([best])
    evaluator.set_object(change)
    frozen = measured_cycle(evaluator, best, keep_trace=keep_trace)
    reports = tuner.run(iterations)
    if tuner.best is None:  # no finite cost since the memories were cleared
        adaptive = {"ise": math.inf, "settle": math.inf, "peak": math.nan}
    else:
        adaptive = measured_cycle(evaluator, tuner.best, keep_trace=keep_trace)
    forgot = [i + 1 for i, r in enumerate(reports) if r.forgot]  # 1-based, after the change
    return {"frozen": frozen, "adaptive": adaptive, "curve": [r.best_cost for r in reports],
            "forgot_at": forgot[0] if forgot else None,
            "best": tuner.best.as_tuple() if tuner.best else None,
            "ratio": adaptive["ise"] / frozen["ise"]}
