"""The speed harness: every simulation path against the physics limit, on this machine.

One :func:`run` measures:

* physics µs per step, both motor backends (plain ``mj_step`` loop, spring scene);
* the realtime factor of online mode (controller inside the step);
* the aggregate realtime factor of batch mode at 1 and 2 threads;
* the open-loop ``mujoco.rollout`` limit on the same scene, in µs per simulation-step;
* wall seconds of a tuning of the paper's size (24 particles × 12 iterations),
  online and batch;
* issue 15's ratios (:func:`ratios`), with the controller and the motor in C inside the
  step: online µs per physics step over the ``mujoco.rollout`` limit of the same scene,
  swarm mode's µs per simulation-step over the rollout limit at 1 and 2 threads, and each
  paper-size tuning's wall over its own physics limit (its simulated steps at the rollout
  rate of this run);
* the paper's readers' LTI peer (:func:`lti_peer`: eq. 6 in python-control, ZOH, tuned by
  pyswarms, the optional ``bench`` extra) and our paper-size tunings' ratio to it;
* the study runner's throughput in grip cycles per second on 1 and 2 processes and on
  an embedded Ray, and its overhead per run against calling the run function directly
  (:func:`runner_overhead`; goal <= 5 % at 2 workers);
* the same online tuning through the virtual rig over a pty, against in process
  (:func:`rig_tuning`, issue 20; goal <= 1.5x);
* peak memory;

and :func:`targets` sets them against the speed targets (PASS/MISS), which live here,
not in the tests (developers' guide). :func:`markdown` is the report;
``scripts/bench.py`` is its command line. A harness, not a study: it sits above the studies
(it times the study runner), beside the job. Every measurement grips the nominal object
with the nominal optimum (:data:`~pso_mujoco.control.types.NOMINAL_OPTIMUM`).
"""

from __future__ import annotations

import contextlib
import datetime
import json
import math
import os
import platform
import resource
import tempfile
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout

from pso_mujoco.control import HybridForceController
from pso_mujoco.control.cycle import GripCycleRunner
from pso_mujoco.control.types import IMPEDANCE_SPACE, NOMINAL_OPTIMUM, ImpedanceParams, Trace
from pso_mujoco.evaluate.batch import BatchEvaluator, run_sequential
from pso_mujoco.evaluate.native_control import SWARM_CHUNK_TICKS
from pso_mujoco.evaluate.online import InStepEvaluator
from pso_mujoco.model.params import DEFAULT_DRIVE, DEFAULT_SIM
from pso_mujoco.model.plant import Plant
from pso_mujoco.tune.pso import PSOConfig
from pso_mujoco.tune.tuner import OnlineTuner, TunerConfig

__all__ = ["FULL", "MEASUREMENTS", "QUICK", "RUNNER_OVERHEAD_GOAL", "Size", "Workload",
           "lti_peer", "markdown", "run", "runner_grid", "runner_overhead", "targets", "workload",
           "write"]

OBJECT = "nominal"
DEFAULT_SIM_TIMESTEP = DEFAULT_SIM.timestep  # s, every measured scene's physics step
#: Open-loop profile of the physics loop: half the supply, closing into the object.
PHYSICS_VOLTAGE = 0.5 * DEFAULT_DRIVE.supply_voltage  # V

TARGET_ONLINE_RTF = 20.0  # × real time, one core
TARGET_BATCH_OVER_ROLLOUT = 2.0  # batch µs/sim-step ÷ rollout µs/sim-step
TARGET_TUNING_WALL = 10.0  # s, paper-size tuning in batch mode on 2 cores
# Issue 15: the controller and the motor in C, against MuJoCo alone (mujoco.rollout).
TARGET_ONLINE_OVER_ROLLOUT = 1.25  # online µs/step ÷ rollout µs/step, same scene
TARGET_SWARM_OVER_ROLLOUT = 1.15  # swarm µs/sim-step ÷ rollout µs/sim-step, 1 and 2 threads
TARGET_TUNING_OVER_PHYSICS = 1.2  # paper-size tuning wall ÷ its steps at the rollout rate
# Issue 20: online tuning through the virtual rig over a pty ÷ the same tuning in process.
TARGET_RIG_OVER_IN_PROCESS = 1.5


@dataclass(frozen=True)
class Size:
    """How much each measurement runs (full run or --quick)."""

    repeats: int  # best-of for the short timings
    physics_steps: int  # steps of the plain mj_step loop
    online_cycles: int  # grip cycles of the online realtime factor
    particles: int  # swarm size of batch, rollout and tuning
    iterations: int  # tuning iterations


FULL = Size(repeats=3, physics_steps=4000, online_cycles=6, particles=24, iterations=12)
QUICK = Size(repeats=1, physics_steps=500, online_cycles=1, particles=4, iterations=2)


def best_of(repeats: int, run: Callable[[], object]) -> float:
    """Shortest wall time (s) of ``repeats`` calls of ``run``."""
    walls = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        walls.append(time.perf_counter() - start)
    return min(walls)


def swarm(n: int, seed: int = 0) -> list[ImpedanceParams]:
    """``n`` particles drawn log-uniformly in the paper's box, as a first PSO iteration."""
    rng = np.random.default_rng(seed)
    low, high = np.log10(IMPEDANCE_SPACE.bounds)
    return [ImpedanceParams.from_array(10.0 ** rng.uniform(low, high, 3)) for _ in range(n)]


# --- the measurements --------------------------------------------------------------------
@dataclass(frozen=True)
class Workload:
    """One grip cycle of the nominal optimum in batch mode, as the other measurements replay it."""

    start: np.ndarray  # mjSTATE_INTEGRATION, the batch's open state
    force: np.ndarray  # N, load cell read at each tick
    angle: np.ndarray  # rad, encoder read at each tick
    control: np.ndarray  # V, per physics step (each tick's voltage held for its steps)


def workload() -> Workload:
    evaluator = BatchEvaluator(object=OBJECT)
    trace: list[tuple[float, float, float]] = []
    run_sequential(NOMINAL_OPTIMUM, start=evaluator.start, object=OBJECT, cycle=evaluator.cycle,
                   trace=trace)
    force, angle, voltage = (np.array(column) for column in zip(*trace, strict=True))
    ratio = int(round(evaluator.controller_config.control_period
                      / evaluator.model.opt.timestep))
    return Workload(start=evaluator.start.physics, force=force, angle=angle,
                    control=np.repeat(voltage, ratio))


def physics(size: Size, work: Workload) -> dict:
    """µs per mj_step for each motor backend: the grip cycle's voltages, open loop."""
    out = {}
    steps = min(size.physics_steps, len(work.control))
    for backend in ("callback", "native"):
        with Plant.make(object=OBJECT, motor=backend) as plant:
            model, data = plant.model, plant.data

            def run(model=model, data=data) -> None:
                mujoco.mj_setState(model, data, work.start, mujoco.mjtState.mjSTATE_INTEGRATION)
                for volts in work.control[:steps]:
                    data.ctrl[0] = volts
                    mujoco.mj_step(model, data)
            wall = best_of(size.repeats, run)
        out[backend] = {"us_per_step": wall / steps * 1e6, "steps": steps}
    return out


