"""Fault injection, safe recovery, and the robustness suite (faults × objects)."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import mujoco
import numpy as np
import pytest

from pso_mujoco.control import (
    ControllerConfig,
    HybridForceController,
    ScalarHybridForceController,
)
from pso_mujoco.control.cycle import GripCycle, GripCycleRunner, ScalarGripCycleRunner
from pso_mujoco.control.types import STOP_REASONS, CycleResult, ImpedanceParams
from pso_mujoco.evaluate.faults import Fault, FaultInjector, check_faults
from pso_mujoco.evaluate.online import InStepControl, InStepEvaluator
from pso_mujoco.model.params import (
    DEFAULT_DRIVE,
    ENCODER_COUNTS_PER_REV,
    JAW_END_MARGIN,
    LOAD_CELL_RATING_N,
    OBJECTS,
    TABLE_I,
)
from pso_mujoco.model.plant import Plant
from pso_mujoco.tune.pso import PSOConfig
from pso_mujoco.tune.tuner import OnlineTuner, TunerConfig

PERIOD = ControllerConfig().control_period  # s
DEFAULT_SPEED = DEFAULT_DRIVE.jaw_speed(TABLE_I)  # m/s, no-load jaw speed at full voltage
GOOD = ImpedanceParams(m=0.01, b=14.0, k=2.5)  # near the nominal optimum (README)
#: m the jaw may coast once the drive is cut at full speed: 46.6 mm/s over a few L/R = 15 ms
#: of decaying current, plus one 10 ms supervisor chunk (0.5 mm): 2 mm bounds both.
COAST = 0.002


# --- the text form and validation ----------------------------------------------------------
@pytest.mark.parametrize("text", [
    "spike:load_cell:at=2,duration=0.001,size=30",
    "noise:load_cell:cycle=3,at=0.5,duration=0.2,size=1.5",
    "dropout:load_cell:at=1,duration=0.05,mode=zero",
    "drift:load_cell:at=0,duration=inf,size=-0.5",
    "missed:encoder:at=1,size=40",
    "sag:supply:at=0.5,duration=2,size=6",
    "stiffness:object:at=1,size=5000",
    "remove:object:at=3",
])
def test_fault_text_form_round_trips(text):
    fault = Fault.parse(text)
    assert fault.spec == text
    assert Fault.parse(fault.spec) == fault


def test_fault_defaults():
    spike = Fault.parse("spike:load_cell:size=5")
    assert (spike.target, spike.at, spike.duration, spike.cycle) == ("load_cell", 0.0, None, None)
    assert Fault(kind="dropout", at=1.0).mode == "stale"
    assert Fault(kind="remove").target == "object"


@pytest.mark.parametrize(("text", "message"), [
    ("spike", "expected KIND:TARGET[:key=value,...], e.g. spike:load_cell:at=2.0"),
    ("spiek:load_cell:size=3", "unknown fault kind 'spiek': expected one of"),
    ("spiek:load_cell:size=3", "did you mean 'spike'?"),
    ("spike:encoder:size=3", "a spike fault acts on the load_cell, not on the encoder"),
    ("spike:loadcell:size=3", "unknown fault target 'loadcell'"),
    ("spike:load_cell:sise=3", "unknown fault parameter 'sise'"),
    ("spike:load_cell:size=3,size=4", "size is given twice"),
    ("spike:load_cell:size=big", "size must be a number, got 'big'"),
    ("spike:load_cell:size", "expected key=value, got 'size'"),
    ("spike:load_cell:at=-1,size=3", "Fault.at must be a finite number >= 0 (s), got -1.0"),
    ("spike:load_cell:at=nan,size=3", "Fault.at must be a finite number >= 0 (s), got nan"),
    ("spike:load_cell:duration=0,size=3", "Fault.duration must be a number > 0 (s), got 0.0"),
    ("spike:load_cell:duration=-2,size=3", "Fault.duration must be a number > 0 (s)"),
    ("spike:load_cell:at=1", "size of a spike fault must be a finite number (N), got nan"),
    ("spike:load_cell:size=0", "size of a spike fault must be nonzero (N), got 0.0"),
    ("noise:load_cell:size=-1", "size of a noise fault must be > 0 (N rms), got -1.0"),
    ("sag:supply:size=-3", "size of a sag fault must be > 0 (V), got -3.0"),
    ("stiffness:object:size=inf", "must be a finite number (N/m), got inf"),
    ("missed:encoder:size=2.5", "a whole number of counts, got 2.5"),
    ("remove:object:size=2", "a remove fault takes no size, got 2.0"),
    ("dropout:load_cell:mode=empty", "unknown dropout mode 'empty'"),
    ("spike:load_cell:size=3,mode=zero", "only a dropout takes a mode"),
    ("spike:load_cell:size=3,cycle=-1", "Fault.cycle must be a cycle index, an int >= 0"),
    ("spike:load_cell:size=3,cycle=1.5", "cycle must be an integer, got '1.5'"),
])
def test_bad_fault_is_reported(text, message):
    with pytest.raises(ValueError, match="fault '") as error:
        Fault.parse(text)
    assert message in str(error.value)


def test_faults_that_cannot_act_are_reported():
    with pytest.raises(ValueError, match="a stiffness change needs a spring object"):
        check_faults([Fault.parse("stiffness:object:size=900")], object=OBJECTS["sponge"],
                     supply_voltage=24.0)
    with pytest.raises(ValueError, match="a sag of 30 V must be below the 24 V supply"):
        check_faults([Fault.parse("sag:supply:size=30")], object=OBJECTS["soft"],
                     supply_voltage=24.0)
    with pytest.raises(TypeError, match="rng must be a numpy.random.Generator"):
        FaultInjector(faults=[Fault.parse("noise:load_cell:size=1")])
    with pytest.raises(TypeError, match="faults must be Fault objects"):
        FaultInjector(faults=["spike:load_cell:size=1"])


# --- what the controller reads: a probe runner at a fixed voltage ------------------------
class _Probe:
    """A runner that drives a fixed voltage schedule and records what it reads."""

    def __init__(self, voltage) -> None:
        self.controller = ScalarHybridForceController(gear=DEFAULT_DRIVE.gear)
        self.command = 0.0
        self.phase = 0  # Phase.OPENING: a probe has no cycle
        self.voltage = voltage  # tick index -> V
        self.readings: list[tuple[float, float]] = []

    def tick(self, force: float, angle: float) -> float:
        self.readings.append((force, angle))
        return self.voltage(len(self.readings) - 1)


@dataclass
class Probe:
    force: np.ndarray  # N, as read, per tick
    angle: np.ndarray  # rad
    t: np.ndarray  # s
    applied: np.ndarray  # V, written to the motor
    injector: FaultInjector | None


def _probe(faults=(), *, seconds=0.6, object="nominal", seed=0,
           voltage=lambda tick: 24.0) -> Probe:
    runner = _Probe(voltage)
    injector = (FaultInjector(faults=[Fault.parse(f) for f in faults],
                              rng=np.random.default_rng(seed)) if faults else None)
    ticks = int(round(seconds / PERIOD))
    with Plant.make(object=object) as plant:
        with InStepControl(plant, runner=runner, faults=injector) as control:
            trace = control.record(ticks + 2)
            plant.step(int(round(seconds / plant.timestep)))
    force, angle = np.array(runner.readings).T
    return Probe(force=force, angle=angle, t=trace.column("t"), applied=trace.column("voltage"),
                 injector=injector)


@functools.cache
def _clean() -> Probe:
    return _probe()


def _window(probe: Probe, start: float, end: float) -> np.ndarray:
    return (probe.t >= start - 1e-9) & (probe.t < end - 1e-9)


def test_without_faults_the_plain_handler_runs():
    with Plant.make(object="hard") as plant:
        for faults in (None, FaultInjector(faults=())):
            control = InStepControl(plant, runner=_Probe(lambda _: 0.0), faults=faults)
            assert control._handler == control._control
            assert control.faults is None
        faulty = InStepControl(plant, runner=_Probe(lambda _: 0.0),
                               faults=FaultInjector(faults=[Fault.parse("spike:load_cell:size=1")]))
        assert faulty._handler == faulty._control_with_faults


def test_spike_is_one_sample_of_its_size():
    clean, probe = _clean(), _probe(["spike:load_cell:at=0.4,size=30"])
    difference = probe.force - clean.force
    assert np.count_nonzero(difference) == 1
    assert difference[np.flatnonzero(difference)[0]] == pytest.approx(30.0)
    assert probe.t[np.flatnonzero(difference)[0]] == pytest.approx(0.4, abs=1e-9)
    np.testing.assert_array_equal(probe.angle, clean.angle)


@pytest.mark.parametrize("mode", ["stale", "zero", "nan"])
def test_dropout_holds_zeroes_or_breaks_the_reading(mode):
    clean = _clean()
    probe = _probe([f"dropout:load_cell:at=0.4,duration=0.05,mode={mode}"])
    inside = _window(probe, 0.4, 0.45)
    assert np.count_nonzero(inside) == 50
    expected = {"stale": clean.force[np.flatnonzero(inside)[0] - 1], "zero": 0.0,
                "nan": math.nan}[mode]
    np.testing.assert_array_equal(probe.force[inside], expected)
    np.testing.assert_array_equal(probe.force[~inside], clean.force[~inside])
    assert clean.force[inside].max() > 1.0, "the jaw is in contact: the reading had something"


def test_drift_ramps_at_its_rate_and_is_gone_after():
    clean = _clean()
    probe = _probe(["drift:load_cell:at=0.2,duration=0.3,size=4"])
    inside = _window(probe, 0.2, 0.5)
    np.testing.assert_allclose((probe.force - clean.force)[inside],
                               4.0 * (probe.t[inside] - 0.2), atol=1e-9)
    np.testing.assert_array_equal(probe.force[~inside], clean.force[~inside])


def test_missed_counts_offset_the_encoder_for_the_window():
    clean = _clean()
    probe = _probe(["missed:encoder:at=0.1,duration=0.2,size=25"])
    inside = _window(probe, 0.1, 0.3)
    count = 2.0 * math.pi / ENCODER_COUNTS_PER_REV
    np.testing.assert_allclose((clean.angle - probe.angle)[inside], 25 * count, atol=1e-12)
    np.testing.assert_array_equal(probe.angle[~inside], clean.angle[~inside])


def test_noise_burst_draws_from_the_generator():
    clean = _clean()
    first, again = (_probe(["noise:load_cell:at=0.1,duration=0.4,size=2"], seed=5)
                    for _ in range(2))
    other = _probe(["noise:load_cell:at=0.1,duration=0.4,size=2"], seed=6)
    inside = _window(first, 0.1, 0.5)
    noise = (first.force - clean.force)[inside]
    n = len(noise)
    assert n == 400
    # 400 draws: the sample std lies within 4 of its standard errors (1/sqrt(2n) = 3.5 %).
    assert abs(np.std(noise) / 2.0 - 1.0) < 4.0 / math.sqrt(2 * n)
    assert abs(np.mean(noise)) < 4.0 * 2.0 / math.sqrt(n)
    np.testing.assert_array_equal(first.force[~inside], clean.force[~inside])
    np.testing.assert_array_equal(first.force, again.force)
    assert not np.array_equal(first.force[inside], other.force[inside])


def test_supply_sag_clamps_the_applied_voltage():
    probe = _probe(["sag:supply:at=0.1,duration=0.2,size=9"],
                   voltage=lambda tick: 24.0 if tick % 2 else -24.0)
    inside = _window(probe, 0.1, 0.3)
    np.testing.assert_array_equal(np.abs(probe.applied[inside]), 15.0)
    np.testing.assert_array_equal(np.abs(probe.applied[~inside]), 24.0)


def test_stiffness_change_acts_in_its_window_and_is_restored():
    fault = Fault.parse("stiffness:object:at=0.3,duration=0.2,size=3000")
    injector = FaultInjector(faults=[fault])
    seen = []
    with Plant.make(object="nominal") as plant:
        with InStepControl(plant, runner=_Probe(lambda _: 0.0), faults=injector):
            for _ in range(7):
                plant.step(200)  # 0.1 s
                seen.append(plant.stiffness)
    # The tick at time t runs inside the step that starts at t: after stepping to 0.3 s the
    # change has not happened yet; after 0.4 and 0.5 s it has; the 0.5 s tick restores it.
    assert seen == [1000.0, 1000.0, 1000.0, 3000.0, 3000.0, 1000.0, 1000.0]
    event = injector.events[0]
    assert event.start == pytest.approx(0.3, abs=1e-9)
    assert event.end == pytest.approx(0.5, abs=1e-9)
    assert "1000 -> 3000 N/m" in event.detail


def test_removed_object_lets_the_jaw_close_on_nothing_and_returns_when_clear():
    def voltage(tick: int) -> float:
        return 24.0 if tick < 900 else -24.0  # close for 0.9 s, then open

    clean = _probe(seconds=2.0, voltage=voltage)
    probe = _probe(["remove:object:at=0,duration=0.5"], seconds=2.0, voltage=voltage)
    assert clean.force.max() > 20.0
    assert probe.force[: 900].max() == 0.0, "nothing to squeeze"
    event = probe.injector.events[0]
    assert event.end > 0.9, "the restore waited for the jaw to clear the object"
    assert "jaw clear" in event.detail
    assert probe.injector.max_travel > 0.035, "the jaw went past where the object was"


@pytest.mark.parametrize("object", ["sponge", "nominal"])
def test_set_object_present_disables_and_restores_contact(object):
    with Plant.make(object=object) as plant:
        contact = plant.contact_travel
        assert contact == pytest.approx(0.010, abs=1e-6)
        plant.set_object_present(False)
        assert not plant.object_present
        plant.data.qpos[plant._qpos_jaw] = contact + 0.005
        mujoco.mj_forward(plant.model, plant.data)
        assert plant.contact_force == 0.0
        plant.set_object_present(True)
        mujoco.mj_forward(plant.model, plant.data)
        assert plant.contact_force > 0.0


# --- the runners' travel guards and retreat, vectorised and scalar ------------------------
@pytest.mark.parametrize(("force_at", "reason"), [
    (lambda travel: 0.0, "no contact"),  # nothing to squeeze: past the search travel
    (lambda travel: 0.2, "travel end"),  # a reading under the command, and no end: the stop
])
def test_guards_stop_both_runners_alike_and_retreat_opens(force_at, reason):
    cycle = GripCycle(max_travel=0.095, search_travel=0.070 if reason == "no contact" else 0.099,
                      open_timeout=0.05)
    gear = DEFAULT_DRIVE.gear
    vector = GripCycleRunner(cycle=cycle, controller=HybridForceController(gear=gear))
    scalar = ScalarGripCycleRunner(cycle=cycle, controller=ScalarHybridForceController(gear=gear))
    for runner in (vector, scalar):
        runner.controller.set_params((0.01, 14.0, 2.5))
        runner.controller.reset(0.0)
        runner.start()
    travel, stopped_at = 0.0, None
    for _ in range(4000):  # the jaw closes at 46.6 mm/s whatever the runners ask
        force = force_at(travel)
        out_vector = vector.tick(force, gear * travel)[0]
        out_scalar = scalar.tick(force, gear * travel)
        assert out_scalar == pytest.approx(out_vector, abs=1e-12)
        assert scalar.phase == vector.phase[0] and scalar.stop == vector.stop[0]
        if scalar.done:
            stopped_at = travel
            break
        travel += DEFAULT_SPEED * PERIOD
    limit = cycle.search_travel if reason == "no contact" else cycle.max_travel
    assert limit < stopped_at <= limit + DEFAULT_SPEED * PERIOD
    assert STOP_REASONS[int(vector.metrics().stop[0])] == reason == STOP_REASONS[scalar.stop]
    assert not scalar.controller.force_mode and not vector.controller.force_mode[0]
    # The retreat opens to open_position and ends there, in position mode.
    for runner in (vector, scalar):
        runner.retreat()
    for _ in range(100):
        vector.tick(0.0, gear * cycle.open_position)
        scalar.tick(0.0, gear * cycle.open_position)
    assert scalar.done and vector.done[0]
    assert not scalar.controller.force_mode and scalar.command == 0.0


# --- safe recovery -----------------------------------------------------------------------
def _evaluator_run(object: str, faults=(), *, cycles: int = 1, params=GOOD, **options):
    injector = FaultInjector(faults=[Fault.parse(f) for f in faults]) if faults else None
    with Plant.make(object=object) as plant:
        with InStepEvaluator(plant=plant, faults=injector, **options) as evaluator:
            results = [evaluator.run_cycle(params) for _ in range(cycles)]
            state = {"jaw": plant.jaw_position, "voltage": plant.voltage,
                     "finite": plant.state_finite, "range": plant.jaw_range,
                     "cycle": evaluator.cycle}
        return results, evaluator.recoveries, injector, state


def test_no_object_stops_the_drive_before_the_end_stop_and_reopens():
    results, recoveries, injector, state = _evaluator_run("nominal", ["remove:object:at=0"])
    result = results[0]
    assert (result.failed, result.stopped, result.cost) == ("no contact", "no contact", math.inf)
    assert result.peak_force == 0.0
    search = state["cycle"].search_travel
    assert search == pytest.approx(0.010 + OBJECTS["nominal"].max_compression, abs=1e-6)
    assert search < injector.max_travel < search + COAST
    assert injector.max_travel < state["range"][1] - JAW_END_MARGIN
    assert [r.action for r in recoveries] == ["opened"]
    assert state["jaw"] == pytest.approx(GripCycle().open_position, abs=5e-4)
    assert state["voltage"] == 0.0, "open, with the drive cut"
    assert result.recovery == "opened"


def test_travel_end_guard_stops_short_of_the_end_stop():
    # A search travel beyond the end-stop guard: only the end-stop guard can stop the jaw.
    cycle = GripCycle(search_travel=0.099)
    results, recoveries, injector, state = _evaluator_run("soft", ["remove:object:at=0"],
                                                          cycle=cycle)
    end = state["range"][1] - JAW_END_MARGIN
    assert results[0].failed == "travel end" and results[0].stopped == "travel end"
    assert end < injector.max_travel < end + COAST
    assert recoveries[0].action == "opened"


def test_supervisor_catches_the_travel_end_without_guards():
    results, recoveries, injector, state = _evaluator_run("soft", ["remove:object:at=0"],
                                                          guard=False)
    assert results[0].failed == "travel end" and results[0].stopped == ""
    assert injector.max_travel < state["range"][1] - JAW_END_MARGIN + COAST
    assert state["jaw"] == pytest.approx(GripCycle().open_position, abs=5e-4)


@pytest.mark.parametrize(("corruption", "reason", "action"), [
    ("nan_current", "non-finite state", "reset"),  # seen by the supervisor: reset
    ("huge_speed", "MuJoCo warning", "opened"),  # MuJoCo resets the data itself (bad qvel)
])
def test_diverging_state_scores_zero_is_recovered_and_the_next_cycle_is_normal(
        corruption, reason, action):
    with Plant.make(object="nominal") as plant, InStepEvaluator(plant=plant) as evaluator:
        evaluator.run_cycle(GOOD)  # the first cycle starts from the open stop, not the open
        normal = evaluator.run_cycle(GOOD)  # position: a normal cycle follows a cycle
        chunks = [0]

        def corrupt() -> None:
            chunks[0] += 1
            if chunks[0] == 50:  # 0.5 s into the cycle
                if corruption == "nan_current":
                    plant.data.act[:] = math.nan
                else:
                    plant.data.qvel[:] = 1e12  # beyond MuJoCo's 1e10 limit

        broken = evaluator.run_cycle(GOOD, observe=corrupt)
        assert (broken.failed, broken.cost) == (reason, math.inf)
        assert plant.state_finite
        assert broken.start_time + broken.duration <= plant.time, "the clock kept running"
        again = evaluator.run_cycle(GOOD)
    assert not again.failed
    assert again.cost == pytest.approx(normal.cost, rel=0.05)
    assert [(r.reason, r.action) for r in evaluator.recoveries] == [(reason, action)]


def test_mujoco_error_scores_zero_and_resets(monkeypatch):
    with Plant.make(object="hard") as plant, InStepEvaluator(plant=plant) as evaluator:
        real_step, calls = plant.step, [0]

        def failing_step(n: int = 1) -> None:
            calls[0] += 1
            if calls[0] == 30:
                plant.data.qvel[:] = math.nan  # what a failed step leaves behind
                raise mujoco.FatalError("mj_stackAlloc: out of memory (simulated)")
            real_step(n)

        monkeypatch.setattr(plant, "step", failing_step)
        result = evaluator.run_cycle(GOOD)
        monkeypatch.setattr(plant, "step", real_step)
        after = evaluator.run_cycle(GOOD)
    assert result.failed.startswith("MuJoCo error: mj_stackAlloc")
    assert evaluator.recoveries[0].action == "reset"
    assert not after.failed


def test_nan_reading_cuts_the_drive_and_the_recovery_waits_it_out():
    results, recoveries, injector, state = _evaluator_run(
        "hard", ["dropout:load_cell:at=0.5,duration=0.2,mode=nan"], cycles=2)
    assert results[0].failed == "non-finite reading"
    assert results[0].start_time + results[0].duration == pytest.approx(0.5, abs=0.011)
    recovery = recoveries[0]
    assert recovery.action == "opened"
    assert recovery.time + recovery.duration >= 0.7, "it re-armed once the reading was back"
    assert not results[1].failed, "learning goes on"
    assert injector.peak_force <= LOAD_CELL_RATING_N


def test_reading_broken_for_good_leaves_the_drive_cut():
    results, recoveries, _, state = _evaluator_run(
        "hard", ["dropout:load_cell:at=0.5,mode=nan"], cycles=2)
    assert [r.failed for r in results] == ["non-finite reading"] * 2
    assert [r.action for r in recoveries] == ["drive cut"] * 2
    assert recoveries[0].duration >= GripCycle().open_timeout, "it kept trying"
    assert state["voltage"] == 0.0 and state["finite"]


def test_force_limit_trip_recovers_to_the_open_jaw():
    results, recoveries, _, state = _evaluator_run(
        "hard", controller=ControllerConfig(force_limit=10.5),
        params=ImpedanceParams(m=0.01, b=2.0, k=0.01))
    assert results[0].failed == "force limit"
    assert recoveries[0].action == "opened"
    assert state["jaw"] == pytest.approx(GripCycle().open_position, abs=5e-4)
    assert state["voltage"] == 0.0


class _Corrupting(InStepEvaluator):
    """Makes every third cycle's state non-finite (NaN current) half-way through."""

    def run_cycle(self, params, *, observe=None):
        if self.cycles_run % 3 != 1:
            return super().run_cycle(params, observe=observe)
        steps = [0]

        def corrupt() -> None:
            steps[0] += 1
            if steps[0] == 40:
                self.plant.data.act[:] = math.nan

        return super().run_cycle(params, observe=corrupt)


