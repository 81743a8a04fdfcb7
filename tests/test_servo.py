"""The servo design on the full-order sampled model (issue 21, item 1): a table of motors
from datasheet-like numbers, each placed, compiled, its closed inner loop's step simulated
in MuJoCo against the designed poles (within 5 %), tuned and gripping on a tiny budget; a
servo the rate cannot support is refused with the numbers."""

from __future__ import annotations

import cmath
import math
import os

import numpy as np
import pytest

from pso_mujoco.control import ControllerConfig
from pso_mujoco.control.servo import (
    DOMINANCE,
    closed_loop,
    design_servo,
    fit_dominant,
    inner_loop_gains,
    predicted_step,
)
from pso_mujoco.evaluate.servo_step import servo_step
from pso_mujoco.job import JobConfig, run_job
from pso_mujoco.model.params import (
    DEFAULT_DRIVE,
    TABLE_I,
    DriveParams,
    MotorParams,
    ServoParams,
)
from pso_mujoco.model.plantfile import PlantSpec, load_plant, parse_plant

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _example(name: str) -> PlantSpec:
    return load_plant(os.path.join(ROOT, "examples", name))


#: name: (plant, object gripped). R, L, Km, Kb, B, J as a datasheet gives them.
MOTORS = {
    # issue 21's: its poles are a complex pair (1060 rad/s, ζ 0.71)
    "small_12V": (_example("small12v.toml"), "firm"),
    # Table I on the paper's rig: the paper's own servo, kept (method "paper")
    "table_I": (PlantSpec(), "nominal"),
    # Table I on a fine 8 mm lead: widely separated poles (68 and 9990 1/s), placed
    "table_I_8mm": (PlantSpec(drive=DriveParams(lead=0.008, supply_voltage=24.0)), "nominal"),
    "gearmotor": (_example("gearmotor.toml"), "foam"),
    "coreless": (_example("motors/coreless.toml"), "nominal"),  # L/R 0.1 ms
    "large_48V": (_example("motors/large48v.toml"), "nominal"),  # complex pair, 447 rad/s
}


def _design(spec: PlantSpec):
    return design_servo(spec.motor, spec.drive, request=spec.servo)


@pytest.mark.parametrize("name", list(MOTORS))
def test_the_placed_pole_is_exact_and_dominant(name):
    spec, _ = MOTORS[name]
    design = _design(spec)
    loop = closed_loop(spec.motor, spec.drive, design.kp, design.kd)
    assert loop.stable and design.delay_margin_ticks >= 1
    z = np.linalg.eigvals(loop.a)
    target = cmath.exp(design.dominant * 1e-3)
    if design.method == "placed":
        assert np.min(np.abs(z - target)) < 1e-9, "the pole sits where it was placed"
        assert design.damping_ratio == pytest.approx(0.8)
        assert design.bandwidth <= 2 * math.pi * 1e3 / 10 * (1 + 1e-12)
        assert design.dominance >= DOMINANCE
    else:
        assert (design.kp, design.kd) == inner_loop_gains()


@pytest.mark.parametrize("name", list(MOTORS))
def test_the_closed_inner_loop_step_matches_the_designed_poles(name):
    spec, _ = MOTORS[name]
    design = _design(spec)
    t, theta, step = servo_step(spec.scene_options(), design)
    measured = fit_dominant(t, theta, design)
    pole = design.dominant
    assert abs(measured) == pytest.approx(abs(pole), rel=0.05), (measured, pole)
    assert -measured.real / abs(measured) == pytest.approx(-pole.real / abs(pole), rel=0.05)
    assert abs(measured - pole) / abs(pole) < 0.05
    # and the whole response is the designed model's
    model = predicted_step(design, spec.motor, spec.drive, step=step, ticks=len(t))
    assert np.max(np.abs(theta - model)) < 0.02 * np.max(np.abs(model))
    assert np.max(np.abs(theta)) <= 1.3 * step * spec.drive.gear  # ζ 0.8: a small overshoot