def _rollout_rate(model: mujoco.MjModel, initial: np.ndarray, control: np.ndarray, *,
                  threads: int, repeats: int) -> float:
    """µs per simulation-step of open-loop ``mujoco.rollout``: ``initial`` (nsim, FULLPHYSICS
    state), ``control`` (nsim, nstep, 1) volts; best of ``repeats``."""
    datas = [mujoco.MjData(model) for _ in range(threads)]
    with rollout.Rollout(nthread=threads if threads > 1 else 0) as pool:
        wall = best_of(repeats, lambda: pool.rollout(model, datas, initial, control))
    return wall / (control.shape[0] * control.shape[1]) * 1e6


def _replay(model: mujoco.MjModel, work: Workload, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The workload's cycle for ``n`` simulations, as rollout's initial states and controls."""
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    data = mujoco.MjData(model)
    mujoco.mj_setState(model, data, work.start, mujoco.mjtState.mjSTATE_INTEGRATION)
    mujoco.mj_forward(model, data)
    initial = np.empty(mujoco.mj_stateSize(model, full))
    mujoco.mj_getState(model, data, initial, full)
    return np.tile(initial, (n, 1)), np.tile(work.control[None, :, None], (n, 1, 1))


def online(size: Size, work: Workload) -> dict:
    """Online mode, one plant: the controller in the step, in C and in Python.

    Per code: the realtime factor and µs per physics step of ``online_cycles`` grip
    cycles of the nominal optimum (best of ``repeats``), the motor callback in C. For C,
    each repetition is followed by its limit: ``mujoco.rollout`` (1 thread) replaying that
    repetition's voltages open loop from its start, on the same model with the C motor
    (MuJoCo alone; ``over_rollout``, the two interleaved so that the machine's load moves
    both alike).
    """
    out = {}
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS
    for code in ("c", "python"):
        with Plant.make(object=OBJECT) as plant, InStepEvaluator(
                plant=plant, control_code=code) as evaluator:
            evaluator.run_cycle(NOMINAL_OPTIMUM)  # the first cycle starts from reset: not typical
            capacity = size.online_cycles * Trace.capacity_for(
                evaluator.cycle, evaluator.controller_config.control_period)
            ratio = evaluator.control.ratio
            best, limit = None, math.inf
            # Short windows (a tenth of a second each): more of them for the pair.
            for _ in range(3 * size.repeats if code == "c" else size.repeats):
                initial = np.empty(mujoco.mj_stateSize(plant.model, full))
                mujoco.mj_getState(plant.model, plant.data, initial, full)
                trace = evaluator.record(capacity)
                start_sim, start = plant.time, time.perf_counter()
                results = [evaluator.run_cycle(NOMINAL_OPTIMUM)
                           for _ in range(size.online_cycles)]
                wall = time.perf_counter() - start
                sim = plant.time - start_sim
                if best is None or wall / sim < best[0] / best[1]:
                    best = (wall, sim)
                if code == "c":  # the C motor owns this model's motor: rollout steps it so
                    voltages = np.repeat(trace.column("voltage"), ratio)
                    limit = min(limit, _rollout_rate(plant.model, initial[None],
                                                     voltages[None, :, None], threads=1,
                                                     repeats=1))
            wall, sim = best
            steps = round(sim / plant.timestep)
        out[code] = {"realtime_factor": sim / wall, "us_per_step": wall / steps * 1e6,
                     "sim_s": sim, "wall_s": wall, "steps": steps,
                     "control_code": evaluator.control_code, "ise_optimum": results[-1].ise}
        if code == "c":
            out["rollout_us_per_step"] = limit
    out["over_rollout"] = out["c"]["us_per_step"] / out["rollout_us_per_step"]
    out.update({key: out["c"][key] for key in ("realtime_factor", "sim_s", "wall_s",
                                               "ise_optimum")})
    out["cycles"] = size.online_cycles
    return out


def batch(size: Size, work: Workload) -> dict:
    """Aggregate realtime factor and µs per simulation-step of batch mode, 1 and 2 threads:
    swarm mode (the controller in C inside the steps; top level) and the numpy loop (the
    vectorised controller between batch calls; ``numpy``). Each swarm-mode repetition is
    followed by the rollout limit at the same thread count (:func:`rollout_limit`'s
    replay), interleaved so that the machine's load moves both alike."""
    params = swarm(size.particles)
    out = {"numpy": {}}
    for code in ("c", "python"):
        for threads in (1, 2):
            evaluator = BatchEvaluator(object=OBJECT, threads=threads, control_code=code)
            last = evaluator.run_cycles(params)  # also builds the batch
            if code == "c":
                initial, control = _replay(evaluator.model, work, size.particles)
            walls, limits = [], []
            for _ in range(2 * size.repeats if code == "c" else size.repeats):
                walls.append(best_of(1, lambda evaluator=evaluator: evaluator.run_cycles(params)))
                if code == "c":
                    limits.append(_rollout_rate(evaluator.model, initial, control,
                                                threads=threads, repeats=1))
            wall = min(walls)
            sim = sum(result.duration for result in last)
            steps = sim / evaluator.model.opt.timestep
            ticks = (max(result.duration for result in last)
                     / evaluator.controller_config.control_period)
            entry = {"realtime_factor": sim / wall, "us_per_sim_step": wall / steps * 1e6,
                     "us_per_tick": wall / ticks * 1e6, "wall_s": wall, "sim_s": sim,
                     "control_code": evaluator.control_code}
            if limits:
                entry["rollout_us_per_sim_step"] = min(limits)
            (out if code == "c" else out["numpy"])[str(threads)] = entry
    out["ise_optimum"] = BatchEvaluator(object=OBJECT).run_cycle(NOMINAL_OPTIMUM).ise
    held = BatchEvaluator(object=OBJECT, warm_up=NOMINAL_OPTIMUM)
    out["ise_optimum_held"] = held.run_cycle(NOMINAL_OPTIMUM).ise
    out["particles"] = size.particles
    return out


def python_tick(size: Size, work: Workload) -> dict:
    """µs per tick of the vectorised controller + grip cycle alone, on the cycle's readings.

    Every lane replays the workload's load-cell and encoder readings, so the
    controller and the cycle take the branches of a real grip: batch mode's
    Python cost per tick, without physics.
    """
    evaluator = BatchEvaluator(object=OBJECT)
    gear = Plant(evaluator.scene).gear  # rad/m, the compiled model's (never entered)
    out = {}
    for n in (1, size.particles):
        forces = [np.full(n, value) for value in work.force]
        angles = [np.full(n, value) for value in work.angle]

        def run(n=n, forces=forces, angles=angles) -> None:
            controller = HybridForceController(config=evaluator.controller_config, gear=gear,
                                               n=n)
            runner = GripCycleRunner(cycle=evaluator.cycle, controller=controller)
            controller.set_params(NOMINAL_OPTIMUM.as_tuple())
            controller.reset(angles[0])
            runner.start()
            tick = runner.tick
            for force, angle in zip(forces, angles, strict=True):
                tick(force, angle)
        out[str(n)] = best_of(size.repeats, run) / len(forces) * 1e6
    return {"us_per_tick": out, "ticks": len(work.force)}


def rollout_limit(size: Size, work: Workload) -> dict:
    """µs per simulation-step of open-loop mujoco.rollout: the batch's trajectory, no Python."""
    model = BatchEvaluator(object=OBJECT).model
    initial, control = _replay(model, work, size.particles)
    out = {}
    for threads in (1, 2):
        rate = _rollout_rate(model, initial, control, threads=threads, repeats=size.repeats)
        out[str(threads)] = {"us_per_sim_step": rate,
                             "wall_s": rate * size.particles * control.shape[1] * 1e-6}
    out["steps_per_sim"] = control.shape[1]
    return out


def tuning(size: Size, work: Workload) -> dict:
    """Wall seconds of a paper-size tuning (particles × iterations), online and batch, and
    each one's physics limit (``limit_s``): after every iteration, that iteration's steps
    at the rollout rate measured right then (interleaved, so that the machine's load moves
    both alike). Online the rollout replays the iteration's own voltages open loop from
    its start (its cycles open from the last one's grip); in batch mode the workload's
    cycle for the swarm (its cycles, like the workload's, start from the open state)."""
    pso = PSOConfig(particles=size.particles, iterations=size.iterations, log_space=True)
    out = {"particles": size.particles, "iterations": size.iterations}
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS

    def tune(evaluator, config: TunerConfig, *, model, threads: int, n: int,
             plant: Plant | None = None) -> dict:
        tuner = OnlineTuner(evaluator=evaluator, rng=np.random.default_rng(0), config=config)
        wall = limit = 0.0
        for _ in range(size.iterations):
            before = evaluator.time
            if plant is not None:  # online: trace the iteration, from its start
                initial = np.empty(mujoco.mj_stateSize(model, full))
                mujoco.mj_getState(model, plant.data, initial, full)
                trace = evaluator.record((size.particles + 1) * 3000)  # 3 s per cycle
            start = time.perf_counter()
            report = tuner.step_iteration()
            wall += time.perf_counter() - start
            if plant is not None and not trace.full:
                voltages = np.repeat(trace.column("voltage"), evaluator.control.ratio)
                replay = (initial[None], voltages[None, :, None])
            else:
                replay = _replay(model, work, n)
            steps = (evaluator.time - before) / DEFAULT_SIM_TIMESTEP
            limit += steps * _rollout_rate(model, *replay, threads=threads, repeats=1) * 1e-6
        evaluator.record(None)
        return {"wall_s": wall, "limit_s": limit, "best_ise": report.best_cost,
                "best": list(tuner.best.as_tuple()), "control_code": evaluator.control_code,
                "sim_steps": evaluator.time / DEFAULT_SIM_TIMESTEP}

    with Plant.make(object=OBJECT) as plant, InStepEvaluator(plant=plant) as evaluator:
        out["online"] = tune(evaluator, TunerConfig(pso=pso), model=plant.model, threads=1,
                             n=1, plant=plant)
    for threads in (1, 2):
        for name, reevaluate in (("batch", True), ("batch_no_reevaluation", False)):
            with BatchEvaluator(object=OBJECT, threads=threads) as evaluator:
                out[f"{name}_{threads}"] = tune(
                    evaluator, TunerConfig(pso=pso, reevaluate_best=reevaluate),
                    model=evaluator.model, threads=threads, n=size.particles)
    return out


#: The readers' peer (issue 15): eq. (6) at K1 = 1000, F/V in N/V, as the paper prints it.
PEER_NUMERATOR = (100.0,)
PEER_DENOMINATOR = (6e-7, 0.00604, 0.5, 0.0)
PEER_PERIOD = 1e-3  # s, ZOH step = the control period
PEER_HORIZON = 2.0  # s of closing and hold per particle and iteration
PEER_SUPPLY = 3.0  # V (paper_plant.PAPER_SUPPLY_VOLTAGE)
PEER_COMMAND, PEER_BAND = 10.0, 4.0  # N: the force command and the bang-bang band
PEER_MISSING = "not installed (pip install -e '.[bench]')"


def lti_peer(size: Size, work: Workload) -> dict:
    """The LTI peer (:func:`_lti_peer`), run from a scratch directory: pyswarms opens
    "report.log" in the working directory (on import and per optimizer), and a benchmark
    must leave no stray file behind."""
    with tempfile.TemporaryDirectory() as scratch, contextlib.chdir(scratch):
        return _lti_peer(size, work)


def _lti_peer(size: Size, work: Workload | None = None) -> dict:
    """Wall seconds of the paper's readers' peer: ``particles × iterations`` of pyswarms'
    GlobalBestPSO tuning (m, b, k) of the hybrid law on eq. (6), built in python-control
    and discretised by ZOH at the control period (the optional ``bench`` extra).

    The cost of a particle is the ISE of :data:`PEER_HORIZON` s from rest against a
    :data:`PEER_COMMAND` N command: bang-bang at ±:data:`PEER_SUPPLY` V outside the
    :data:`PEER_BAND` N band, the direct impedance law u = m ë + b ė + k e (backward
    differences, clipped to the supply) inside it; the whole swarm is stepped as one
    (3, particles) linear recursion per tick, as pyswarms hands the cost the whole swarm.
    Searched in log10 of :data:`IMPEDANCE_SPACE`, like our tuners. pyswarms draws from
    numpy's *global* generator: it is seeded here (``np.random.seed(0)``) and the
    caller's global state is restored afterwards. The wall covers the discretisation and
    the tuning, not the imports. Without the extra: ``{"available": False, "reason"}``.
    """
    try:
        import control
        import pyswarms
    except ImportError as error:
        return {"available": False, "reason": f"{PEER_MISSING}: {error}"}
    import logging

    low, high = np.log10(IMPEDANCE_SPACE.bounds)
    ticks = int(round(PEER_HORIZON / PEER_PERIOD))

    def cost(points: np.ndarray) -> np.ndarray:  # (particles, 3) in log10 → (particles,)
        m, b, k = (10.0 ** points).T
        x = np.zeros((a.shape[0], len(points)))
        e_prev = np.full(len(points), PEER_COMMAND)
        de_prev = np.zeros(len(points))
        ise = np.zeros(len(points))
        for _ in range(ticks):
            e = PEER_COMMAND - c @ x
            de = (e - e_prev) / PEER_PERIOD
            dde = (de - de_prev) / PEER_PERIOD
            u = np.where(np.abs(e) > PEER_BAND, PEER_SUPPLY * np.sign(e),
                         np.clip(m * dde + b * de + k * e, -PEER_SUPPLY, PEER_SUPPLY))
            x = a @ x + bd * u
            ise += e * e * PEER_PERIOD
            e_prev, de_prev = e, de
        return ise

    state = np.random.get_state()  # noqa: NPY002 (pyswarms draws from the global state)
    quiet = logging.getLogger("pyswarms").level
    logging.getLogger("pyswarms").setLevel(logging.WARNING)
    try:
        np.random.seed(0)  # noqa: NPY002
        start = time.perf_counter()
        plant = control.c2d(control.ss(control.tf(PEER_NUMERATOR, PEER_DENOMINATOR)),
                            PEER_PERIOD, method="zoh")
        a, bd, c = (np.asarray(matrix, dtype=float) for matrix in (plant.A, plant.B, plant.C))
        c = c[0]
        optimizer = pyswarms.single.GlobalBestPSO(
            n_particles=size.particles, dimensions=3, bounds=(low, high),
            velocity_clamp=(-(high - low).max() / 2, (high - low).max() / 2),
            options={"c1": 2.1, "c2": 2.1, "w": 0.8})
        best_cost, best = optimizer.optimize(cost, iters=size.iterations, verbose=False)
        wall = time.perf_counter() - start
    finally:
        np.random.set_state(state)  # noqa: NPY002
        logging.getLogger("pyswarms").setLevel(quiet)
    return {"available": True, "wall_s": wall, "best_ise": float(best_cost),
            "best": [float(value) for value in 10.0 ** np.asarray(best)],
            "particles": size.particles, "iterations": size.iterations, "ticks": ticks,
            "control": control.__version__, "pyswarms": pyswarms.__version__}


def ratios(results: dict) -> dict:
    """Issue 15's ratios, from this run's measurements (module docstring): each against
    the rollout limit measured beside it."""
    online, batch_, tuning_ = results["online"], results["batch"], results["tuning"]
    out = {"online_over_rollout": online["over_rollout"]}
    for threads in ("1", "2"):
        entry = batch_[threads]
        out[f"swarm_over_rollout_{threads}"] = (entry["us_per_sim_step"]
                                                / entry["rollout_us_per_sim_step"])
    for name, key in (("online", "online"), ("swarm", "batch_1"), ("swarm", "batch_2")):
        entry = tuning_[key]
        limit = entry["limit_s"]
        suffix = "" if name == "online" else "_" + key[-1]
        out[f"tuning_{name}_over_physics{suffix}"] = entry["wall_s"] / limit
        out[f"tuning_{name}_physics_s{suffix}"] = limit
    peer = results.get("lti_peer", {})
    if peer.get("available"):
        for name, key in (("online", "online"), ("swarm_1", "batch_1"), ("swarm_2", "batch_2")):
            out[f"tuning_{name}_over_peer"] = tuning_[key]["wall_s"] / peer["wall_s"]
    return out


def memory(size: Size, work: Workload) -> dict:
    """Peak resident memory of this run, and traced Python peak of one batch call."""
    evaluator = BatchEvaluator(object=OBJECT, threads=2)
    params = swarm(size.particles)
    evaluator.run_cycles(params)
    tracemalloc.start()
    evaluator.run_cycles(params)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    return {"max_rss_mib": rss / 1024, "batch_call_traced_peak_kib": peak / 1024}


# --- the study runner --------------------------------------------------------------------
#: The runner's overhead goal at 2 workers: its wall over the same runs called directly
#: on 2 processes, less one.
RUNNER_OVERHEAD_GOAL = 0.05
RUNNER_REPEATS = 3  # interleaved (direct, runner) pairs at 2 workers (1 at the others)


def runner_grid(size: Size):
    """The runner's workload, a small sweep: nominal, PSO and the hybrid, 16 seeds of
    12 × 6 online (about 2 s a run here, 80 grip cycles)."""
    from pso_mujoco.studies.grid import Grid, Study

    full = size.particles >= 24
    return Study(name="bench-runner", grids=(Grid(
        scenarios=("nominal",), tuners=("pso",), controllers=("hybrid",),
        seeds=tuple(range(16 if full else 2)), iterations=6 if full else 2,
        particles=12 if full else 2),))


def _warm() -> int:
    """A worker's warm-up: the run's imports and C libraries (what a run would load)."""
    import pso_mujoco.evaluate.online  # noqa: F401
    from pso_mujoco.evaluate import native_control
    from pso_mujoco.model import native

    native.unavailable_reason()
    native_control.unavailable_reason()
    return os.getpid()


def _direct_chunk(configs: list) -> float:
    """The runs called directly, one after another: their wall seconds (in the worker)."""
    from pso_mujoco.studies.run import simulate

    start = time.perf_counter()
    for config in configs:
        simulate(config)
    return time.perf_counter() - start


def runner_overhead(size: Size, work: Workload | None = None) -> dict:
    """The study runner against calling the run function directly, and its throughput.

    *Direct*: :func:`~pso_mujoco.studies.run.simulate` of every run of
    :func:`runner_grid`: at 1 worker one after another in this process; at 2 workers on 2
    processes that are already started and warm (imports and C libraries loaded), each
    calling it on half of the runs (the evaluator's work, on the same hardware, nothing
    else). *Runner*: :func:`~pso_mujoco.studies.engine.run_study` of the same grid (no
    report) on 1 process (this one), 2 local processes ('spawn', their start and imports
    counted against the runner) and an embedded Ray with 2 CPUs (Ray's own start timed
    apart). At 2 local workers :data:`RUNNER_REPEATS` interleaved (direct, runner) pairs
    run, so both see the same load (one pair at the others), and the median of the
    pairs' ratios is reported:
    ``overhead_share`` = runner wall / direct wall − 1 (goal
    :data:`RUNNER_OVERHEAD_GOAL` at 2 workers), and as seconds of worker time per run;
    split into what a run costs more inside its worker (``per_run_share``) and the
    sweep's fixed cost (``fixed_s`` of wall: the pool's start and imports, dispatch, the
    idle tail), which a longer sweep spreads thinner. Throughput is grip cycles
    (learning and measured) per wall second.
    """
    import io
    import multiprocessing
    import tempfile
    from concurrent.futures import ProcessPoolExecutor

    from pso_mujoco.studies.engine import run_study
    from pso_mujoco.studies.grid import expand

    study = runner_grid(size)
    configs = expand(study)
    out: dict = {"runs": len(configs), "repeats": RUNNER_REPEATS}

    def runner_wall(workers: int, backend: str = "local") -> tuple[float, float]:
        """(wall, the runs' own time inside the workers)."""
        with tempfile.TemporaryDirectory() as folder:
            begin = time.perf_counter()
            result = run_study(study, out=Path(folder), workers=workers, backend=backend,
                               progress=False, report=False, stream=io.StringIO())
            wall = time.perf_counter() - begin
        out["cycles"] = sum(r["metrics"]["cycles"] + 1 for r in result.records)
        return wall, sum(r["wall_s"] for r in result.records)

    def direct_wall(workers: int) -> tuple[float, float]:
        """(wall, the runs' own time inside the processes)."""
        if workers == 1:
            wall = _direct_chunk(configs)
            return wall, wall
        with ProcessPoolExecutor(max_workers=workers,
                                 mp_context=multiprocessing.get_context("spawn")) as pool:
            # warm-ups enough to start and warm every worker before the clock starts
            pids = {f.result() for f in [pool.submit(_warm) for _ in range(4 * workers)]}
            chunks = [configs[i::workers] for i in range(workers)]
            begin = time.perf_counter()
            inside = sum(pool.map(_direct_chunk, chunks))
            wall = time.perf_counter() - begin
        out["direct_workers_warmed"] = len(pids)
        return wall, inside

    def measured(label: str, workers: int, backend: str = "local", repeats: int = 1) -> None:
        pairs = [(direct_wall(workers), runner_wall(workers, backend)) for _ in range(repeats)]
        ratios_ = sorted(r[0] / d[0] for d, r in pairs)
        share = float(np.median(ratios_)) - 1.0
        direct = float(np.median([d[0] for d, _ in pairs]))
        runner = float(np.median([r[0] for _, r in pairs]))
        inside = float(np.median([r[1] / d[1] for d, r in pairs])) - 1.0
        out[label] = {"workers": workers, "backend": backend,
                      "pairs_s": [[d[0], r[0]] for d, r in pairs],
                      "direct_wall_s": direct, "wall_s": runner,
                      "direct_cycles_per_s": out["cycles"] / direct,
                      "cycles_per_s": out["cycles"] / runner,
                      "overhead_share": share,
                      "overhead_s_per_run": share * direct * workers / len(configs),
                      # inside the workers: a run's own time with the runner over without
                      "per_run_share": inside,
                      # the rest: the pool's start and imports, dispatch, the idle tail
                      "fixed_s": share * direct - inside * direct}

    runner_wall(1)  # warm this process (imports, C libraries) and count the cycles
    measured("local_1", 1)
    measured("local_2", 2, repeats=RUNNER_REPEATS)
    try:
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        import ray
    except ImportError:
        out["ray_2"] = {"skipped": "ray is not installed (pip install 'pso_mujoco[study]')"}
        return out
    begin = time.perf_counter()
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    ray_start = time.perf_counter() - begin
    try:
        measured("ray_2", 2, backend="ray")
    finally:
        ray.shutdown()
    out["ray_2"]["ray_start_s"] = ray_start
    return out


def _runner_rows(r: dict) -> list[str]:
    if "runner" not in r:
        return []
    u = r["runner"]
    rows = []
    for label, name in (("local_1", "1 process"), ("local_2", "2 processes"),
                        ("ray_2", "local Ray, 2 CPUs")):
        m = u[label]
        if "skipped" in m:
            rows.append(f"| study runner, {name} | {m['skipped']} |")
            continue
        extra = f"; Ray's start {m['ray_start_s']:.1f} s apart" if "ray_start_s" in m else ""
        pairs = len(m["pairs_s"])
        how = f"median of {pairs} interleaved pairs" if pairs > 1 else "one pair"
        rows.append(f"| study runner ({u['runs']} runs, {u['cycles']} grip cycles), {name}: "
                    f"all-in overhead over the direct calls on as many processes "
                    f"({how}), of which inside the runs / the sweep's fixed cost; grip cycles per "
                    f"second direct / runner | {m['overhead_share']:+.1%} "
                    f"({m['overhead_s_per_run']:+.2f} s of worker time per run), "
                    f"{m['per_run_share']:+.1%} / {m['fixed_s']:.1f} s; "
                    f"{m['direct_cycles_per_s']:.1f} / {m['cycles_per_s']:.1f}{extra} |")
    return rows


# --- machine, targets, report ------------------------------------------------------------
def machine() -> dict:
    model = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": model, "logical_cpus": os.cpu_count(),
            "usable_cpus": len(os.sched_getaffinity(0)), "platform": platform.platform(),
            "python": platform.python_version(), "numpy": np.__version__,
            "mujoco": mujoco.__version__}


