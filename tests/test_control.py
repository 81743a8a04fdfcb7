"""Control laws alone: pure numpy, no MuJoCo."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pso_mujoco.control import (
    ControllerConfig,
    HybridForceController,
    Impedance,
    ScalarHybridForceController,
    admittance_step,
    bang_bang,
    inner_loop_gains,
)
from pso_mujoco.control.cycle import GripCycle, GripCycleRunner, ScalarGripCycleRunner
from pso_mujoco.control.sensors import ScalarSensors, SensorModel, Sensors
from pso_mujoco.model.params import DEFAULT_DRIVE, TABLE_I

V = 24.0
GEAR = DEFAULT_DRIVE.gear  # rad/m, the default screw


@pytest.mark.parametrize(
    ("error", "expected"),
    [
        (10.0, +V),  # far below the command: close at full voltage
        (2.0 + 1e-9, +V),  # just above E_U
        (2.0, 0.0),  # on E_U: inside the band (impedance)
        (0.0, 0.0),
        (-2.0, 0.0),  # on E_L: inside the band
        (-2.0 - 1e-9, -V),  # just below E_L
        (-50.0, -V),  # far above the command: open at full voltage
    ],
)
def test_bang_bang_thresholds_and_signs(error, expected):
    assert bang_bang(np.array([error]), lower=-2.0, upper=2.0, voltage=V)[0] == expected


@pytest.mark.parametrize("error", [3.0, -3.0, 1e6, -100.0])  # force under the 147 N limit
def test_hybrid_bang_bang_saturates_at_supply(error):
    """Outside the band the hybrid puts out exactly ±V, whatever the size of the error."""
    for controller in (HybridForceController(gear=GEAR, n=1),
                       ScalarHybridForceController(gear=GEAR)):
        controller.reset(0.0)
        out = controller.update(10.0, 10.0 - error, 0.0)
        assert float(np.asarray(out).ravel()[0]) == math.copysign(V, error)


def test_paper_order_upper_before_lower():
    """With an inverted band an error can satisfy both tests: the paper checks E_U first."""
    out = bang_bang(np.array([0.0]), lower=1.0, upper=-1.0, voltage=V)
    assert out[0] == +V


def test_admittance_step_is_stable_over_the_whole_search_box():
    """Backward Euler: the discrete admittance is stable for every (m, b, k) in [0.01, 1000]."""
    h = 1e-3
    grid = np.geomspace(0.01, 1000.0, 9)
    for m in grid:
        for b in grid:
            for k in grid:
                # Free response of the map (x, v) -> (x', v') with e = 0.
                a = np.column_stack([admittance_step(m, b, k, 1.0, 0.0, 0.0, h),
                                     admittance_step(m, b, k, 0.0, 1.0, 0.0, h)])
                assert np.max(np.abs(np.linalg.eigvals(a))) < 1.0


def test_admittance_steady_state_leaves_e_equals_k_x():
    x, v = 0.0, 0.0
    for _ in range(200_000):
        x, v = admittance_step(0.5, 20.0, 4.0, x, v, 2.0, 1e-3)
    assert x == pytest.approx(2.0 / 4.0, rel=1e-6)
    assert v == pytest.approx(0.0, abs=1e-9)


def test_inner_loop_gains_place_the_servo_poles():
    kp, kd = inner_loop_gains(motor=TABLE_I, bandwidth=60.0, damping_ratio=0.8)
    k0 = TABLE_I.torque_constant / TABLE_I.speed_damping
    tau = (TABLE_I.rotor_inertia * TABLE_I.resistance
           + TABLE_I.viscous_friction * TABLE_I.inductance) / TABLE_I.speed_damping
    poles = np.roots([tau, 1 + k0 * kd, k0 * kp])
    assert np.allclose(np.abs(poles), 60.0, rtol=1e-9)
    assert -poles[0].real / abs(poles[0]) == pytest.approx(0.8, rel=1e-9)


def _signal_stream(steps: int, seed: int):
    """A force and encoder history with contact, overshoot and noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(steps) * 1e-3
    force = np.clip(12.0 * (1 - np.exp(-t / 0.05)) + 1.5 * np.sin(40 * t), 0, None)
    force += rng.normal(0.0, 0.3, steps)
    angle = 2.0 * np.tanh(t / 0.1) + 0.01 * rng.normal(size=steps)
    return force, angle


