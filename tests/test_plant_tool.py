"""scripts/plant.py (issue 21, item 4): check prints the derived numbers; export writes the
linearised model in contact, which matches a simulated step in MuJoCo within 2 %, open loop
and closed inner loop."""

from __future__ import annotations

import importlib.util
import json
import os

import mujoco
import numpy as np
import pytest
from scipy import io as sio
from scipy import signal

from pso_mujoco.control.controller import ControllerConfig, ScalarHybridForceController
from pso_mujoco.evaluate.online import InStepControl
from pso_mujoco.evaluate.servo_step import _Hold
from pso_mujoco.model.plant import Plant
from pso_mujoco.model.plantfile import load_plant
from pso_mujoco.model.scene import current_address, set_jaw_travel

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMALL = os.path.join(ROOT, "examples", "small12v.toml")
GEARMOTOR = os.path.join(ROOT, "examples", "gearmotor.toml")


def _tool():
    spec = importlib.util.spec_from_file_location("plant_tool",
                                                  os.path.join(ROOT, "scripts", "plant.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_check_prints_the_derived_numbers(capsys):
    assert _tool().main(["check", SMALL]) == 0
    out = capsys.readouterr().out
    for text in ("stall force        942.5 N (stall current 10 A at 12 V)",
                 "free speed         125.6 mm/s at the jaw", "L/R 0.6667 ms",
                 "step               22.22 us (45 per 1 ms control period)",
                 "servo (placed)     Kp 4.952 V/rad, Kd -0.003967 V*s/rad: ωn 322.5 rad/s",
                 "servo poles        -258 ± 193.5j", "firm 0.00707 N²·s",
                 "warning: rig: the stall force"):
        assert text in out, text
    assert _tool().main(["check", os.path.join(ROOT, "examples", "paper.toml")]) == 0
    out = capsys.readouterr().out
    assert "servo (paper)     Kp 217.4 V/rad, Kd 1.698 V*s/rad" in out
    assert "nominal 0.0572" in out and "warning" not in out


@pytest.mark.parametrize(("argv", "message"), [
    (["check", "nope.toml"], "plant.py: error: argument FILE: plant file nope.toml: cannot read"),
    (["export", SMALL, "--object", "frim"], "did you mean 'firm'?"),
    (["export", SMALL, "--object", "sponge"], "unknown object 'sponge'"),
    (["chekc", SMALL], "invalid choice: 'chekc'"),
])
def test_bad_command_lines_are_one_line_and_exit_2(capsys, argv, message):
    assert _tool().main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


def _export(tmp_path, plant, obj):
    assert _tool().main(["export", plant, "--object", obj, "--out", str(tmp_path)]) == 0
    stem = tmp_path / f"plant_{obj}"
    for suffix in (".mat", ".json", "_step.png", "_bode.png"):
        assert (tmp_path / f"plant_{obj}{suffix}").stat().st_size > 0
    with open(f"{stem}.json") as handle:
        model = json.load(handle)
    mat = sio.loadmat(f"{stem}.mat")
    for key in ("A", "B", "C", "D"):  # one model in both files
        assert np.allclose(mat[f"ol_{key}"], model["open_loop"][key], rtol=1e-15)
        assert np.allclose(mat[f"cl_{key}"], model["closed_inner_loop"][key], rtol=1e-15)
    return model


def _hold_in_contact(plant, force):
    """The plant at rest in equilibrium at ``force`` N; returns the holding voltage."""
    spec_motor, obj = plant.config.motor_params, plant.config.object
    m, d = plant.model, plant.data
    squeeze = force / obj.stiffness
    set_jaw_travel(m, d, plant.contact_travel + squeeze)
    d.qpos[m.joint("object/spring").qposadr[0]] = -squeeze
    current = force / (plant.gear * spec_motor.torque_constant)
    d.act[current_address(m, m.actuator("gripper/motor").id)] = current
    plant.voltage = spec_motor.resistance * current
    mujoco.mj_forward(m, d)
    plant.step(int(round(0.02 / plant.timestep)))  # the contact settles its penetration
    return plant.voltage


@pytest.mark.parametrize(("plant_file", "obj"), [(SMALL, "firm"), (GEARMOTOR, "foam")])
def test_the_exported_open_loop_matches_a_simulated_voltage_step(tmp_path, plant_file, obj):
    model = _export(tmp_path, plant_file, obj)["open_loop"]
    spec = load_plant(plant_file)
    dv, duration = 0.05 * spec.drive.supply_voltage, 0.3
    runs = []
    for step in (0.0, dv):  # superposition: the stepped run less the held one
        with Plant.make(object=spec.object(obj), **spec.scene_options()) as plant:
            v0 = _hold_in_contact(plant, force=5.0)
            plant.voltage = v0 + step
            forces = []
            for _ in range(int(round(duration / plant.timestep))):
                plant.step()
                forces.append(plant.contact_force)
            runs.append(np.array(forces))
    measured = runs[1] - runs[0]
    t = np.arange(1, len(measured) + 1) * plant.timestep
    system = signal.StateSpace(*(np.asarray(model[k]) for k in ("A", "B", "C", "D")))
    _, y, _ = signal.lsim(system, U=np.full(len(t) + 1, dv), T=np.concatenate(([0.0], t)))
    predicted = y[1:, 0]
    error = np.max(np.abs(measured - predicted)) / np.max(np.abs(predicted))
    print(f"export error {error:.3%}")
    assert error <= 0.02


@pytest.mark.parametrize(("plant_file", "obj"), [(SMALL, "firm"), (GEARMOTOR, "foam")])
def test_the_exported_closed_inner_loop_matches_a_simulated_set_point_step(tmp_path,
                                                                          plant_file, obj):
    model = _export(tmp_path, plant_file, obj)["closed_inner_loop"]
    spec = load_plant(plant_file)
    config = ControllerConfig(kp=model["kp_V_per_rad"], kd=model["kd_V_s_per_rad"],
                              supply_voltage=spec.drive.supply_voltage, force_limit=1e9,
                              force_rate_bound=float("inf"))
    a, b, c = (np.asarray(model[k]) for k in ("A", "B", "C"))
    step = 0.02 * config.supply_voltage / (config.kp * spec.drive.gear)  # a linear step
    ticks = 300
    runs = []
    for delta in (0.0, step):
        with Plant.make(object=spec.object(obj), **spec.scene_options()) as plant:
            _hold_in_contact(plant, force=5.0)
            controller = ScalarHybridForceController(gear=plant.gear, config=config)
            controller.reset(plant.rotor_angle)
            controller.force_mode = False
            controller.position_target = plant.jaw_position + delta
            runner = _Hold(controller)
            forces = []
            with InStepControl(plant, runner=runner) as control:
                for _ in range(ticks):
                    forces.append(plant.contact_force)  # at the tick, before its step
                    control.step(control.ratio)
            runs.append(np.array(forces))
    measured = runs[1] - runs[0]
    x = np.zeros(a.shape[0])
    predicted = []
    for _ in range(ticks):
        predicted.append(c[0] @ x)
        x = a @ x + b[:, 0] * step
    predicted = np.array(predicted)
    error = np.max(np.abs(measured - predicted)) / np.max(np.abs(predicted))
    print(f"export error {error:.3%}")
    assert error <= 0.02