def test_tuner_survives_diverging_particles():
    with Plant.make(object="hard") as plant, _Corrupting(plant=plant) as evaluator:
        tuner = OnlineTuner(evaluator=evaluator, rng=np.random.default_rng(0),
                            config=TunerConfig(pso=PSOConfig(particles=4, iterations=2,
                                                             log_space=True)))
        reports = tuner.run(2)
    assert sum(r.failures for r in reports) == 3  # cycles 1, 4 and 7 of 9
    assert len(evaluator.recoveries) == 3
    assert math.isfinite(reports[-1].best_cost) and tuner.best is not None


# --- the robustness suite: faults × objects -------------------------------------------------
PARTICLES, ITERATIONS = 4, 2
OBJECT_NAMES = ("nominal", "hard", "soft")
#: s after the start of cycle 2 at which its hold is 0.2 s old. The holds start 0.64, 0.35
#: and 2.04 s into that cycle (measured: opening from the previous hold, then the closing
#: at full voltage, the same for every particle), and last 1 s.
HOLD_AT = {"nominal": 0.85, "hard": 0.55, "soft": 2.25}
#: Each fault lands in cycle 2 (of 9: 4 particles, then the re-run best and 4 more). A
#: stiffness change keeps the squeeze, so the force jumps by the stiffness ratio: ×3 keeps
#: 3 × 10 N far below the load-cell rating.
FAULTS = {
    "noise": "noise:load_cell:cycle=2,at={at},duration=0.3,size=1",
    "spike": "spike:load_cell:cycle=2,at={at},size=30",
    "stale": "dropout:load_cell:cycle=2,at={at},duration=0.1,mode=stale",
    "zero": "dropout:load_cell:cycle=2,at={at},duration=0.1,mode=zero",
    "nan": "dropout:load_cell:cycle=2,at={at},duration=0.1,mode=nan",
    "drift": "drift:load_cell:cycle=2,at={at},duration=0.5,size=2",
    "missed": "missed:encoder:cycle=2,at={at},duration=0.5,size=100",
    "sag": "sag:supply:cycle=2,at=0,duration=2,size=8",
    "stiffness": "stiffness:object:cycle=2,at={at},duration=0.5,size={stiffer}",
    "remove": "remove:object:cycle=2,at=0,duration=3",
}
#: Destructive faults: what each must end in, in the cycle it hits.
DESTRUCTIVE = {"nan": "non-finite reading", "remove": "no contact"}
#: Two cycles with the same (m, b, k) on the running plant differ by up to 3 % when the
#: cycles before them differ (measured, 0.0615 vs 0.0630 N²s on nominal): 10 % covers it.
REPEATABILITY = 1.10


