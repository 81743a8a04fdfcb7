"""Load-cell plausibility (issue 14, item 3): a glitch is held over, a real over-force trips.

* The bound: :func:`force_rise_bound`'s closed form on the built-in objects, and what a
  run's configuration gets by default.
* On the real plant: a single-sample 200 N spike on a 10 N grip is held over and counted,
  and nothing trips (with the check off, ``force_rate_bound=inf``, it trips, as before),
  through the fault injector and on both the Python and the C controller path; a real
  over-force trips in the same tick with and without the check.
* Ordinary grips on every built-in object see no glitch: the true reading never climbs
  above its running peak by even the unmargined bound.
* The rules, tick by tick, on the scalar, the vectorised and the C controller, bit for
  bit: single spikes, the hold-over's limit, falls and returns, re-arming, broken readings.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from pso_mujoco.control import (
    FORCE_RISE_MARGIN,
    GLITCH_HOLD,
    ControllerConfig,
    HybridForceController,
    Impedance,
    ScalarHybridForceController,
    force_rise_bound,
    plant_force_rise_bound,
)
from pso_mujoco.control.cycle import GripCycle, GripCycleRunner, Phase, ScalarGripCycleRunner
from pso_mujoco.control.types import ImpedanceParams
from pso_mujoco.evaluate import native_control as nc
from pso_mujoco.evaluate.faults import Fault, FaultInjector
from pso_mujoco.evaluate.online import InStepEvaluator
from pso_mujoco.model.params import (
    DEFAULT_DRIVE,
    LOAD_CELL_RATING_N,
    OBJECTS,
    TABLE_I,
    DriveParams,
    ObjectParams,
    object_params,
)
from pso_mujoco.model.plant import NAMES, Plant

GEAR = DEFAULT_DRIVE.gear
GOOD = ImpedanceParams(m=0.01, b=15.4, k=5.4)  # the nominal optimum
RELAY = ImpedanceParams(m=0.01, b=0.01, k=0.01)  # bang-bang all through the hold
HOLD = GripCycle(hold_time=0.3)
SPEED = DEFAULT_DRIVE.jaw_speed(TABLE_I)  # m/s, 46.6 mm/s at 24 V
BOUND = ControllerConfig().force_rate_bound  # N per tick, the default: the hard object's
UNCHECKED = ControllerConfig(force_rate_bound=math.inf)


def _c_available() -> bool:
    return nc.unavailable_reason() is None


# --- the bound ----------------------------------------------------------------------------
def test_the_bound_is_the_closed_form_on_the_built_in_objects():
    h = 1e-3
    assert SPEED == pytest.approx(0.04658, abs=1e-5)
    for name, expected in (("soft", 0.764), ("nominal", 1.76), ("hard", 4.19),
                           ("sponge", 0.0556)):
        obj = OBJECTS[name]
        bound = force_rise_bound(obj.stiffness, obj.damping, SPEED, h)
        assert bound == FORCE_RISE_MARGIN * (obj.stiffness * SPEED * h + obj.damping * SPEED)
        assert bound == pytest.approx(expected, rel=2e-3), name
    hard = OBJECTS["hard"]
    assert hard.damping == 2.0 * 2.0 * math.sqrt(5000.0 * 0.020)  # c = 2 ζ √(k m_pad), ζ = 2
    # The default, for_plant and the run's objects: never below the hardest built-in.
    assert BOUND == force_rise_bound(hard.stiffness, hard.damping, SPEED, h)
    assert ControllerConfig.for_plant(TABLE_I, DEFAULT_DRIVE) == ControllerConfig()
    assert plant_force_rise_bound(objects=(OBJECTS["soft"],)) == BOUND
    stiff = ObjectParams(name="stiff", kind="spring", stiffness=50_000.0, damping=0.0,
                         max_compression=0.01, description="")
    assert ControllerConfig.for_plant(TABLE_I, DEFAULT_DRIVE, objects=(stiff,)).force_rate_bound \
        == pytest.approx(2.0 * 50_000.0 * SPEED * h)
    # It follows the period and the plant's jaw speed.
    slow = ControllerConfig(control_period=2e-3).force_rate_bound
    assert slow == force_rise_bound(hard.stiffness, hard.damping, SPEED, 2e-3) > BOUND
    fast_drive = DriveParams(lead=0.050, supply_voltage=48.0)
    assert ControllerConfig.for_plant(TABLE_I, fast_drive).force_rate_bound == pytest.approx(
        2.0 * BOUND)
    with pytest.raises(ValueError, match=r"force_rise_bound: jaw_speed must be finite and > 0 "
                                         r"\(m/s\), got 0.0"):
        force_rise_bound(1000.0, 1.0, 0.0, h)
    with pytest.raises(ValueError, match=r"force_rise_bound: stiffness must be finite and >= 0"):
        force_rise_bound(math.nan, 1.0, SPEED, h)


def test_the_evaluators_derive_the_bound_from_the_objects_the_run_can_meet():
    stiffer = Fault.parse("stiffness:object:at=0.5,size=40000")
    with Plant.make(object="nominal", userdata=0) as plant:
        plain = InStepEvaluator(plant=plant)
        faulted = InStepEvaluator(plant=plant, faults=FaultInjector(faults=[stiffer]))
    assert plain.controller_config.force_rate_bound == BOUND
    nominal = OBJECTS["nominal"]
    assert faulted.controller_config.force_rate_bound == force_rise_bound(
        40_000.0, nominal.damping, SPEED, 1e-3)


# --- the real plant -------------------------------------------------------------------------
def _spiked(code: str, controller: ControllerConfig | None, *, size: float = 200.0):
    """One grip on nominal; 0.1 s into the hold the load cell reads ``size`` N too much for
    one control sample (written into the sensor between steps: the C path reads it too)."""
    with Plant.make(object="nominal") as plant, InStepEvaluator(
            plant=plant, control_code=code, controller=controller, cycle=HOLD) as evaluator:
        assert evaluator.control_code == code, evaluator.control_code_reason
        trace = evaluator.record(10_000)
        adr = int(plant.model.sensor_adr[plant.model.sensor(NAMES.load_cell).id])
        done = []

        def observe() -> None:  # between chunks: the next physics step is a control tick
            runner = evaluator.runner
            if not done and runner.phase == Phase.HOLDING and runner.phase_time > 0.1:
                plant.data.sensordata[adr] += size
                done.append(plant.time)

        result = evaluator.run_cycle(GOOD, observe=observe)
        rows = trace._rows[:trace.size].copy()
        return result, rows, evaluator.controller.glitches


@pytest.mark.parametrize("code", ["python", pytest.param("c", marks=pytest.mark.skipif(
    not _c_available(), reason="the C controller is not available"))])
def test_a_200_N_spike_on_a_10_N_grip_is_held_over_not_tripped(code):
    checked, rows, glitches = _spiked(code, None)
    before, _, _ = _spiked(code, UNCHECKED)
    force, voltage = rows[:, 1], rows[:, 3]
    spike = int(np.argmax(force))
    assert force[spike] > LOAD_CELL_RATING_N and np.sort(force)[-2] < 15.0, "one sample"
    # Before (the check off): the drive is cut, the cycle fails on the force limit.
    assert before.tripped and before.failed == "force limit" and before.glitches == 0
    # Now: flagged and held over; the drive runs on and the cycle scores.
    assert not checked.tripped and not checked.failed and math.isfinite(checked.cost)
    assert checked.glitches == glitches == 1
    assert voltage[spike] != 0.0 and voltage[spike + 1] != 0.0, "the drive is not cut"
    assert checked.peak_force < 15.0, "the metrics see the reading held over"
    clean, _, _ = _spiked(code, None, size=0.0)
    assert clean.glitches == 0
    assert checked.ise == pytest.approx(clean.ise, rel=0.02)


@pytest.mark.skipif(not _c_available(), reason="the C controller is not available")
def test_the_c_path_holds_the_spike_over_as_the_python_path_does():
    c, c_rows, _ = _spiked("c", None)
    python, python_rows, _ = _spiked("python", None)
    assert c == python and c.glitches == 1
    assert np.array_equal(c_rows, python_rows, equal_nan=True)


def test_the_spike_fault_no_longer_trips_and_is_counted():
    """The issue's case through the fault injector: ``spike:load_cell`` (one sample, 200 N)
    in the hold of a 10 N grip, the true force about 10 N."""
    results = {}
    for name, controller in (("checked", None), ("unchecked", UNCHECKED)):
        injector = FaultInjector(faults=[Fault.parse("spike:load_cell:cycle=0,at=0.6,size=200")])
        with Plant.make(object="nominal") as plant, InStepEvaluator(
                plant=plant, faults=injector, controller=controller, cycle=HOLD) as evaluator:
            results[name] = evaluator.run_cycle(GOOD)
        assert injector.events[0].start is not None, "the spike fired"
        assert injector.peak_force < 15.0, "the true force stayed near 10 N"
    assert results["unchecked"].tripped and results["unchecked"].failed == "force limit"
    assert not results["checked"].tripped and not results["checked"].failed
    assert results["checked"].glitches == 1


@pytest.mark.parametrize("code", ["python", pytest.param("c", marks=pytest.mark.skipif(
    not _c_available(), reason="the C controller is not available"))])
def test_a_real_over_force_trips_in_the_same_tick_with_and_without_the_check(code):
    """The bang-bang approach on the hard object overshoots 11 N at plausible rates: with
    an 11 N limit the drive is cut in the same tick, whether the check runs or not."""
    runs = []
    for bound in (None, math.inf):
        with Plant.make(object="hard") as plant, InStepEvaluator(
                plant=plant, control_code=code, cycle=HOLD,
                controller=ControllerConfig(force_limit=11.0, force_rate_bound=bound)) as ev:
            trace = ev.record(10_000)
            result = ev.run_cycle(RELAY)
            runs.append((result, trace._rows[:trace.size].copy()))
    (checked, checked_rows), (unchecked, unchecked_rows) = runs
    assert checked.tripped and checked.failed == "force limit" and checked.glitches == 0
    assert checked == unchecked
    assert np.array_equal(checked_rows, unchecked_rows)
    cut = int(np.argmax(checked_rows[:, 1] > 11.0))
    assert checked_rows[cut, 3] == 0.0 and checked_rows[cut - 1, 3] != 0.0, "cut at once"


@pytest.mark.parametrize("object", ["soft", "nominal", "hard", "sponge"])
def test_ordinary_grips_see_no_glitch_on_any_built_in_object(object):
    """No false glitch: in ordinary grips (the optimum, and a relay that bang-bangs through
    the hold) the true reading never climbs above its running peak by the bound without
    its margin, let alone with it."""
    climbs = []
    with Plant.make(object=object) as plant, InStepEvaluator(plant=plant,
                                                             cycle=HOLD) as evaluator:
        trace = evaluator.record(20_000)
        for params in (GOOD, RELAY, GOOD):
            trace.clear()
            result = evaluator.run_cycle(params)
            assert result.glitches == 0 and not result.failed, (params, result)
            # The controller's own reference: the peak since the cycle re-armed it.
            force = trace.column("force")
            peak = np.maximum.accumulate(force)
            climbs.append(float(np.max(force[1:] - peak[:-1])))
    assert 0.1 < max(climbs) < BOUND / FORCE_RISE_MARGIN, climbs


# --- the rules, tick by tick: scalar, vectorised and C alike --------------------------------
def _controllers(config: ControllerConfig):
    """A scalar and a vectorised (n = 1) runner, and a C state block that mirrors them."""
    cycle = GripCycle()
    scalar = ScalarGripCycleRunner(cycle=cycle, controller=ScalarHybridForceController(
        config=config, gear=GEAR))
    vector = GripCycleRunner(cycle=cycle, controller=HybridForceController(
        config=config, gear=GEAR, n=1))
    for runner in (scalar, vector):  # holding a 10 N command, in force mode
        runner.controller.set_params(GOOD.as_tuple())
        runner.controller.reset(0.0)
        runner.start()
    scalar.phase, scalar.command, scalar.controller.force_mode = int(Phase.HOLDING), 10.0, True
    vector.phase[:], vector.command[:], vector.controller.force_mode[:] = Phase.HOLDING, 10.0, True
    blocks = {}
    if _c_available():
        for mode, runner in ((0, scalar), (1, vector)):
            block = np.zeros(nc.SIZE)
            nc.write(block, nc.configuration(runner.controller, runner, Impedance()))
            if mode:
                nc.load_vector(block[None], runner)
            else:
                nc.load_scalar(block, runner)
            blocks[mode] = block
    return scalar, vector, blocks


def _run(config: ControllerConfig, forces, *, clear_at=(), rearm_at=()) -> dict:
    """Tick the three forms on ``forces`` (the angle still); their outputs must agree bit
    for bit. Returns per tick: voltage, tripped, glitch; and the final glitch counts."""
    scalar, vector, blocks = _controllers(config)
    tick = nc.library().tick if blocks else None
    out = {"voltage": [], "tripped": [], "glitch": []}
    for i, force in enumerate(forces):
        if i in clear_at or i in rearm_at:
            for controller in (scalar.controller, vector.controller):
                (controller.clear_trip if i in clear_at else controller.rearm)()
            for mode, block in blocks.items():
                (nc.load_vector(block[None], vector) if mode else nc.load_scalar(block, scalar))
        v_scalar = scalar.tick(float(force), 0.0)
        v_vector = float(vector.tick(np.array([force]), np.zeros(1))[0])
        assert v_scalar == v_vector, i
        for mode, block in blocks.items():
            assert tick(block.ctypes.data, float(force), 0.0, mode) == v_scalar, (i, mode)
        c = scalar.controller
        assert (c.glitch, c.held, c.glitches, c.tripped, c.arming) == (
            bool(vector.controller.glitch[0]), int(vector.controller.held[0]),
            int(vector.controller.glitches[0]), bool(vector.controller.tripped[0]),
            int(vector.controller.arming[0])), i
        assert c.accepted == vector.controller.accepted[0]
        assert (math.isnan(c.ceiling) and math.isnan(vector.controller.ceiling[0])) or (
            c.ceiling == vector.controller.ceiling[0])
        for block in blocks.values():
            assert block[nc.SLOT["glitches"]] == c.glitches
            assert block[nc.SLOT["tripped"]] == c.tripped
            assert block[nc.SLOT["held"]] == c.held
            assert block[nc.SLOT["arming"]] == c.arming
            assert block[nc.SLOT["cycle_glitches"]] == scalar._glitches
        out["voltage"].append(v_scalar)
        out["tripped"].append(c.tripped)
        out["glitch"].append(c.glitch)
    out["glitches"] = scalar.controller.glitches
    out["cycle_glitches"] = int(scalar.metrics().glitches[0])
    assert out["cycle_glitches"] == int(vector.metrics().glitches[0])
    out["peak"] = float(scalar.metrics().peak_force[0])
    if all(math.isfinite(force) for force in forces):  # (non-finite: numpy's maximum is nan)
        assert out["peak"] == float(vector.metrics().peak_force[0])
    return out


def _hold(n: int = 30, level: float = 10.0) -> list[float]:
    return [level] * n


def test_a_single_spike_is_held_over_counted_and_cannot_trip():
    forces = _hold() + [212.0] + _hold()
    checked, unchecked = _run(ControllerConfig(), forces), _run(UNCHECKED, forces)
    assert checked["glitch"] == [False] * 30 + [True] + [False] * 30
    assert checked["glitches"] == checked["cycle_glitches"] == 1
    assert not any(checked["tripped"]) and checked["peak"] == 10.0
    assert checked["voltage"][30] == checked["voltage"][29], "the tick used the held reading"
    assert unchecked["tripped"][30] and unchecked["glitches"] == 0, "before: it tripped"


def test_a_persistent_implausible_reading_is_taken_as_real_after_the_hold_over():
    forces = _hold() + [200.0] * 20
    out = _run(ControllerConfig(), forces)
    assert out["glitch"][30:30 + GLITCH_HOLD] == [True] * GLITCH_HOLD
    assert out["glitches"] == GLITCH_HOLD
    first = out["tripped"].index(True)
    assert first == 30 + GLITCH_HOLD, "accepted, and tripped, after the hold-over"
    three = _run(ControllerConfig(glitch_hold=3), forces)
    assert three["tripped"].index(True) == 33 and three["glitches"] == 3


def test_a_real_over_force_trips_in_the_same_tick():
    """A ramp at 90 % of the bound per tick from 10 N past the limit."""
    ramp = [10.0 + 0.9 * BOUND * i for i in range(60)]
    checked, unchecked = _run(ControllerConfig(), ramp), _run(UNCHECKED, ramp)
    assert checked["glitches"] == 0
    assert checked["tripped"].index(True) == unchecked["tripped"].index(True)
    assert ramp[checked["tripped"].index(True)] > LOAD_CELL_RATING_N
    assert checked["voltage"] == unchecked["voltage"]


def test_the_allowance_grows_with_the_ticks_since_the_last_accepted_reading():
    """Held once, the next reading may be two bounds above the ceiling."""
    out = _run(ControllerConfig(), _hold() + [10.0 + 1.5 * BOUND, 10.0 + 1.9 * BOUND])
    assert out["glitch"][30:] == [True, False]


def test_falls_are_never_held_and_a_return_to_the_peak_is_plausible():
    """MuJoCo's contact drops out for a sample under bang-bang; a dropout reads 0: the fall
    and the return are both accepted. A climb past the earlier peak is checked."""
    forces = _hold() + [0.0] + _hold() + [0.0, 0.0, 0.0] + _hold() + [0.0, 10.0 + 2 * BOUND]
    out = _run(ControllerConfig(), forces)
    assert out["glitch"] == [False] * (len(forces) - 1) + [True]


def test_reset_and_rearm_accept_the_next_readings_and_broken_readings_keep_todays_behaviour():
    # After rearm (an object swapped: the force steps with the stiffness, no motion) the
    # next glitch_hold readings are accepted as they are; clear_trip changes nothing.
    forces = _hold() + [60.0] + _hold(level=60.0)
    assert _run(ControllerConfig(), forces, rearm_at=(30,))["glitches"] == 0
    assert _run(ControllerConfig(), forces, clear_at=(30,))["glitches"] == GLITCH_HOLD
    assert _run(ControllerConfig(), forces)["glitches"] == GLITCH_HOLD
    # After reset the first readings too (here: a flicker, then the grip the plant holds).
    assert _run(ControllerConfig(), [0.0, 10.0, 0.0, 12.0] + _hold())["glitches"] == 0
    # A dropout at the tick the drive is re-armed still returns plausibly.
    assert _run(ControllerConfig(), _hold() + [0.0] + _hold(), clear_at=(30,))["glitches"] == 0
    # A non-finite reading: never a glitch; diverged and cut as before, checked or not.
    broken = _hold(level=9.0) + [math.nan] + _hold(level=9.0) + [math.inf] + _hold(level=9.0)
    checked, unchecked = _run(ControllerConfig(), broken), _run(UNCHECKED, broken)
    assert checked["voltage"] == unchecked["voltage"]
    assert checked["voltage"][29] != 0.0, "the law was driving"
    assert set(checked["voltage"][30:]) == {0.0}, "cut from the broken reading on"
    assert not any(checked["glitch"])


@pytest.mark.skipif(not _c_available(), reason="the C controller is not available")
def test_the_c_controllers_reset_and_rearm_write_the_python_state():
    with Plant.make(object="nominal") as plant, InStepEvaluator(plant=plant,
                                                                cycle=HOLD) as evaluator:
        assert evaluator.control_code == "c"
        native = evaluator.controller
        assert math.isnan(native.ceiling) and native.held == 0 and native.glitches == 0
        assert native.arming == GLITCH_HOLD
        evaluator.run_cycle(GOOD)
        ceiling = native.ceiling
        assert ceiling > 9.0 and native.accepted > 5.0 and native.arming == 0
        native.held = 2
        native.clear_trip()
        assert (native.ceiling, native.held, native.arming) == (ceiling, 2, 0)
        native.rearm()
        assert (native.ceiling, native.held, native.arming) == (ceiling, 0, GLITCH_HOLD)
        native.glitches = 3
        native.reset(plant.rotor_angle)
        assert (math.isnan(native.ceiling), native.accepted, native.glitches, native.glitch,
                native.arming) == (True, 0.0, 0, False, GLITCH_HOLD)


@pytest.mark.parametrize("code", ["python", pytest.param("c", marks=pytest.mark.skipif(
    not _c_available(), reason="the C controller is not available"))])
def test_an_object_swap_mid_grip_is_accepted_not_held(code):
    """nominal → hard while holding 10 N: the reading steps to about 50 N in one tick.
    The evaluator's set_object rearms the check; a bare plant swap does not (5 held)."""
    glitches = {}
    for how in ("evaluator", "plant"):
        with Plant.make(object="nominal") as plant, InStepEvaluator(
                plant=plant, control_code=code, cycle=HOLD) as evaluator:
            evaluator.run_cycle(GOOD)
            hard = object_params("hard")
            (evaluator.set_object if how == "evaluator" else plant.swap_object)(hard)
            result = evaluator.run_cycle(GOOD)
            assert not result.failed and result.peak_force > 30.0
            glitches[how] = result.glitches
    assert glitches == {"evaluator": 0, "plant": GLITCH_HOLD}