@pytest.mark.parametrize("name", list(MOTORS))
def test_every_motor_tunes_and_grips(name):
    spec, obj = MOTORS[name]
    config = JobConfig(plant=spec, object=obj, iterations=1, particles=2, seed=0,
                       final_hold=0.3 if name == "coreless" else 0.6)
    result = run_job(config)
    assert sum(r.trips for r in result.reports) == 0 and sum(
        r.failures for r in result.reports) == 0
    final = result.final
    assert math.isfinite(result.reports[-1].best_cost)
    # It grips: the last 50 ms of the final grip hold the force inside the controller's
    # ±2 N band about the command (one tuning iteration of two particles: not yet tuned)
    hold = final.force[-50:]
    assert np.max(np.abs(hold - config.force)) < 2.0


def test_a_servo_the_rate_cannot_support_is_refused_with_the_numbers():
    with pytest.raises(ValueError, match=r"^servo: a bandwidth of 1000 rad/s is more than the "
                       r"1000 Hz control rate supports .* at most \(2π/T\)/10 = 628.3 rad/s; "
                       r"the automatic design gives ωn 68.3\d rad/s"):
        design_servo(TABLE_I, DriveParams(lead=0.008, supply_voltage=24.0),
                     request=ServoParams(bandwidth=1000.0))
    small = MOTORS["small_12V"][0]
    with pytest.raises(ValueError, match=r"^servo: ωn 600 rad/s at ζ 0.8 cannot be placed on "
                       r"this plant: the next pole decays only .* times faster than the placed "
                       r"pair \(at least 3\); the automatic design gives ωn 322.\d rad/s"):
        design_servo(small.motor, small.drive, request=ServoParams(bandwidth=600.0))
    with pytest.raises(ValueError, match=r"^servo: the given gains Kp 5000 V/rad, Kd 0 V·s/rad "
                       r"make the loop unstable"):
        design_servo(small.motor, small.drive, request=ServoParams(kp=5000.0, kd=0.0))


def test_the_plant_file_may_set_the_servo(tmp_path):
    text = open(os.path.join(ROOT, "examples", "small12v.toml")).read()
    spec = parse_plant(text + '[servo]\nbandwidth = "200 rad/s"\ndamping_ratio = 0.9\n',
                       source="s.toml")
    design = _design(spec)
    assert (design.method, design.bandwidth, design.damping_ratio) == ("placed", 200.0, 0.9)
    config = ControllerConfig.for_plant(spec.motor, spec.drive, servo=spec.servo)
    assert (config.kp, config.kd) == (design.kp, design.kd)
    spec = parse_plant(text + '[servo]\nkp = "3 V/rad"\nkd = "-2 mV*s/rad"\n', source="s.toml")
    config = ControllerConfig.for_plant(spec.motor, spec.drive, servo=spec.servo)
    assert (config.kp, config.kd) == (3.0, -0.002)
    assert _design(spec).method == "given"
    for extra, message in (
            ('kp = "3 V/rad"\n', "servo.kd: missing: kp and kd go together"),
            ('kp = "3 V/rad"\nkd = "0 V*s/rad"\nbandwidth = "9 Hz"\n', "not both"),
            ("damping_ratio = 1.2\n", r"servo.damping_ratio: must be in \(0, 1\)"),
            ('bandwith = "9 Hz"\n', "did you mean 'servo.bandwidth'")):
        with pytest.raises(ValueError, match=message):
            parse_plant(text + "[servo]\n" + extra, source="s.toml")


def test_the_paper_plant_keeps_its_gains_bit_for_bit():
    design = design_servo()
    assert design.method == "paper"
    assert (design.kp, design.kd) == inner_loop_gains() == (ControllerConfig().kp,
                                                            ControllerConfig().kd)
    assert ControllerConfig.for_plant(TABLE_I, DEFAULT_DRIVE) == ControllerConfig()
    # Table I off the paper's rig is placed like any motor
    other = design_servo(TABLE_I, DriveParams(lead=0.050, supply_voltage=12.0))
    assert other.method == "placed"
    assert design_servo(MotorParams(2.0, 0.03, 0.1, 0.1, 0.2, 2e-5), DEFAULT_DRIVE).method \
        == "paper"  # the same motor, however it was built