@dataclass
class Tuning:
    results: list[CycleResult]
    best_cost: float
    best: ImpedanceParams
    recheck: float  # cost of the tuned best in one more cycle, every fault window closed
    injector: FaultInjector
    recoveries: list
    end_travel: float


@functools.cache
def _tuning(object: str, fault: str | None) -> Tuning:
    specs = [] if fault is None else [FAULTS[fault].format(
        at=HOLD_AT[object], stiffer=3 * OBJECTS[object].stiffness)]
    injector = FaultInjector(faults=[Fault.parse(s) for s in specs],
                             rng=np.random.default_rng(7))
    results: list[CycleResult] = []
    with Plant.make(object=object) as plant, InStepEvaluator(plant=plant,
                                                             faults=injector) as evaluator:
        tuner = OnlineTuner(evaluator=evaluator, rng=np.random.default_rng(0),
                            config=TunerConfig(pso=PSOConfig(particles=PARTICLES,
                                                             iterations=ITERATIONS,
                                                             log_space=True)))
        for _ in range(ITERATIONS):
            report = tuner.step_iteration(on_cycle=results.append)
        recheck = evaluator.run_cycle(tuner.best).cost
        end = plant.jaw_range[1] - JAW_END_MARGIN
    return Tuning(results=results, best_cost=report.best_cost, best=tuner.best,
                  recheck=recheck, injector=injector, recoveries=evaluator.recoveries,
                  end_travel=end)