@pytest.mark.parametrize("form", ["indirect", "direct"])
@pytest.mark.parametrize("bang", [True, False])
def test_scalar_fast_path_matches_vectorised_reference(form, bang):
    config = ControllerConfig(bang_bang=bang, force_limit=13.0)
    law = Impedance(form=form)
    reference = HybridForceController(config=config, gear=GEAR, law=law, n=1)
    fast = ScalarHybridForceController(config=config, gear=GEAR, law=law)
    for controller in (reference, fast):
        controller.set_params((0.2, 15.0, 3.0))
        controller.reset(0.0)
    force, angle = _signal_stream(3000, seed=1)
    for i in range(len(force)):
        mode = (i // 500) % 2 == 0  # toggle force and position mode
        reference.force_mode[:] = mode
        fast.force_mode = mode
        reference.position_target[:] = fast.position_target = 0.004
        expected = reference.update(10.0, force[i], angle[i])[0]
        got = fast.update(10.0, float(force[i]), float(angle[i]))
        assert got == pytest.approx(expected, rel=1e-12, abs=1e-12), i
        assert fast.in_band == bool(reference.in_band[0])
        assert fast.tripped == bool(reference.tripped[0])
        if i == 2000:
            reference.clear_trip()
            fast.clear_trip()
    assert reference.tripped[0], "the stream crosses the force limit"


def test_vectorised_controller_runs_independent_simulations():
    """Row i of a batch equals a controller run on row i alone."""
    config = ControllerConfig()
    batch = HybridForceController(config=config, gear=GEAR, n=3)
    params = np.array([[0.01, 10.0, 1.0], [1.0, 50.0, 0.1], [100.0, 500.0, 100.0]])
    batch.set_params(params)
    batch.reset(np.zeros(3))
    singles = []
    for row in params:
        c = ScalarHybridForceController(config=config, gear=GEAR)
        c.set_params(row)
        c.reset(0.0)
        singles.append(c)
    streams = [_signal_stream(1500, seed) for seed in (2, 3, 4)]
    for i in range(1500):
        forces = np.array([s[0][i] for s in streams])
        angles = np.array([s[1][i] for s in streams])
        out = batch.update(10.0, forces, angles)
        for j, c in enumerate(singles):
            assert out[j] == pytest.approx(c.update(10.0, forces[j], angles[j]), abs=1e-12)


def test_entry_into_band_is_bumpless():
    """At the tick the error enters the band the impedance starts from the plant."""
    config = ControllerConfig()
    c = ScalarHybridForceController(config=config, gear=GEAR)
    c.set_params((0.01, 20.0, 1.0))
    c.reset(0.0)
    speed = 5.8  # rad/s, the rotor closing at full voltage
    angle, force = 0.0, 0.0
    h = config.control_period
    while True:
        angle += speed * h
        force = min(force + 0.05, 20.0)
        out = c.update(10.0, force, angle)
        if c.in_band:
            break
        assert out == V
    # The set-point starts where the jaw is (anchor) and has moved one admittance step since.
    assert c.law.anchor == pytest.approx(angle / GEAR)
    assert abs(c.law.offset) <= config.control_period * abs(c.law.offset_rate) * (1 + 1e-12)
    assert 0.0 <= out < V, "no kick: the servo keeps closing, short of saturation"
    # A zero-initialised impedance state would have asked for travel 0: a full reverse kick.
    naive = config.kp * (0.0 - angle) + config.kd * (0.0 - c.speed)
    assert naive < -V


def test_force_limit_cuts_the_drive_until_cleared():
    # A raw step to 51 N: the plausibility check off (it would hold a one-tick step over;
    # tests/test_load_cell_plausibility.py).
    c = ScalarHybridForceController(
        config=ControllerConfig(force_limit=50.0, force_rate_bound=math.inf), gear=GEAR)
    c.reset(0.0)
    assert c.update(10.0, 0.0, 0.0) == V
    assert c.update(10.0, 51.0, 0.0) == 0.0
    assert c.tripped
    assert c.update(10.0, 0.0, 0.0) == 0.0, "stays cut"
    c.clear_trip()
    assert c.update(10.0, 0.0, 0.0) == V


def test_direct_form_is_eq_2_on_the_error():
    config = ControllerConfig()
    c = ScalarHybridForceController(config=config, gear=GEAR,
                                    law=Impedance(form="direct", error_cutoff=1e9))  # no filter
    c.set_params((0.001, 0.01, 2.0))
    c.reset(0.0)
    errors = [1.0, 1.5, 1.2]
    for e in errors:
        out = c.update(10.0, 10.0 - e, 0.0)
    h = config.control_period
    rate = (errors[2] - errors[1]) / h
    accel = ((errors[2] - errors[1]) / h - (errors[1] - errors[0]) / h) / h
    expected = 2.0 * errors[2] + 0.01 * rate + 0.001 * accel
    assert out == pytest.approx(max(-V, min(V, expected)), rel=1e-6)


def test_scalar_cycle_runner_matches_vectorised():
    cycle = GripCycle(hold_time=0.3, open_timeout=0.2, close_timeout=0.5)
    config = ControllerConfig()
    reference = GripCycleRunner(cycle=cycle, controller=HybridForceController(config=config,
                                                                              gear=GEAR))
    fast = ScalarGripCycleRunner(cycle=cycle, controller=ScalarHybridForceController(
        config=config, gear=GEAR))
    for runner in (reference, fast):
        runner.controller.set_params((0.05, 20.0, 1.0))
        runner.controller.reset(0.0)
        runner.start()
    force, angle = _signal_stream(1500, seed=5)
    for i in range(1500):
        expected = reference.tick(force[i], angle[i])[0]
        assert fast.tick(float(force[i]), float(angle[i])) == pytest.approx(expected, abs=1e-12)
        assert fast.phase == reference.phase[0]
    a, b = reference.metrics(), fast.metrics()
    for field in ("ise", "close_ise", "peak_force", "max_abs_error", "bangbang_fraction"):
        assert getattr(b, field)[0] == pytest.approx(getattr(a, field)[0], rel=1e-12), field
    assert fast.done


def test_sensor_fast_path_matches_vectorised():
    model = SensorModel.realistic()
    vector = Sensors(model=model, period=1e-3, n=1, rng=np.random.default_rng(7))
    scalar = ScalarSensors(model=model, period=1e-3, rng=np.random.default_rng(7))
    force, angle = _signal_stream(500, seed=6)
    for i in range(500):
        f, a = vector.sample(np.array([force[i]]), np.array([angle[i]]))
        g, b = scalar.sample(float(force[i]), float(angle[i]))
        assert g == pytest.approx(f[0], abs=1e-12)
        assert b == pytest.approx(a[0], abs=1e-12)


def test_realistic_sensors_quantise_and_filter():
    model = SensorModel.realistic()
    s = ScalarSensors(model=model, period=1e-3, rng=np.random.default_rng(0))
    count = 2 * math.pi / model.encoder_counts
    readings = [s.sample(10.0, 1.2345) for _ in range(2000)]
    angles = {a for _, a in readings}
    assert len(angles) == 1 and (next(iter(angles)) / count) == pytest.approx(
        round(next(iter(angles)) / count))
    forces = np.array([f for f, _ in readings])
    assert abs(forces.mean() - 10.0) < 0.01
    # The 200 Hz filter lowers white noise of 0.03 N rms at 1 kHz to about 0.03·√(a/(2−a)).
    a = 1 - math.exp(-2 * math.pi * 200 * 1e-3)
    assert forces.std() == pytest.approx(0.03 * math.sqrt(a / (2 - a)), rel=0.15)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"control_period": 0.0}, "control_period must be finite and > 0"),
        ({"supply_voltage": -1.0}, "supply_voltage must be finite and > 0"),
        ({"error_lower": 1.0}, "error_lower < 0 < error_upper"),
        ({"error_upper": float("nan")}, "error_lower < 0 < error_upper"),
        ({"kp": -1.0}, "kp must be finite and >= 0"),
        ({"force_limit": 0.0}, "force_limit must be finite and > 0"),
    ],
)
def test_bad_controller_config_is_reported(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ControllerConfig(**kwargs)


def test_bad_impedance_form_is_reported():
    with pytest.raises(ValueError, match="did you mean 'indirect'"):
        Impedance(form="indirekt")
    with pytest.raises(ValueError, match="error_cutoff must be finite and > 0"):
        Impedance(error_cutoff=0.0)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_impedance_is_reported(bad):
    for controller in (HybridForceController(gear=GEAR), ScalarHybridForceController(gear=GEAR)):
        with pytest.raises(ValueError, match=r"parameters m, b, k must be 3 finite values > 0"):
            controller.set_params((1.0, bad, 1.0))