def targets(results: dict, *, quick: bool = False) -> list[dict]:
    """The issue's targets with the measured figures and PASS/MISS.

    A quick run is a smoke run: its sizes are not the targets' (the tuning is 4 × 2, not
    the paper's 24 × 12), so it gives no verdict (``pass`` None).
    """
    rows = [{"target": f"online mode >= {TARGET_ONLINE_RTF:g}x real time on one core",
             "measured": f"{results['online']['realtime_factor']:.1f}x",
             "pass": results["online"]["realtime_factor"] >= TARGET_ONLINE_RTF}]
    ratio_ = ratios(results)
    rows.append({"target": f"online, motor and controller in C, <= "
                           f"{TARGET_ONLINE_OVER_ROLLOUT:g}x the rollout limit per physics step "
                           "(same scene, 1 thread)",
                 "measured": f"{ratio_['online_over_rollout']:.2f}x",
                 "pass": ratio_["online_over_rollout"] <= TARGET_ONLINE_OVER_ROLLOUT})
    for threads in ("1", "2"):
        ratio = ratio_[f"swarm_over_rollout_{threads}"]
        rows.append({"target": f"swarm mode ({results['batch']['particles']} sims, controller "
                               f"in C) <= {TARGET_SWARM_OVER_ROLLOUT:g}x the rollout limit per "
                               f"sim-step ({_threads(threads)})",
                     "measured": f"{ratio:.2f}x", "pass": ratio <= TARGET_SWARM_OVER_ROLLOUT})
    size = f"{results['tuning']['particles']}×{results['tuning']['iterations']}"
    kind = "smoke-size" if quick else "paper-size"
    for name, key in (("online", "tuning_online_over_physics"),
                      ("swarm, 1 thread", "tuning_swarm_over_physics_1"),
                      ("swarm, 2 threads", "tuning_swarm_over_physics_2")):
        ratio = ratio_[key]
        rows.append({"target": f"{kind} tuning ({size}, {OBJECT}), {name}, <= "
                               f"{TARGET_TUNING_OVER_PHYSICS:g}x its own physics limit",
                     "measured": f"{ratio:.2f}x", "pass": ratio <= TARGET_TUNING_OVER_PHYSICS})
    for threads in ("1", "2"):
        wall = results["tuning"][f"batch_{threads}"]["wall_s"]
        rows.append({"target": f"{kind} tuning ({size}) in batch mode < "
                               f"{TARGET_TUNING_WALL:g} s wall on 2 cores ({_threads(threads)})",
                     "measured": f"{wall:.1f} s", "pass": wall < TARGET_TUNING_WALL})
    grip = results.get("grip")
    if grip is not None and grip.get("available"):
        rows.append({"target": f"grip.py --object soft end to end, video included, >= "
                               f"{TARGET_GRIP_RTF:g}x real time",
                     "measured": f"{grip['realtime_factor']:.1f}x ({grip['sim_time_s']:.0f} s "
                                 f"simulated in {grip['wall_s']:.1f} s; the job alone "
                                 f"{grip['job_realtime_factor']:.1f}x)",
                     "pass": grip["realtime_factor"] >= TARGET_GRIP_RTF})
    rig = results.get("rig")
    if rig is not None:
        rows.append({"target": f"{kind} online tuning ({size}) through the virtual rig over a "
                               f"pty <= {TARGET_RIG_OVER_IN_PROCESS:g}x in process (the same "
                               "reports bit for bit)",
                     "measured": f"{rig['rig_over_in_process']:.2f}x ({rig['rig_wall_s']:.1f} s"
                                 f" / {rig['in_process_wall_s']:.1f} s; "
                                 f"{'identical' if rig['identical'] else 'NOT identical'})",
                     "pass": rig["rig_over_in_process"] <= TARGET_RIG_OVER_IN_PROCESS
                     and rig["identical"]})
    runner = results.get("runner", {}).get("local_2")
    if runner is not None:
        rows.append({"target": f"study runner overhead at 2 workers <= "
                               f"{RUNNER_OVERHEAD_GOAL:.0%} over calling the run function "
                               f"directly on 2 processes ({results['runner']['runs']} runs)",
                     "measured": f"{runner['overhead_share']:+.1%}",
                     "pass": runner["overhead_share"] <= RUNNER_OVERHEAD_GOAL})
    if quick:
        for row in rows:
            row["pass"] = None
    peer = results.get("lti_peer")
    if peer is not None:  # no target: the issue asks for the ratio, reported
        measured = (" / ".join(f"{ratio_[f'tuning_{name}_over_peer']:.1f}x"
                               for name in ("online", "swarm_1", "swarm_2"))
                    if peer.get("available") else PEER_MISSING)
        rows.append({"target": f"{kind} tuning ({size}) wall over the LTI peer's (the same "
                               "size on eq. 6, python-control + pyswarms, this run): online / "
                               "swarm 1 thread / swarm 2 threads",
                     "measured": measured, "pass": None, "reported": True})
    return rows


