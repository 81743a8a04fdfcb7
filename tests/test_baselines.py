"""The controller baselines: the PI force law and the time-optimal switching reference.

* Each law's scalar and vectorised forms give the same outputs bit for bit inside the
  envelope, in and out of the band, through a trip.
* The time-optimal reference's hold ISE on the MuJoCo plant is within a stated factor of
  the speed-limited floor e0³/(3 K v_max) on the soft, nominal and hard objects.
* The studies' controller registry: the job's presets plus "pi" and "time-optimal".
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from pso_mujoco.control import (
    CONTROLLERS,
    ControllerConfig,
    HybridForceController,
    ScalarHybridForceController,
)
from pso_mujoco.control.baselines import (
    PI_SPACE,
    TIME_OPTIMAL_DEFAULT,
    TIME_OPTIMAL_SPACE,
    PIForce,
    PIParams,
    TimeOptimal,
    TimeOptimalParams,
)
from pso_mujoco.control.types import NOMINAL_OPTIMUM
from pso_mujoco.control.userlaw import resolve_controller as controller
from pso_mujoco.evaluate.metrics import speed_limited_floor
from pso_mujoco.model.params import DEFAULT_DRIVE, TABLE_I, object_params

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: Stated factors: the time-optimal reference's hold ISE over the floor, ideal sensors.
#: Measured 1.05 (soft: its spring slows the jaw 7 % at 10 N), 1.01 (nominal), 1.08 (hard:
#: the 10 ms brake the floor does not count).
FLOOR_FACTOR = {"soft": 1.10, "nominal": 1.05, "hard": 1.15}


def _drive_both(law, params, *, steps=600, seed=0):
    """Vector (n = 2) and scalar controllers on the same readings; both outputs per tick."""
    rng = np.random.default_rng(seed)
    config = ControllerConfig(force_limit=30.0)
    vector = HybridForceController(config=config, gear=125.0, law=law, n=2)
    vector.set_params(np.array(params))
    scalars = [ScalarHybridForceController(config=config, gear=125.0, law=law)
               for _ in range(2)]
    for c, row in zip(scalars, params, strict=True):
        c.set_params(tuple(row))
    angle = np.array([1.0, 1.0])
    for step in range(steps):
        # A closing squeeze: the force rises with the angle, in and out of the band.
        angle = angle + rng.uniform(0.0, 0.02, 2) * (1 if step % 200 < 150 else -1)
        force = np.maximum(0.0, 8.0 * (angle - 1.0)) + rng.normal(0.0, 0.3, 2)
        command = 10.0 if step > 20 else 0.0
        if step == 590:
            force[1] = 40.0  # a trip on the second
        out = vector.update(command, force, angle).copy()
        expected = [c.update(command, float(f), float(a))
                    for c, f, a in zip(scalars, force, angle, strict=True)]
        assert out.tolist() == expected, step
        assert vector.in_band.tolist() == [c.in_band for c in scalars]
    assert vector.tripped.tolist() == [False, True]
    return vector, scalars


def test_pi_scalar_and_vector_forms_agree_bit_for_bit():
    vector, _ = _drive_both(PIForce(), [[0.5, 20.0], [2.0, 5.0]])
    assert set(vector.law.state()) == {"integral", "active"}


def test_time_optimal_scalar_and_vector_forms_agree_bit_for_bit():
    vector, scalars = _drive_both(TimeOptimal(), [TIME_OPTIMAL_DEFAULT.as_tuple(),
                                                  (2e-3, 0.01)])
    state = vector.law.state()
    for i, scalar in enumerate(scalars):
        for name, value in scalar.law.state().items():
            assert float(state[name][i]) == value, name


def test_parameter_spaces_have_units_and_bounds():
    assert PI_SPACE.names == ("kp", "ki") and PI_SPACE.units == ("V/N", "V/(N·s)")
    assert PI_SPACE.make([1.0, 2.0]) == PIParams(kp=1.0, ki=2.0)
    assert TIME_OPTIMAL_SPACE.units == ("s", "s")
    assert TIME_OPTIMAL_SPACE.make(TIME_OPTIMAL_DEFAULT.as_tuple()) == TIME_OPTIMAL_DEFAULT
    lower, upper = TIME_OPTIMAL_SPACE.bounds
    assert np.all(lower < TIME_OPTIMAL_DEFAULT.as_tuple()) and np.all(
        np.array(TIME_OPTIMAL_DEFAULT.as_tuple()) < upper)
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="PIParams.kp"):
            PIParams(kp=bad, ki=1.0)
        with pytest.raises(ValueError, match="TimeOptimalParams.lead"):
            TimeOptimalParams(lead=bad, hold=1.0)
    law = ScalarHybridForceController(gear=125.0, law=PIForce())
    with pytest.raises(ValueError, match="kp, ki"):
        law.set_params((1.0, -2.0))


def test_one_registry_of_controllers_for_the_job_and_the_studies():
    assert list(CONTROLLERS) == ["hybrid", "impedance", "fixed", "pi", "time-optimal"]
    assert controller("pi").tuned and controller("pi").law == PIForce()
    assert not controller("time-optimal").tuned
    assert controller("time-optimal").given == TIME_OPTIMAL_DEFAULT
    with pytest.raises(ValueError, match="did you mean 'time-optimal'"):
        controller("time-optimum")
    # the job takes every name of the one registry: the baselines too, with their given
    # parameters and (time-optimal) the law on the plant's own motor
    from pso_mujoco import cli
    from pso_mujoco.job import JobConfig, _fallback
    from pso_mujoco.model.plantfile import load_plant

    assert cli.CONTROLLER_NAMES == tuple(CONTROLLERS)
    spec = load_plant(os.path.join(ROOT, "examples", "gearmotor.toml"))
    config = JobConfig(controller="time-optimal", plant=spec)
    assert _fallback(config) == TIME_OPTIMAL_DEFAULT
    assert config.resolved_controller.law == TimeOptimal(motor=spec.motor)
    assert JobConfig(controller="pi").resolved_controller.law == PIForce()
    assert _fallback(JobConfig(controller="fixed")) == NOMINAL_OPTIMUM


@pytest.mark.parametrize("name", ["soft", "nominal", "hard"])
def test_time_optimal_reference_approaches_the_speed_limited_floor(name):
    from pso_mujoco.evaluate.online import InStepEvaluator
    from pso_mujoco.model.plant import Plant

    floor = speed_limited_floor(stiffness=object_params(name).stiffness, band=2.0,
                                jaw_speed=DEFAULT_DRIVE.jaw_speed(TABLE_I))
    with Plant.make(object=name) as plant, \
            InStepEvaluator(plant=plant, law=TimeOptimal()) as evaluator:
        first, again = evaluator.run_cycles([TIME_OPTIMAL_DEFAULT] * 2)
    assert not again.failed and again.reached_band
    assert again.ise <= FLOOR_FACTOR[name] * floor, (again.ise, floor)
    assert again.ise >= 0.9 * floor  # the floor is a floor (up to the sampled band entry)
    assert again.peak_force < 10.5  # no overshoot to speak of