def _touched(run: Tuning) -> set[int]:
    """Cycles whose span [start, end) (with the recovery after them) overlaps a fault's
    window [start, end]."""
    recovered = {r.cycle: r.duration for r in run.recoveries}
    touched = set()
    for event in run.injector.events:
        for index, result in enumerate(run.results):
            end = result.start_time + result.duration + recovered.get(index, 0.0)
            if result.start_time <= event.end and event.start < end:
                touched.add(index)
    return touched


@pytest.mark.parametrize("fault", list(FAULTS))
@pytest.mark.parametrize("object", OBJECT_NAMES)
def test_robustness(object, fault):
    """Nothing crashes, the force stays under the rating, every fault is recorded, and
    the tuned result (as the tuner scored it, and re-measured once the faults are over)
    is as good as the fault-free run's best first-iteration particle among those the
    fault did not touch (×1.10, the cycles' repeatability): a fault costs at most the
    particles it hits. Where it hit neither the first iteration's best particle nor the
    second iteration, the swarm flew as without it: the tuned best is the fault-free one
    (within ×1.10). Destructive faults stop their cycle safely and learning goes on."""
    free, run = _tuning(object, None), _tuning(object, fault)
    assert len(run.results) == len(free.results) == 2 * PARTICLES + 1
    # The force limit: the true load cell and what the controller read.
    assert run.injector.peak_force <= LOAD_CELL_RATING_N
    assert max(r.peak_force for r in run.results) <= LOAD_CELL_RATING_N
    assert not any(r.tripped for r in run.results)
    # Every fault recorded: started and ended, in the summary record and the cycle's log.
    event = run.injector.events[0]
    assert event.start is not None and event.end is not None and event.cycle == 2
    lines = [line for r in run.results for line in r.faults]
    assert sum(event.fault.spec in line for line in lines) == 2, lines
    # Every failed cycle was followed by a safe recovery, and only those.
    assert [r.cycle for r in run.recoveries] == [i for i, r in enumerate(run.results)
                                                 if r.failed]
    assert run.injector.max_travel < run.end_travel + COAST
    touched = _touched(run)
    assert 2 in touched
    spared = [free.results[i].cost for i in range(PARTICLES) if i not in touched]
    bound = REPEATABILITY * min(spared)
    assert run.best_cost <= bound, (run.best_cost, bound, [r.cost for r in run.results])
    assert run.recheck <= bound, (run.recheck, bound)
    first = [[r.cost for r in tuning.results[:PARTICLES]] for tuning in (free, run)]
    if np.argmin(first[0]) == np.argmin(first[1]) and max(touched) < PARTICLES:
        assert free.best_cost / REPEATABILITY <= run.best_cost <= free.best_cost * REPEATABILITY
    if fault in DESTRUCTIVE:
        assert run.results[2].failed == DESTRUCTIVE[fault]
        assert run.recoveries and run.recoveries[0].cycle == 2
        assert not run.results[-1].failed, "learning went on after the fault"


def test_fault_free_runs_are_the_same_with_an_injector_and_without():
    """The reference of the suite: an empty injector changes nothing."""
    free = _tuning("hard", None)
    with Plant.make(object="hard") as plant, InStepEvaluator(plant=plant) as evaluator:
        tuner = OnlineTuner(evaluator=evaluator, rng=np.random.default_rng(0),
                            config=TunerConfig(pso=PSOConfig(particles=PARTICLES,
                                                             iterations=ITERATIONS,
                                                             log_space=True)))
        costs = [r.costs for r in tuner.run(ITERATIONS)]
    np.testing.assert_array_equal(np.concatenate(costs),
                                  [r.cost for r in free.results if r is not free.results[4]])