def _verdict(row: dict) -> str:
    if row.get("reported"):
        return "reported (no target)"
    passed = row["pass"]
    return "smoke run: no verdict" if passed is None else ("PASS" if passed else "MISS")


def _threads(threads: str) -> str:
    return f"{threads} thread" + ("s" if threads != "1" else "")


def markdown(report: dict) -> str:
    r, m = report["results"], report["machine"]
    b, ro, t = r["batch"], r["rollout"], r["tuning"]
    py = r["python_tick"]["us_per_tick"]
    n = str(b["particles"])
    lines = [
        "# Performance",
        "",
        "Generated by `scripts/bench.py`; do not edit by hand.",
        "",
        f"- Date: {report['date']}",
        f"- Command: `{report['command']}`" + (" (quick smoke run)" if report["quick"] else ""),
        f"- Machine: {m['cpu']}, {m['logical_cpus']} logical CPUs ({m['usable_cpus']} usable), "
        f"{m['platform']}; Python {m['python']}, numpy {m['numpy']}, MuJoCo {m['mujoco']}",
        f"- Load average (1 min) before / after: {report['load_before'][0]:.2f} / "
        f"{report['load_after'][0]:.2f}; after each measurement: "
        + ", ".join(f"{name} {load:.2f}" for name, load in report["load_after_each"].items())
        + ". The machine is shared: a load above 1 on 2 cores means another job held a "
        "core, which inflates every figure and above all the 2-thread ones.",
        f"- Scene: `{OBJECT}` spring object, 0.5 ms Euler steps, 1 kHz control (2 steps/tick)",
        "",
        "## Measurements",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| physics, callback backend (mjcb_act_dyn, in C where it builds) | "
        f"{r['physics']['callback']['us_per_step']:.2f} µs/step |",
        f"| physics, native dcmotor backend | "
        f"{r['physics']['native']['us_per_step']:.2f} µs/step |",
        f"| online mode, controller and motor in C inside the step: realtime factor | "
        f"{r['online']['c']['realtime_factor']:.1f}x ({r['online']['c']['us_per_step']:.2f} "
        f"µs/step; rollout limit of the same scene {r['online']['rollout_us_per_step']:.2f} "
        "µs/step) |",
        f"| online mode, controller in a Python mjcb_control (motor in C): realtime factor | "
        f"{r['online']['python']['realtime_factor']:.1f}x "
        f"({r['online']['python']['us_per_step']:.2f} µs/step) |",
        f"| swarm mode (controller in C inside mujoco.batch's steps), {n} sims, 1 thread: "
        f"aggregate realtime factor | "
        f"{b['1']['realtime_factor']:.1f}x ({b['1']['us_per_sim_step']:.2f} µs/sim-step; "
        f"rollout limit beside it {b['1']['rollout_us_per_sim_step']:.2f}) |",
        f"| swarm mode, {n} sims, 2 threads: aggregate realtime factor | "
        f"{b['2']['realtime_factor']:.1f}x ({b['2']['us_per_sim_step']:.2f} µs/sim-step; "
        f"rollout limit beside it {b['2']['rollout_us_per_sim_step']:.2f}) |",
        f"| batch numpy loop (controller between calls), {n} sims, 1 / 2 threads | "
        f"{b['numpy']['1']['us_per_sim_step']:.2f} / {b['numpy']['2']['us_per_sim_step']:.2f} "
        f"µs/sim-step ({b['numpy']['1']['us_per_tick']:.0f} / "
        f"{b['numpy']['2']['us_per_tick']:.0f} µs/tick) |",
        f"| mujoco.rollout limit, {n} sims, 1 thread | {ro['1']['us_per_sim_step']:.2f} "
        "µs/sim-step |",
        f"| mujoco.rollout limit, {n} sims, 2 threads | {ro['2']['us_per_sim_step']:.2f} "
        "µs/sim-step |",
        f"| Python tick (vectorised controller + cycle), n = 1 / {n} | {py['1']:.0f} / "
        f"{py[n]:.0f} µs |",
        f"| tuning {t['particles']}×{t['iterations']}, online | {t['online']['wall_s']:.1f} s "
        f"(best ISE {t['online']['best_ise']:.4f} N²·s; physics limit "
        f"{report['ratios']['tuning_online_physics_s']:.1f} s) |",
    ]
    for threads in ("1", "2"):
        done, plain = t[f"batch_{threads}"], t[f"batch_no_reevaluation_{threads}"]
        lines.append(f"| tuning {t['particles']}×{t['iterations']}, batch, {_threads(threads)}: "
                     f"best re-run each iteration / not re-run | {done['wall_s']:.1f} s / "
                     f"{plain['wall_s']:.1f} s (best ISE {done['best_ise']:.4f} N²·s; physics "
                     f"limit {report['ratios'][f'tuning_swarm_physics_s_{threads}']:.1f} s) |")
    lines += _peer_rows(r)
    lines += [
        f"| hold ISE of the nominal optimum: online / batch (open start) / batch (held start) | "
        f"{r['online']['ise_optimum']:.4f} / {b['ise_optimum']:.4f} / "
        f"{b['ise_optimum_held']:.4f} N²·s |",
        *_rig_rows(r),
        *_runner_rows(r),
        f"| peak resident memory (whole run) | {r['memory']['max_rss_mib']:.0f} MiB |",
        f"| traced Python peak of one batch call ({n} sims) | "
        f"{r['memory']['batch_call_traced_peak_kib']:.0f} KiB |",
        "",
        "## Targets",
        "",
        "| target | measured | verdict |",
        "|---|---|---|",
    ]
    lines += [f"| {row['target']} | {row['measured']} | {_verdict(row)} |"
              for row in report["targets"]]
    lines += ["", "## What bounds the figures", ""] + bounds(report)
    lines += ["", "## Past this machine: the swarm on a GPU with MuJoCo Warp", ""] + WARP_SECTION
    return "\n".join(lines) + "\n"


