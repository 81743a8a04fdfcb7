"""The paper's plant is eq. (4)–(6) exactly, and runs grip cycles behind the tuner interface."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from pso_mujoco.control import ControllerConfig, Impedance, inner_loop_gains
from pso_mujoco.control.types import ImpedanceParams
from pso_mujoco.evaluate.paper import (
    PAPER_CYCLE,
    PAPER_GEAR,
    PaperEvaluator,
    paper_controller_config,
    reversal_peak_force,
)
from pso_mujoco.model.paper_plant import (
    K1_CHANGED,
    K1_NOMINAL,
    PAPER_SUPPLY_VOLTAGE,
    PaperPlant,
    PaperPlantConfig,
    denominator,
    force_transfer_function,
    paper_equivalent_motor,
    position_transfer_function,
)
from pso_mujoco.model.params import TABLE_I
from pso_mujoco.tune.pso import PSOConfig
from pso_mujoco.tune.tuner import OnlineTuner, TunerConfig

# Eq. (6) as printed in the paper (Sec. V): F/V = 100 / (6e-7 s³ + 0.00604 s² + 0.5 s).
PAPER_EQ6 = signal.TransferFunction([100.0], [6e-7, 0.00604, 0.5, 0.0])
STEPS = [1e-3, 5e-4]  # s: the control period, and the default (the MuJoCo physics step)


def test_denominator_is_the_papers_eq_4():
    assert denominator() == pytest.approx([6e-7, 0.00604, 0.5, 0.0], rel=1e-12)
    # Dimensionally right B·R + Km·Kb, as the physical motor has.
    physical = denominator(paper_denominator=False)
    assert physical[2] == pytest.approx(0.41, rel=1e-12)
    assert physical[2] == pytest.approx(TABLE_I.speed_damping, rel=1e-12)
    assert physical[:2] == pytest.approx(denominator()[:2], rel=1e-12)


def _same_tf(a: signal.TransferFunction, b: signal.TransferFunction) -> bool:
    """Equal as transfer functions (scipy stores them normalised to a monic denominator)."""
    return (np.allclose(a.num, b.num, rtol=1e-12, atol=0)
            and np.allclose(a.den, b.den, rtol=1e-12, atol=0))


def test_transfer_functions_are_eq_4_and_eq_6():
    eq4 = signal.TransferFunction([0.1], [6e-7, 0.00604, 0.5, 0.0])
    assert _same_tf(position_transfer_function(), eq4)
    assert _same_tf(force_transfer_function(), PAPER_EQ6)
    eq5_changed = signal.TransferFunction([0.1 * 200.0], [6e-7, 0.00604, 0.5, 0.0])
    assert _same_tf(force_transfer_function(stiffness=K1_CHANGED), eq5_changed)
    assert not _same_tf(force_transfer_function(paper_denominator=False), PAPER_EQ6)
    assert (K1_NOMINAL, K1_CHANGED) == (1000.0, 200.0)  # Sec. V: 1000 → 200


def test_paper_denominator_is_the_exact_model_of_kb_over_km():
    equivalent = paper_equivalent_motor(TABLE_I)
    assert equivalent.speed_damping == pytest.approx(denominator()[2], rel=1e-12)
    assert equivalent.back_emf_constant == pytest.approx(1.0)


@pytest.mark.parametrize("paper_denominator", [True, False])
@pytest.mark.parametrize("timestep", STEPS)
def test_step_response_matches_scipy_exactly(timestep, paper_denominator):
    """A held voltage is what ZOH assumes: the samples equal the continuous step response."""
    plant = PaperPlant.make(timestep=timestep, paper_denominator=paper_denominator)
    plant.reset(theta=0.0)
    voltage = 2.5
    plant.voltage = voltage
    n = int(round(0.2 / timestep))
    force = np.empty(n)
    for i in range(n):
        plant.step()
        force[i] = plant.contact_force
    t = np.arange(n + 1) * timestep
    _, expected = signal.step(force_transfer_function(paper_denominator=paper_denominator), T=t)
    expected = voltage * expected[1:]
    assert np.max(np.abs(force - expected)) <= 1e-9 * np.max(np.abs(expected))
    assert plant.time == pytest.approx(0.2, abs=1e-12)


@pytest.mark.parametrize("timestep", STEPS)
def test_staircase_input_matches_lsim_with_zero_order_hold(timestep):
    """Any piecewise-constant voltage, both signs: the ZOH simulation is exact at the samples."""
    rng = np.random.default_rng(5)
    n = 400
    voltage = rng.uniform(-3.0, 3.0, n)
    plant = PaperPlant.make(timestep=timestep)
    plant.reset(theta=0.0)
    theta = np.empty(n)
    for i in range(n):
        plant.voltage = voltage[i]
        plant.step()
        theta[i] = plant.theta
    t = np.arange(n + 1) * timestep
    _, expected, _ = signal.lsim(position_transfer_function(), np.r_[voltage, 0.0], t,
                                 interp=False)
    assert np.max(np.abs(theta - expected[1:])) <= 1e-9 * np.max(np.abs(expected))


def _response(a, b, c, d, points) -> np.ndarray:
    """C (z I − A)⁻¹ B + D at each complex ``z`` (s = jω, or z = e^{jωh} for discrete)."""
    a, b, c, d = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (a, b, c, d))
    eye = np.eye(a.shape[0])
    return np.array([(c @ np.linalg.solve(z * eye - a, b) + d)[0, 0] for z in points])


def test_frequency_response_is_eq_6():
    ss = PaperPlant().force_state_space()
    w = np.logspace(-1, 5, 61)  # rad/s, across the 83 rad/s and 1e4 rad/s poles
    ours = _response(ss.A, ss.B, ss.C, ss.D, 1j * w)
    paper = 100.0 / np.polyval([6e-7, 0.00604, 0.5, 0.0], 1j * w)  # eq. (6) at s = jω
    assert np.max(np.abs(ours / paper - 1.0)) < 1e-9


@pytest.mark.parametrize("timestep", STEPS)
def test_discrete_frequency_response_is_the_zoh_equivalent_of_eq_6(timestep):
    plant = PaperPlant.make(timestep=timestep)
    w = np.linspace(0.01, 0.99, 50) * math.pi / timestep  # rad/s, below Nyquist
    # scipy's own realisation of eq. (6) (tf2ss), discretised by scipy: not our matrices.
    a, b, c, d, _ = signal.cont2discrete(signal.tf2ss([100.0], [6e-7, 0.00604, 0.5, 0.0]),
                                         timestep, method="zoh")
    ss = plant.force_state_space(discrete=True)
    assert ss.dt == timestep
    z = np.exp(1j * w * timestep)
    ours = _response(ss.A, ss.B, ss.C, ss.D, z)
    paper = _response(a, b, c, d, z)
    assert np.max(np.abs(ours / paper - 1.0)) < 1e-6


def test_stiffness_change_mid_run_rescales_force_and_leaves_the_rotor_alone():
    """F = K1·θ has no reaction on the motor: the same voltages give the same θ."""
    changed, reference = PaperPlant(), PaperPlant()
    for plant in (changed, reference):
        plant.reset(theta=0.0)
    voltages = 1.0 + 0.5 * np.sin(np.arange(600) * 0.02)
    for i, v in enumerate(voltages):
        if i == 300:
            changed.set_stiffness(K1_CHANGED)
            assert changed.stiffness == K1_CHANGED
        for plant in (changed, reference):
            plant.voltage = v
            plant.step()
        assert changed.theta == reference.theta
        k1 = K1_NOMINAL if i < 300 else K1_CHANGED
        assert changed.contact_force == pytest.approx(k1 * changed.theta, rel=1e-12)
    assert changed.contact_force == pytest.approx(reference.contact_force * 0.2, rel=1e-12)
    with pytest.raises(ValueError, match="stiffness.*-1"):
        changed.set_stiffness(-1.0)


def test_the_object_pushes_but_does_not_pull():
    plant = PaperPlant()
    plant.reset(theta=0.0)
    plant.voltage = -1.0
    plant.step(200)
    assert plant.theta < 0.0
    assert plant.contact_force == 0.0
    plant.reset()
    assert plant.rotor_angle == 0.0, "reset puts the encoder at the open position"
    assert plant.theta == -plant.config.contact_angle < 0


@pytest.mark.parametrize(("form", "params"), [
    ("indirect", ImpedanceParams(m=0.01, b=17.0, k=0.05)),  # kg, N·s/m, N/m at gear 1
    # V·s²/N, V·s/N, V/N: a linear setting below the paper's box, whose m ≥ 0.01 makes
    # m·ë saturate the drive (docs/reports/reproduction.md).
    ("direct", ImpedanceParams(m=1e-6, b=1e-3, k=0.1)),
])
def test_evaluator_runs_a_grip_cycle_with_finite_metrics(form, params):
    plant = PaperPlant()
    evaluator = PaperEvaluator(plant=plant, controller=paper_controller_config(),
                               law=Impedance(form=form))
    result = evaluator.run_cycle(params)
    assert result.failed == ""
    assert result.reached_band
    assert math.isfinite(result.cost) and 0 < result.cost < 1.0
    assert result.peak_force >= PAPER_CYCLE.force_command - 2.0
    assert result.duration >= PAPER_CYCLE.hold_time
    assert evaluator.time == plant.time == pytest.approx(result.duration)
    # The force ends at the command: both forms leave no steady-state error on an integrator.
    assert plant.contact_force == pytest.approx(PAPER_CYCLE.force_command, abs=0.05)


def test_the_controller_reads_the_state_one_plant_step_before_the_tick():
    plant = PaperPlant()
    evaluator = PaperEvaluator(plant=plant)
    trace = evaluator.record(5000)
    evaluator.run_cycle(ImpedanceParams(m=0.01, b=17.0, k=0.05))
    t, force, angle, voltage = (trace.column(name) for name in ("t", "force", "angle",
                                                                  "voltage"))
    # Replay the recorded voltages on a fresh plant and read it a step before each tick.
    replay = PaperPlant()
    ratio = evaluator.ratio
    for i in range(1, trace.size):
        replay.voltage = voltage[i - 1]
        replay.step(ratio - 1)
        assert replay.time == pytest.approx(t[i] - plant.timestep)
        assert force[i] == replay.contact_force
        assert angle[i] == replay.rotor_angle
        replay.step(1)
    assert np.max(force) > 8.0, "the replay covers contact"


def test_the_tuner_runs_on_the_paper_plant():
    rng = np.random.default_rng(0)
    evaluator = PaperEvaluator(plant=PaperPlant())
    config = TunerConfig(pso=PSOConfig(particles=4, iterations=2, log_space=True))
    reports = OnlineTuner(evaluator=evaluator, rng=rng, config=config).run(2)
    assert all(math.isfinite(r.best_cost) for r in reports)
    assert reports[1].best_cost <= reports[0].best_cost
    assert evaluator.cycles_run == 4 + 1 + 4  # two swarms and one re-run of the best


def test_supply_voltage_is_the_largest_whole_volt_that_brakes_inside_the_band():
    far_edge = PAPER_CYCLE.force_command - ControllerConfig().error_lower  # 12 N
    assert reversal_peak_force(voltage=PAPER_SUPPLY_VOLTAGE) < far_edge
    assert reversal_peak_force(voltage=PAPER_SUPPLY_VOLTAGE + 1.0) > far_edge
    assert reversal_peak_force(voltage=24.0) > far_edge + 10.0
    assert paper_controller_config().supply_voltage == PAPER_SUPPLY_VOLTAGE


def test_paper_denominator_option_changes_the_plant_and_its_servo():
    speeds = {}
    for flag in (True, False):
        plant = PaperPlant.make(paper_denominator=flag)
        plant.voltage = 2.0
        plant.step(4000)  # 2 s: many 12 ms mechanical time constants
        speeds[flag] = plant.rotor_speed
    assert speeds[False] == pytest.approx(TABLE_I.no_load_speed(2.0), rel=1e-9)
    assert speeds[True] == pytest.approx(2.0 * 0.1 / 0.5, rel=1e-9)
    paper = paper_controller_config(paper_denominator=True)
    physical = paper_controller_config(paper_denominator=False)
    assert (physical.kp, physical.kd) == pytest.approx(inner_loop_gains(motor=TABLE_I))
    # Kp = (J R + B L)·ω²/Km does not depend on the constant term; Kd does.
    assert paper.kd != pytest.approx(physical.kd)
    assert PAPER_GEAR == 1.0  # the angle is the position on this plant
    assert PaperEvaluator(plant=PaperPlant()).controller.gear == PAPER_GEAR


def test_arguments_are_validated_with_names():
    with pytest.raises(ValueError, match="PaperPlantConfig.stiffness.*0"):
        PaperPlantConfig(stiffness=0.0)
    with pytest.raises(ValueError, match="did you mean 'direct'"):
        Impedance(form="drect")
    with pytest.raises(ValueError, match="control_period.*whole number"):
        PaperEvaluator(plant=PaperPlant.make(timestep=3e-4))
    with pytest.raises(TypeError, match="PaperPlant"):
        PaperEvaluator(plant=object())
