"""The controller and the grip cycle in C inside the physics step, held to the Python path.

* One tick: the C tick and the Python runners (scalar and vectorised) give the same
  voltages and the same state, bit for bit, on streams with every branch (bang-bang,
  both law forms, position mode, broken readings, force-limit trips, travel guards,
  retreats).
* Online: ``InStepEvaluator`` on the C path runs the same cycles as on the Python path,
  bit for bit (results, the recorded trace, recoveries, the final physics state), on every
  object, both motor backends, both law forms, through failed cycles and their recovery,
  and through MuJoCo's own reset of the data inside a step.
* Swarm mode: ``BatchEvaluator`` on the C path equals its numpy loop and each particle's
  sequential reference, bit for bit.
* Selection: what the C path does not cover runs in Python, and the evaluator says why;
  ``control_code="c"`` refuses it; the job reports the code in its log and summary.
* Reserving userdata changes no physics (the pinned summaries prove it end to end).
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import mujoco
import numpy as np
import pytest

from pso_mujoco.control import (
    ControllerConfig,
    HybridForceController,
    Impedance,
    ScalarHybridForceController,
)
from pso_mujoco.control.cycle import GripCycle, GripCycleRunner, ScalarGripCycleRunner
from pso_mujoco.control.sensors import SensorModel
from pso_mujoco.control.types import CycleResult, ImpedanceParams
from pso_mujoco.evaluate import native_control as nc
from pso_mujoco.evaluate.batch import BatchEvaluator, run_sequential
from pso_mujoco.evaluate.faults import Fault, FaultInjector
from pso_mujoco.evaluate.online import InStepEvaluator
from pso_mujoco.model.openloop import record
from pso_mujoco.model.params import DEFAULT_DRIVE
from pso_mujoco.model.plant import CONTROLLER_USERDATA, Plant
from pso_mujoco.model.scene import SceneConfig

GEAR = DEFAULT_DRIVE.gear
GOOD = ImpedanceParams(m=0.01, b=15.4, k=5.4)  # the nominal optimum
SLUGGISH = ImpedanceParams(m=1.0, b=1.0, k=1.0)
STIFF = ImpedanceParams(m=100.0, b=500.0, k=900.0)
SHORT = GripCycle(hold_time=0.2)  # short cycles keep the file fast


@pytest.fixture(scope="module", autouse=True)
def c_available():
    reason = nc.unavailable_reason()
    if reason is not None:
        pytest.skip(reason)


@pytest.fixture(autouse=True)
def _no_callback_left_behind():
    assert mujoco.get_mjcb_control() is None
    yield
    assert mujoco.get_mjcb_control() is None


def test_the_c_state_is_the_parsed_layout_and_fits_the_reserved_userdata():
    assert nc.library().cdll.pso_control_state_size() == nc.SIZE == len(nc.FIELDS)
    assert nc.FIELDS[0] == "tag" and len(set(nc.FIELDS)) == nc.SIZE
    assert nc.SIZE <= CONTROLLER_USERDATA


# --- one tick, no physics ---------------------------------------------------------------
def _stream(steps: int, seed: int):
    """Readings that take every branch: contact, overshoot past the limit, broken readings,
    travel past the guards, load-cell glitches (single spikes, a short burst held over, a
    long one taken as real)."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps) * 1e-3
    force = np.clip(12.0 * (1 - np.exp(-t / 0.05)) + 1.5 * np.sin(40 * t), 0, None)
    force += rng.normal(0.0, 0.3, steps)
    angle = 2.0 * np.tanh(t / 0.1) + 0.01 * rng.normal(size=steps)
    for index in rng.choice(steps, 12, replace=False):
        force[index] = rng.choice([math.nan, math.inf, -math.inf, 400.0])
    for index in rng.choice(steps, 6, replace=False):
        angle[index] = rng.choice([math.nan, math.inf])
    quarter = steps // 4
    force[quarter:quarter + 3] = 300.0  # held over: a glitch of 3 ticks
    force[quarter + 40:quarter + 48] = 300.0  # past the 5-tick hold-over: real, a trip
    ramp = slice(steps // 2, steps // 2 + 200)  # past the guards' travel, no force
    angle[ramp] = np.linspace(2.0, 14.0, 200)
    force[ramp] = 0.1
    return force, angle


def _compared_slots(runner) -> np.ndarray:
    if isinstance(runner, ScalarGripCycleRunner):
        return np.array(sorted({nc.SLOT[slot] for _, (slot, _, _) in nc._scalar_table(runner)}))
    return np.array(sorted(nc.SLOT[slot] for slot, _, _ in
                           nc._CONTROLLER + nc._RUNNER + nc._INDIRECT + nc._DIRECT + nc._PARAMS))


@pytest.mark.parametrize("bound", [None, math.inf], ids=["plausibility", "unchecked"])
@pytest.mark.parametrize(("vector", "form", "bang"), [
    (False, "indirect", True), (False, "direct", True), (False, "indirect", False),
    (True, "indirect", True), (True, "direct", False)])
def test_one_c_tick_is_the_python_tick_bit_for_bit(vector, form, bang, bound):
    law = Impedance(form=form)
    config = ControllerConfig(bang_bang=bang, force_limit=30.0, force_rate_bound=bound)
    cycle = GripCycle(hold_time=0.3, open_timeout=0.2, close_timeout=0.5, max_travel=0.09,
                      search_travel=0.05)
    if vector:
        runner = GripCycleRunner(cycle=cycle, controller=HybridForceController(
            config=config, gear=GEAR, law=law, n=1))
    else:
        runner = ScalarGripCycleRunner(cycle=cycle, controller=ScalarHybridForceController(
            config=config, gear=GEAR, law=law))
    controller = runner.controller
    block, expected = np.zeros(nc.SIZE), np.zeros(nc.SIZE)
    nc.write(block, nc.configuration(controller, runner, law))

    def load(target):
        if vector:
            nc.load_vector(target[None], runner)
        else:
            nc.load_scalar(target, runner)

    slots = _compared_slots(runner)
    tick = nc.library().tick
    force, angle = _stream(1600, seed=11)
    controller.set_params((0.05, 20.0, 1.0))
    controller.reset(0.0)
    runner.start()
    load(block)
    trips = 0
    for i in range(len(force)):
        if i % 400 == 200:  # the evaluator's moves between ticks: re-arm, retreat, restart
            controller.clear_trip()
            (runner.retreat if i % 800 == 200 else runner.start)()
            load(block)
        want = runner.tick(force[i], angle[i])
        got = tick(block.ctypes.data, float(force[i]), float(angle[i]), int(vector))
        assert got == float(np.ravel(want)[0]), i
        trips += bool(block[nc.SLOT["tripped"]])
        load(expected)
        assert np.array_equal(block[slots], expected[slots], equal_nan=True), (
            i, [nc.FIELDS[s] for s in slots if not (block[s] == expected[s]
                                                   or (block[s] != block[s]
                                                       and expected[s] != expected[s]))])
    assert trips, "the stream trips"
    glitches = block[nc.SLOT["glitches"]]
    assert glitches > 0 if bound is None else glitches == 0


# --- online: the same cycles on the running plant ---------------------------------------
def _online(code: str, *, object: str = "nominal", motor: str = "callback",
            params=(GOOD, SLUGGISH), observe_at: int | None = None, corrupt=None,
            **options):
    """Cycles on a fresh plant: results, trace rows, recoveries and the final state."""
    with Plant.make(object=object, motor=motor) as plant, InStepEvaluator(
            plant=plant, control_code=code, cycle=options.pop("cycle", SHORT),
            **options) as evaluator:
        assert evaluator.control_code == code, evaluator.control_code_reason
        trace = evaluator.record(30_000)
        chunks = [0]

        def observe() -> None:
            chunks[0] += 1
            if chunks[0] == 30:
                corrupt(plant)

        results = [evaluator.run_cycle(item, observe=observe if index == observe_at else None)
                   for index, item in enumerate(params)]
        state = np.empty(mujoco.mj_stateSize(plant.model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
        mujoco.mj_getState(plant.model, plant.data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        rows = trace._rows[:trace.size].copy()
        return results, rows, list(evaluator.recoveries), state


def _assert_same_online(c, python) -> None:
    (c_results, c_rows, c_recoveries, c_state), (p_results, p_rows, p_recoveries, p_state) = (
        c, python)
    assert c_results == p_results
    assert c_rows.shape == p_rows.shape and np.array_equal(c_rows, p_rows, equal_nan=True)
    assert c_recoveries == p_recoveries
    assert np.array_equal(c_state, p_state)


@pytest.mark.parametrize("motor", ["callback", "native"])
@pytest.mark.parametrize("object", ["soft", "nominal", "hard", "sponge"])
def test_online_c_path_is_the_python_path_bit_for_bit(object, motor):
    c = _online("c", object=object, motor=motor)
    _assert_same_online(c, _online("python", object=object, motor=motor))
    results, rows = c[0], c[1]
    assert all(r.reached_band and not r.failed for r in results)
    assert len({r.ise for r in results}) == 2, "the particles differ"
    assert rows.shape[1] == 9 and np.isfinite(rows[:, 7:]).all(), "current and travel traced"


def test_online_direct_form_and_pure_impedance_are_the_python_path():
    for options in (dict(law=Impedance(form="direct")),
                    dict(controller=ControllerConfig(bang_bang=False))):
        _assert_same_online(_online("c", object="hard", **options),
                            _online("python", object="hard", **options))


def test_a_force_limit_trip_and_its_recovery_are_the_python_path():
    options = dict(object="hard", controller=ControllerConfig(force_limit=10.5),
                   params=(ImpedanceParams(m=0.01, b=2.0, k=0.01), GOOD))
    c = _online("c", **options)
    _assert_same_online(c, _online("python", **options))
    tripped, after = c[0]
    assert tripped.failed == "force limit" and after.failed == ""
    assert [r.action for r in c[2]] == ["opened"]


def _nan_current(plant):
    plant.data.act[:] = math.nan  # the supervisor resets: Plant.reset_open keeps userdata


def _huge_speed(plant):
    plant.data.qvel[:] = 1e12  # MuJoCo resets the data itself inside the next step


@pytest.mark.parametrize(("corrupt", "reason", "action"), [
    (_nan_current, "non-finite state", "reset"),
    (_huge_speed, "MuJoCo warning", "opened"),
])
def test_resets_of_the_data_are_the_python_path(corrupt, reason, action):
    options = dict(object="nominal", params=(GOOD, GOOD, GOOD), observe_at=1, corrupt=corrupt)
    c = _online("c", **options)
    _assert_same_online(c, _online("python", **options))
    assert [r.failed for r in c[0]] == ["", reason, ""]
    assert [r.action for r in c[2]] == [action]


def test_a_python_dispatcher_on_top_chains_into_the_c_controller():
    alone = _online("c", params=(GOOD,))
    with Plant.make(object="nominal") as a, Plant.make(object="hard") as b:
        with InStepEvaluator(plant=a, control_code="c", cycle=SHORT) as c_side:
            trace = c_side.record(30_000)
            with InStepEvaluator(plant=b, control_code="python") as python_side:
                # b's Python dispatcher displaced the C pointer: a's steps go through it.
                assert mujoco.get_mjcb_control() is not nc.library().control
                result = c_side.run_cycle(GOOD)
                other = python_side.run_cycle(GOOD)
            assert mujoco.get_mjcb_control() is nc.library().control
    assert result == alone[0][0] and np.array_equal(trace._rows[:trace.size], alone[1])
    assert other.reached_band and not other.failed


def test_a_python_controller_installed_first_sends_auto_to_python():
    with Plant.make(object="nominal") as a, Plant.make(object="hard") as b:
        with InStepEvaluator(plant=b, control_code="python"):
            with InStepEvaluator(plant=a) as auto:
                assert auto.control_code == "python"
                assert "Python mjcb_control" in auto.control_code_reason
                assert not auto.run_cycle(GOOD).failed
            with pytest.raises(nc.CannotChain), InStepEvaluator(plant=a, control_code="c"):
                pass


# --- selection --------------------------------------------------------------------------
class _NotImpedance(Impedance):
    """A user's law (here a subclass, which could override either form)."""


def test_what_the_c_path_does_not_cover_runs_in_python_and_says_why():
    with Plant.make(object="nominal") as plant:
        cases = {
            "law": dict(law=_NotImpedance()),
            "sensor": dict(sensors=SensorModel.realistic(), rng=np.random.default_rng(0)),
            "fault": dict(faults=FaultInjector(
                faults=[Fault.parse("spike:load_cell:at=1,size=30")])),
        }
        for word, options in cases.items():
            evaluator = InStepEvaluator(plant=plant, **options)
            assert evaluator.control_code == "python"
            assert word in evaluator.control_code_reason
            with pytest.raises(ValueError, match="control_code='c'"):
                InStepEvaluator(plant=plant, control_code="c", **options)
        default = InStepEvaluator(plant=plant)
        assert (default.control_code, default.control_code_reason) == ("c", None)
        forced = InStepEvaluator(plant=plant, control_code="python")
        assert (forced.control_code, forced.control_code_reason) == ("python", None)
        with pytest.raises(ValueError, match="control_code"):
            InStepEvaluator(plant=plant, control_code="fortran")
    with Plant.make(object="nominal", userdata=0) as bare:
        with pytest.warns(RuntimeWarning, match="runs the Python controller: the model "
                                                "reserves 0 doubles of mjData.userdata"):
            evaluator = InStepEvaluator(plant=bare)  # never silent
        assert evaluator.control_code == "python" and "userdata" in evaluator.control_code_reason
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # chosen: no warning
            assert InStepEvaluator(plant=bare, control_code="python").control_code == "python"
    # One way to build a plant: Plant(SceneConfig) reserves the room Plant.make does.
    with Plant(SceneConfig.make(object="nominal")) as built:
        assert built.model.nuserdata == CONTROLLER_USERDATA
        assert InStepEvaluator(plant=built).control_code == "c"
    assert BatchEvaluator(law=_NotImpedance()).control_code == "python"
    noisy = BatchEvaluator(sensors=SensorModel.realistic(), rng=np.random.default_rng(0))
    assert noisy.control_code == "python" and noisy.model.nuserdata == 0


def test_reserved_userdata_changes_no_physics():
    runs = []
    for userdata in (0, CONTROLLER_USERDATA):
        with Plant.make(object="soft", userdata=userdata) as plant:
            assert plant.model.nuserdata == userdata
            runs.append(record(plant, voltage=lambda t: 24.0 if t < 0.4 else -6.0,
                               duration=0.6))
    for field in ("current", "jaw_position", "jaw_velocity", "contact_force"):
        assert np.array_equal(getattr(runs[0], field), getattr(runs[1], field)), field


# --- swarm mode -------------------------------------------------------------------------
SWARM = [GOOD, SLUGGISH, STIFF, ImpedanceParams(m=0.01, b=2.0, k=0.01)]


def _assert_same(batch: CycleResult, reference: CycleResult) -> None:
    for field in dataclasses.fields(CycleResult):
        got, want = getattr(batch, field.name), getattr(reference, field.name)
        if isinstance(want, float) and math.isnan(want):
            assert isinstance(got, float) and math.isnan(got), (field.name, got, want)
        else:
            assert got == want, (field.name, got, want)


@pytest.mark.parametrize(("options", "warm", "count"), [
    (dict(object="nominal", threads=2), False, 4),
    (dict(object="nominal", threads=1, law=Impedance(form="direct")), False, 4),
    (dict(object="hard", threads=2, controller=ControllerConfig(force_limit=10.5)), False, 4),
    (dict(object="nominal", threads=2), True, 2),  # a held start opens first: longer
    (dict(object="sponge", threads=2), False, 2),  # the flex object: slow to simulate
])
def test_the_swarm_in_c_is_the_numpy_loop_and_each_particle_alone(options, warm, count):
    extra = dict(cycle=GripCycle(hold_time=0.3), warm_up=GOOD if warm else None)
    c = BatchEvaluator(**options, **extra)
    numpy_loop = BatchEvaluator(**options, **extra, control_code="python")
    assert c.control_code == "c" and numpy_loop.control_code == "python"
    traces = [c.record(20_000), numpy_loop.record(20_000)]
    swarm = SWARM[:count]
    results = c.run_cycles(swarm)
    assert results == numpy_loop.run_cycles(swarm)
    assert np.array_equal(traces[0]._rows[:traces[0].size], traces[1]._rows[:traces[1].size],
                          equal_nan=True) and traces[0].size > 0
    law = options.get("law", Impedance())
    pick = 3 if options.get("controller") else 1  # the one that trips, else a plain one
    _assert_same(results[pick], run_sequential(
        SWARM[pick], start=c.start, object=options["object"],
        controller=options.get("controller"), law=law, cycle=c.cycle))
    (alone,) = c.run_cycles([SWARM[pick]])  # a batch of one: the same, whatever shares it
    _assert_same(alone, results[pick])
    assert len({r.ise for r in results}) > 1, "the particles differ"


def test_swarm_objects_per_simulation_and_the_unfinished_cycle():
    c = BatchEvaluator(object="nominal", cycle=GripCycle(hold_time=0.3), threads=2)
    numpy_loop = BatchEvaluator(object="nominal", cycle=GripCycle(hold_time=0.3), threads=2,
                                control_code="python")
    objects = ["soft", "hard", "nominal", "hard"]
    assert c.run_cycles(SWARM, objects=objects) == numpy_loop.run_cycles(SWARM,
                                                                         objects=objects)
    # A cycle that cannot finish in its ticks: frozen at max_ticks, as the numpy loop does.
    slow = dict(object="soft", cycle=GripCycle(hold_time=0.3, close_timeout=0.05,
                                               open_timeout=0.05))
    short_c, short_numpy = BatchEvaluator(**slow), BatchEvaluator(**slow, control_code="python")
    short_c._max_ticks = short_numpy._max_ticks = 200  # 0.2 s: the hold cannot end
    (result,) = short_c.run_cycles([GOOD])
    assert result.failed == "cycle did not finish"
    assert [result] == short_numpy.run_cycles([GOOD])


# --- the job ----------------------------------------------------------------------------
def test_the_job_logs_and_reports_the_control_code():
    from pso_mujoco.job import JobConfig, run_job
    from pso_mujoco.outputs import summary

    summaries = {}
    for code in ("auto", "python"):
        lines: list[str] = []
        result = run_job(JobConfig(object="hard", iterations=1, particles=2, final_hold=0.2,
                                   control_code=code), log=lines.append)
        data = summary(result, video=None, figure="")
        expected = "c" if code == "auto" else "python"
        assert data["control_code"] == expected
        assert f"controller in {'C' if expected == 'c' else 'Python'}" in lines
        for key in ("wall_time_s", "realtime_factor", "control_code"):
            data.pop(key)
        summaries[code] = data
    assert summaries["auto"] == summaries["python"]
    with pytest.raises(ValueError, match="control_code"):
        JobConfig(control_code="fortran")