def _rig_rows(r: dict) -> list[str]:
    rig = r.get("rig")
    if rig is None:
        return []
    return [f"| online tuning {rig['particles']}×{rig['iterations']} through the virtual rig "
            f"over a pty / in process (interleaved) | {rig['rig_wall_s']:.1f} s / "
            f"{rig['in_process_wall_s']:.1f} s = {rig['rig_over_in_process']:.2f}x "
            f"({rig['cycles']} cycles; the rig's start {rig['rig_startup_s']:.1f} s apart; "
            f"host sent {rig['host_frames_sent']} frames, {rig['host_bytes_sent']} B, received "
            f"{rig['host_bytes_received']} B; {rig['retransmits']} retransmits; reports "
            f"{'identical' if rig['identical'] else 'NOT identical'}) |"]


def _peer_rows(r: dict) -> list[str]:
    if "lti_peer" not in r:
        return []
    peer = r["lti_peer"]
    label = ("| LTI peer: eq. (6) in python-control, ZOH at 1 ms, pyswarms GlobalBestPSO "
             "(seeded), tuning")
    if not peer.get("available"):
        return [f"{label} | {PEER_MISSING} |"]
    return [f"{label} {peer['particles']}×{peer['iterations']} | {peer['wall_s']:.2f} s (best "
            f"ISE {peer['best_ise']:.4f} N²·s over {peer['ticks']} ticks; control "
            f"{peer['control']}, pyswarms {peer['pyswarms']}) |"]


#: Item 6 of issue 15, on paper: static text (no GPU is measured here). Sources read in
#: google-deepmind/mujoco_warp at commit f76464fae745 (2026-08-21).
_MJW = "https://github.com/google-deepmind/mujoco_warp/blob/f76464fae745/mujoco_warp/_src/"
WARP_SECTION = [
    "Not measured: a plan, with its sources. MuJoCo Warp (MJWarp) is MuJoCo written in Warp "
    "for NVIDIA GPUs, built for throughput over latency: `mujoco_warp.step` advances many "
    "independent copies of a scene (*worlds*) at once "
    "([MJWarp docs](https://mujoco.readthedocs.io/en/stable/mjwarp/index.html); "
    f"`make_data`/`put_data(..., nworld=...)` in [`io.py`]({_MJW}io.py)).",
    "",
    "- **The motor.** MJWarp has MuJoCo's native DC motor (`DynType.DCMOTOR`, \"DC motor "
    f"dynamics\", in [`types.py`]({_MJW}types.py), stepped in [`forward.py`]({_MJW}forward.py)): "
    "our `native` backend's actuator maps onto it (not tried here).",
    "- **The custom motor.** `DynType.USER` is \"user-defined dynamics via act_dyn_callback\"; "
    "`Model.callback` (the `Callback` dataclass in `types.py`) holds `control`, `act_dyn`, "
    "`act_gain`, `act_bias`, called once per step for all worlds by `forward`/`fwd_actuation`. "
    "Its test (`test_act_dyn_callback` in "
    f"[`forward_test.py`]({_MJW}forward_test.py)) is a Python function launching a Warp "
    "kernel over `dim=(d.nworld,)` that writes `act_dot`: our `callback` backend (activation = "
    "current, R, L, Kb from `dynprm`) would be such a kernel.",
    "- **The controller** would be a `control` callback launching one kernel over all worlds: "
    "the sample-and-hold, bang-bang band, impedance laws, filtered derivatives and grip-cycle "
    "phases of `native_control.c`, with each world's state in its own `act`/user arrays.",
    "- **One particle per world.** `actuator_dynprm`/`actuator_gainprm` are `array(\"*\", "
    "\"nu\", ...)` in `types.py`, batchable per world by `put_model(mjm, batch_sizes=...)` "
    "(`io.py`) and read at `worldid % shape[0]` in `forward.py`; a particle's (m, b, k) would "
    "sit in such a per-world array of the controller kernel.",
    "- **Scale (estimate).** AMD's page on its ROCm port says MJWarp \"batches thousands of "
    "simulation worlds on one GPU\" ([What is MuJoCo Warp?](https://rocm.docs.amd.com/"
    "projects/mujoco-warp/en/docs-26.10/what-is-mujoco-warp.html)). Our scene is one "
    "actuator and one contact, so each iteration's particles × seeds × objects of a study "
    "(e.g. 24 × 100 seeds) could be the worlds of one launch, thousands of grip cycles at "
    "once; the iterations stay sequential (each one needs the last). An estimate from "
    "those sources; no GPU figure is measured here.",
    "- **What it would not cover.** A Python user law (`control_code='python'`) cannot run in "
    "a kernel, and nor can anything else written in Python in the step (the Python "
    "sensors, faults, the supervisor's MuJoCo-warning handling): they stay on the CPU paths. "
    "Bit-for-bit equality with the CPU C path is not expected (a different engine and "
    "operation order; Warp's precision not checked here), so it would be held to a "
    "tolerance. Whether the callbacks survive CUDA-graph capture was not checked.",
]


def bounds(report: dict) -> list[str]:
    """Plain-text explanation, with the numbers of this run."""
    r = report["results"]
    n = r["batch"]["particles"]
    py = r["python_tick"]["us_per_tick"][str(n)]
    tick = {t: r["batch"]["numpy"][t]["us_per_tick"] for t in ("1", "2")}
    physics = {t: r["rollout"][t]["us_per_sim_step"] * 2 * n for t in ("1", "2")}
    ratio = report["ratios"]
    return [
        "- **Swarm mode** steps the whole swarm's grip cycles inside mujoco.batch's steps, "
        "the controller, the cycle and the supervisor in C (`native_control.c`), one batch "
        f"call per {SWARM_CHUNK_TICKS} control ticks; Python only looks at which cycles are "
        f"done between calls. It ran at {ratio['swarm_over_rollout_1']:.2f}x and "
        f"{ratio['swarm_over_rollout_2']:.2f}x the rollout limit on 1 and 2 threads: what is "
        "left is the C controller's own work per step, a finished simulation idling to the "
        f"end of its call ({SWARM_CHUNK_TICKS // 2} ticks on average), and one MjData per "
        "simulation (the batch is persistent, so each keeps the load cell its last step "
        "left).",
        "- **Online mode** runs the controller and the motor in C inside mj_step: Python "
        "only supervises, once per 20 physics steps (the cycle's end, MuJoCo's warnings, "
        "the jaw's travel, a snapshot for the rare MuJoCo reset inside a step): "
        f"{ratio['online_over_rollout']:.2f}x the rollout limit of the same scene.",
        "- **Paper-size tuning** adds the PSO's own work (ask/tell between iterations) and, "
        "online, the recoveries after failed cycles, all inside the measured wall: "
        f"{ratio['tuning_online_over_physics']:.2f}x online, "
        f"{ratio['tuning_swarm_over_physics_1']:.2f}x and "
        f"{ratio['tuning_swarm_over_physics_2']:.2f}x in swarm mode on 1 and 2 threads, "
        "against the same cycles' steps at the rollout rate of this run. What is left "
        "bounds every figure: the physics, as MuJoCo steps it.",
        f"- **The numpy loop, per control tick** (1 ms, 2 physics steps of {n} simulations; "
        "it still runs a user's vector-form law and sensor noise): "
        f"{tick['1']:.0f} µs on 1 thread and {tick['2']:.0f} µs on 2. At the rollout rate the "
        f"physics alone would take {physics['1']:.0f} µs and {physics['2']:.0f} µs; the "
        f"vectorised controller and grip cycle take {py:.0f} µs of Python whatever n is "
        "(some 90 numpy calls on arrays of n inside `HybridForceController.update` and "
        "`GripCycleRunner.tick`: numpy's per-call overhead, not allocation, sets it; an "
        "allocation-free prototype of the two, bit-identical, saved about 15 %). The "
        "evaluator's own loop adds "
        "a few µs and allocates nothing. The Python tick does not shrink with threads, so "
        "the 2-thread ratio to the rollout limit is at least (physics/2 + Python) / "
        "(physics/2).",
        "- **Two threads** help only when the second core is idle: a batch call per tick "
        f"({r['python_tick']['ticks']} per nominal cycle) wakes and joins the pool's other "
        "thread each time, while "
        "mujoco.rollout makes one call per trajectory. When another job holds the second core "
        "of this shared machine (load above 1), the 2-thread batch is no faster than the "
        "1-thread one, and often slower (measured at loads of 1.3 to 1.8 while developing).",
        "- **Re-running the best** (TunerConfig.reevaluate_best, the default) rides in the "
        "swarm's batch: one more simulation per iteration, 1/24 of its cost. In batch mode it "
        "repeats the remembered cost exactly (every cycle starts from the same state), so it "
        "only matters when the object changes between iterations.",
        "- **Online mode in Python** (`control_code='python'`: a user's law, realistic "
        "sensors, faults) runs the scalar controller in a Python `mjcb_control`: a Python "
        "call per physics step, on one core.",
        "- **The rollout limit** is MuJoCo alone: the same trajectory open-loop, no Python "
        "between steps.",
        *_peer_bounds(r, ratio),
        *_grip_bounds(r),
    ]


def _grip_bounds(r: dict) -> list[str]:
    grip = r.get("grip")
    if not grip or not grip.get("available"):
        return []
    rest = grip["wall_s"] - grip["sim_time_s"] / grip["job_realtime_factor"]
    return [f"- **The main job end to end** ({grip['realtime_factor']:.1f}x) is the job "
            f"({grip['job_realtime_factor']:.1f}x: tuning and the final grip, motor in "
            f"{grip['motor_code']}, controller in {grip['control_code']}) plus {rest:.1f} s "
            "that are not simulation: the interpreter and mujoco's import, the GL probe, the "
            "figure, and above all rendering the 4 s video on the CPU (Mesa) and encoding it. "
            "Those do not shrink with faster physics; `--no-video` leaves the job's figure."]


def _peer_bounds(r: dict, ratio: dict) -> list[str]:
    peer = r.get("lti_peer")
    if peer is None:
        return []
    if not peer.get("available"):
        return [f"- **The LTI peer** was {PEER_MISSING}: no ratio to it."]
    wall = peer["wall_s"]
    floor = {name: ratio[f"tuning_{key}physics_s{suffix}"] / wall
             for name, key, suffix in (("online", "online_", ""), ("1", "swarm_", "_1"),
                                       ("2", "swarm_", "_2"))}
    return [
        "- **The LTI peer** (the paper's readers' setup) tuned the same "
        f"{peer['particles']}×{peer['iterations']} in {wall:.2f} s; our tunings took "
        f"{ratio['tuning_online_over_peer']:.1f}x (online) and "
        f"{ratio['tuning_swarm_1_over_peer']:.1f}x / {ratio['tuning_swarm_2_over_peer']:.1f}x "
        "(swarm, 1 / 2 threads) as long. What bounds the ratio is the physics: ours steps "
        "every grip cycle of the swarm (24 × 12 = 288 at the paper's size, at 0.5 ms steps "
        "with contact) through MuJoCo at the rollout rate, whose steps alone take "
        f"{floor['online']:.1f}x, {floor['1']:.1f}x and {floor['2']:.1f}x the peer's wall "
        "here, while the peer steps a 3-state linear recursion (one 3×3 matrix product per "
        "1 ms tick for the whole swarm). No speed-up of our Python or C brings the ratio "
        "below those floors without shortening the cycles or the physics.",
    ]


#: The measurements of a run, in the order they run (name: report key).
#: × real time the main job should reach end to end, video included (issue 15).
TARGET_GRIP_RTF = 60.0


def grip_end_to_end(size: Size, work: Workload) -> dict:
    """``scripts/grip.py --object soft`` as a user runs it (a subprocess: imports, tuning, the
    final grip, the figure, the CSV and the video), its wall time against the simulated time
    its summary reports. A quick run tunes 2 × 4 and skips nothing else."""
    import subprocess
    import sys

    script = Path(__file__).resolve().parents[2] / "scripts" / "grip.py"
    with tempfile.TemporaryDirectory() as out:
        argv = [sys.executable, str(script), "--object", "soft", "--out", out]
        if size.iterations < FULL.iterations:
            argv += ["--iterations", str(size.iterations), "--particles", str(size.particles)]
        start = time.perf_counter()
        done = subprocess.run(argv, capture_output=True, text=True, check=False,
                              env=dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl")))
        wall = time.perf_counter() - start
        if done.returncode != 0:
            return {"available": False, "reason": done.stderr.strip().splitlines()[-1:]}
        summary = json.loads((Path(out) / "soft.json").read_text())
    return {"available": True, "wall_s": wall, "sim_time_s": summary["sim_time_s"],
            "realtime_factor": summary["sim_time_s"] / wall,
            "job_realtime_factor": summary["realtime_factor"],
            "motor_code": summary.get("motor_code"), "control_code": summary.get("control_code")}


def rig_tuning(size: Size, work: Workload | None = None) -> dict:
    """Online tuning (particles × iterations, PSO, seed 0) through the virtual rig over a
    pty (:mod:`pso_mujoco.rig.virtual`: a second process, the protocol's frames, the host
    driver over pyserial) against the same tuning in process (InStepEvaluator), both on
    the nominal object from a fresh plant. The two step their iterations alternately, so
    the machine's load moves both alike; the rig's start (its process, MuJoCo's import,
    HELLO) is timed apart. ``identical``: the two tunings' reports are equal bit for bit."""
    from pso_mujoco.rig.host import RigEvaluator, RigLink
    from pso_mujoco.rig.virtual import spawn

    # Linear, as this workload has always run (PSOConfig's default was linear before
    # issue 22): its recorded timings stay comparable; both sides search the same space.
    config = TunerConfig(pso=PSOConfig(particles=size.particles, iterations=size.iterations,
                                       log_space=False))
    walls = {"in_process": 0.0, "rig": 0.0}
    reports: dict[str, list] = {"in_process": [], "rig": []}
    start = time.perf_counter()
    with spawn(object=OBJECT) as port, RigLink(port=port) as link:
        rig = RigEvaluator(link=link)
        startup = time.perf_counter() - start
        with Plant.make(object=OBJECT) as plant, InStepEvaluator(plant=plant) as local:
            tuners = {"in_process": OnlineTuner(evaluator=local, rng=np.random.default_rng(0),
                                                config=config),
                      "rig": OnlineTuner(evaluator=rig, rng=np.random.default_rng(0),
                                         config=config)}
            for _ in range(size.iterations):
                for name, tuner in tuners.items():
                    begin = time.perf_counter()
                    report = tuner.step_iteration()
                    walls[name] += time.perf_counter() - begin
                    reports[name].append((report.best_cost, list(report.costs),
                                          report.sim_time))
        frames, sent, received = link.frames_sent, link.bytes_sent, link.bytes_received
        retransmits = link.retransmits
    cycles = size.iterations * (size.particles + 1) - 1
    return {"particles": size.particles, "iterations": size.iterations, "cycles": cycles,
            "in_process_wall_s": walls["in_process"], "rig_wall_s": walls["rig"],
            "rig_over_in_process": walls["rig"] / walls["in_process"],
            "rig_startup_s": startup, "identical": reports["rig"] == reports["in_process"],
            "best_ise": reports["rig"][-1][0], "host_frames_sent": frames,
            "host_bytes_sent": sent, "host_bytes_received": received,
            "retransmits": retransmits}


MEASUREMENTS: tuple[tuple[str, Callable[[Size, Workload], dict]], ...] = (
    ("physics", physics), ("online", online), ("batch", batch), ("python_tick", python_tick),
    ("rollout", rollout_limit), ("tuning", tuning), ("lti_peer", lti_peer),
    ("runner", runner_overhead), ("grip", grip_end_to_end), ("rig", rig_tuning),
    ("memory", memory))


def run(size: Size, *, command: str, quick: bool,
        on_measured: Callable[[str, float, float], None] | None = None) -> dict:
    """Every measurement at ``size``: the report (plain data) with the targets.

    ``command`` and ``quick`` are recorded in it; ``on_measured(name, wall, load)`` is
    called as each measurement ends (its wall seconds and the 1-min load average).
    """
    report = {"date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
              "command": command, "quick": quick, "machine": machine(),
              "load_before": os.getloadavg()}
    work = workload()
    results, loads = {}, {}
    for name, measure in MEASUREMENTS:
        start = time.perf_counter()
        results[name] = measure(size, work)
        loads[name] = os.getloadavg()[0]
        if on_measured is not None:
            on_measured(name, time.perf_counter() - start, loads[name])
    report["results"] = results
    report["load_after_each"] = loads  # 1-min load average when each measurement ended
    report["load_after"] = os.getloadavg()
    report["ratios"] = ratios(results)
    report["targets"] = targets(results, quick=quick)
    return report


def write(report: dict, out: Path) -> Path:
    """The report as JSON to ``out`` and as markdown next to it (.md); returns the .md path."""
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2) + "\n")
    md = out.with_suffix(".md")
    md.write_text(markdown(report))
    return md
