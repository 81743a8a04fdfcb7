"""The plant is physically right: scenes, motor backends, analytic checks, contact."""

from __future__ import annotations

import math
import os

import mujoco
import numpy as np
import pytest
from scipy import signal

from pso_mujoco.control import ControllerConfig, ScalarHybridForceController
from pso_mujoco.control.cycle import GripCycle
from pso_mujoco.model.analytic import LumpedPlant
from pso_mujoco.model.openloop import record, run_open_loop
from pso_mujoco.model.params import DEFAULT_DRIVE, OBJECTS, OPEN_POSITION, TABLE_I, SimParams
from pso_mujoco.model.plant import NAMES, Plant, contact_force_reference
from pso_mujoco.model.scene import SceneConfig, load_model, model_path

SPRING_OBJECTS = [name for name, obj in OBJECTS.items() if obj.kind == "spring"]
BACKENDS = ["callback", "native"]
CONTACT_TRAVEL = 0.010  # m: jaw travel at which a spring object's free face is touched


def _carriage_mass(plant: Plant) -> float:
    return float(plant.model.body_subtreemass[plant.model.body("gripper/carriage").id])


def _pad_mass(plant: Plant) -> float:
    return float(plant.model.body_mass[plant.model.body("object/pad").id])


def _warnings(data: mujoco.MjData) -> dict[str, int]:
    return {mujoco.mjtWarning(i).name: int(w.number) for i, w in enumerate(data.warning)
            if w.number}


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", SPRING_OBJECTS)
def test_scene_runs_one_second_without_warnings(name, backend):
    with Plant.make(object=name, motor=backend) as plant:
        plant.voltage = DEFAULT_DRIVE.supply_voltage
        plant.step(int(round(1.0 / plant.timestep)))
        assert _warnings(plant.data) == {}
        assert np.all(np.isfinite(plant.data.qpos)) and np.all(np.isfinite(plant.data.act))
        assert plant.contact_force > 0, "a full-voltage second must reach the object"


def test_models_load_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert os.path.isabs(model_path("gripper.xml"))
    model = load_model(SceneConfig.make(object="soft"))
    assert model.nu == 1


def _voltage_profile(t: float) -> float:
    """Close into contact, back off, then a sine: both signs, back-EMF and contact."""
    if t < 0.4:
        return 24.0
    if t < 0.5:
        return -6.0
    return 6.0 + 18.0 * math.sin(30.0 * t)


def test_callback_matches_native_dcmotor_with_exact_current_update():
    """Same physics, same integration (Euler: under the default contact's discrete
    integrator the dcmotor's own derivatives enter the metric, tests/test_contact_band.py):
    the two backends agree to 1e-6 relative."""
    runs = [run_open_loop(voltage=_voltage_profile, duration=1.0, object="hard", motor=backend,
                          current_update="exact", contact="soft") for backend in BACKENDS]
    callback, native = runs
    for field in ("current", "jaw_position", "jaw_velocity", "contact_force"):
        a, b = getattr(callback, field), getattr(native, field)
        scale = np.max(np.abs(b))
        assert scale > 0, field
        assert np.max(np.abs(a - b)) <= 1e-6 * scale, field


def test_euler_current_update_differs_from_native_by_euler_error_only():
    """The literal di/dt callback is forward Euler; native dcmotor is the exact exponential.

    For a current step of size ΔI with time constant τ, Euler's global error peaks
    near (h/τ)/(2e)·ΔI: the README's bound, 0.6 % at h = 0.5 ms. We bound the difference
    by exactly that and check it halves with h. (Measured: 0.607 % and 0.301 % of ΔI at
    h = 0.5 and 0.25 ms, against bounds of 0.613 % and 0.307 %; the back-EMF keeps the
    real step a little under ΔI.)
    """
    tau = TABLE_I.electrical_time_constant
    step_current = 12.0 / TABLE_I.resistance  # A: the stall-current scale of a 12 V step
    differences = []
    for h in (5e-4, 2.5e-4):
        sim = SimParams(timestep=h, integrator="euler")
        runs = [run_open_loop(voltage=12.0, duration=0.1, object="nominal", motor=backend,
                              sim=sim, current_update="euler", contact="soft")
                for backend in BACKENDS]
        diff = float(np.max(np.abs(runs[0].current - runs[1].current)))
        assert 0 < diff <= (h / tau) / (2 * math.e) * step_current, (h, diff / step_current)
        differences.append(diff)
    assert 1.8 <= differences[0] / differences[1] <= 2.2, "first-order convergence in h"


@pytest.mark.parametrize("backend", BACKENDS)
def test_free_motion_steady_state_matches_closed_form(backend):
    voltage = 12.0
    traj = run_open_loop(voltage=voltage, duration=0.2, object="nominal", motor=backend)
    expected_current = TABLE_I.no_load_current(voltage)
    expected_speed = TABLE_I.no_load_speed(voltage)
    assert expected_speed == pytest.approx(2.927, abs=1e-3)  # the 2.93 rad/s at 12 V
    assert traj.jaw_position[-1] < CONTACT_TRAVEL, "still free motion"
    speed = traj.jaw_velocity[-1] * DEFAULT_DRIVE.gear
    assert traj.current[-1] == pytest.approx(expected_current, rel=5e-3)
    assert speed == pytest.approx(expected_speed, rel=5e-3)


@pytest.mark.parametrize("backend", BACKENDS)
def test_current_step_response_matches_analytic_with_back_emf(backend):
    voltage = 12.0
    with Plant.make(object="nominal", motor=backend) as plant:
        lumped = LumpedPlant(motor=TABLE_I, drive=DEFAULT_DRIVE,
                             carriage_mass=_carriage_mass(plant))
        traj = record(plant, voltage=voltage, duration=0.1)
    t = np.concatenate(([0.0], traj.t))
    _, analytic = signal.step(lumped.current_per_voltage(), T=t)
    analytic = voltage * analytic[1:]
    assert np.max(np.abs(traj.current - analytic)) <= 0.02 * np.max(np.abs(analytic))


def _close_slowly(plant: Plant, voltage: float, until_force: float) -> tuple[np.ndarray, ...]:
    """Close at a low constant voltage until ``until_force``; returns (travel, force)."""
    travel, force = [], []
    plant.voltage = voltage
    while plant.contact_force < until_force:
        plant.step()
        travel.append(plant.jaw_position)
        force.append(plant.contact_force)
        if plant.time > 60:
            raise AssertionError("never reached the force")
    return np.array(travel), np.array(force)


def _slope(travel: np.ndarray, force: np.ndarray, low: float, high: float) -> float:
    window = (force > low) & (force < high)
    assert window.sum() > 50
    return float(np.polyfit(travel[window], force[window], 1)[0])


def _hold_at(plant: Plant, travel: float, seconds: float = 0.8) -> tuple[float, float]:
    """Servo the jaw to ``travel`` (m), let it settle, return mean (travel, force)."""
    servo = ScalarHybridForceController(config=ControllerConfig(), gear=plant.gear)
    servo.force_mode = False
    servo.position_target = travel
    servo.reset(plant.rotor_angle)
    steps = int(round(seconds / plant.timestep))
    tail = []
    for k in range(steps):
        if k % 2 == 0:  # the 1 kHz servo, two physics steps a tick
            plant.voltage = servo.update(0.0, plant.contact_force, plant.rotor_angle)
        plant.step()
        if k >= steps - 40:
            tail.append((plant.jaw_position, plant.contact_force))
    return tuple(np.mean(tail, axis=0))


@pytest.mark.parametrize("name", SPRING_OBJECTS)
def test_quasi_static_force_compression_matches_stiffness(name):
    """Held squeezes, settled: force against jaw travel past contact has the declared slope.

    Jaw travel includes the contact's own compliance, so this checks that the
    jaw–pad contact is stiff as well as the spring.
    """
    obj = OBJECTS[name]
    # Squeezes up to 80 % of the lesser of the spring's travel and the stall force.
    top = 0.8 * min(obj.max_compression, DEFAULT_DRIVE.stall_force(TABLE_I) / obj.stiffness)
    with Plant.make(object=name, motor="native") as plant:
        points = np.array([_hold_at(plant, CONTACT_TRAVEL + squeeze)
                           for squeeze in np.linspace(0.1 * top, top, 6)])
    travel, force = points.T
    slope, intercept = np.polyfit(travel, force, 1)
    assert slope == pytest.approx(obj.stiffness, rel=0.02)
    # Contact begins where the geometry says (10 mm of travel).
    assert -intercept / slope == pytest.approx(CONTACT_TRAVEL, abs=2e-4)


def _hold_in_contact(plant: Plant, force: float) -> float:
    """Put the plant at rest in equilibrium at ``force`` (N); returns the holding voltage."""
    obj = plant.config.object
    compression = force / obj.stiffness
    m, d = plant.model, plant.data
    d.qpos[m.joint("gripper/carriage").qposadr[0]] = CONTACT_TRAVEL + compression
    d.qpos[m.joint("object/spring").qposadr[0]] = -compression
    current = force / (DEFAULT_DRIVE.gear * TABLE_I.torque_constant)
    d.act[m.actuator_actadr[m.actuator("gripper/motor").id]] = current
    voltage = TABLE_I.resistance * current
    plant.voltage = voltage
    mujoco.mj_forward(m, d)
    plant.step(int(round(0.05 / plant.timestep)))  # let the contact settle its penetration
    return voltage


@pytest.mark.parametrize("name", SPRING_OBJECTS)
def test_small_signal_voltage_to_force_matches_transfer_function(name):
    """A 0.5 V step on top of a 10 N hold, against F(s)/V(s) of the README.

    The response is the difference between the stepped run and a run held at the
    same voltage from the same state (superposition), so any slow drift of the
    starting hold cancels.
    """
    obj = OBJECTS[name]
    dv, duration = 0.5, 3.0
    runs = []
    for step in (0.0, dv):
        with Plant.make(object=name, motor="callback") as plant:
            v0 = _hold_in_contact(plant, force=10.0)
            assert plant.contact_force == pytest.approx(10.0, rel=0.01)
            runs.append(record(plant, voltage=v0 + step, duration=duration))
            lumped = LumpedPlant(motor=TABLE_I, drive=DEFAULT_DRIVE,
                                 carriage_mass=_carriage_mass(plant), pad_mass=_pad_mass(plant),
                                 stiffness=obj.stiffness, object_damping=obj.damping)
    held, stepped = runs
    t = np.concatenate(([0.0], stepped.t - stepped.t[0] + plant.timestep))
    _, response = signal.step(lumped.force_per_voltage(), T=t)
    analytic = dv * response[1:]
    measured = stepped.contact_force - held.contact_force
    assert np.max(np.abs(measured - analytic)) <= 0.03 * np.max(np.abs(analytic))
    # No pure integrator: the DC gain is the stall force per volt, N·Km/R.
    assert lumped.stall_force_per_volt() == pytest.approx(
        DEFAULT_DRIVE.gear * TABLE_I.torque_constant / TABLE_I.resistance)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", SPRING_OBJECTS)
def test_stall_for_five_seconds_never_tunnels(name, backend):
    obj = OBJECTS[name]
    stall = DEFAULT_DRIVE.stall_force(TABLE_I)
    with Plant.make(object=name, motor=backend) as plant:
        plant.voltage = DEFAULT_DRIVE.supply_voltage
        worst_travel = 0.0
        for _ in range(int(round(5.0 / plant.timestep))):
            plant.step()
            assert math.isfinite(plant.contact_force)
            worst_travel = max(worst_travel, plant.jaw_position)
        assert _warnings(plant.data) == {}
        # The pad bottoms out at max_compression; the jaw stays on its face.
        assert worst_travel <= CONTACT_TRAVEL + obj.max_compression + 1e-3
        assert plant.object_compression <= obj.max_compression + 1e-3
        assert plant.contact_force == pytest.approx(stall, rel=0.01)


@pytest.mark.parametrize("name", SPRING_OBJECTS)
def test_load_cell_reads_mj_contact_force(name):
    with Plant.make(object=name, motor="native") as plant:
        plant.voltage = 6.0
        checked = 0
        for _ in range(int(round(2.0 / plant.timestep))):
            plant.step()
            reference = contact_force_reference(plant.model, plant.data, "gripper/jaw_pad")
            assert plant.contact_force == pytest.approx(reference, rel=1e-9, abs=1e-9)
            checked += reference > 0
        assert checked > 100


def test_stiffness_change_mid_run_takes_effect_at_once():
    with Plant.make(object="nominal", motor="native") as plant:
        travel_a, force_a = _close_slowly(plant, voltage=3.0, until_force=15.0)
        compression = plant.object_compression
        plant.set_stiffness(200.0)
        # The very next step: the spring pushes back with the new k (N/m).
        plant.step()
        spring_dof = plant.model.joint("object/spring").dofadr[0]
        spring_force = plant.data.qfrc_spring[spring_dof]
        assert spring_force == pytest.approx(200.0 * compression, rel=1e-9)
        travel_b, force_b = _close_slowly(plant, voltage=3.0, until_force=8.0)
    assert _slope(travel_a, force_a, 2.0, 14.0) == pytest.approx(1000.0, rel=0.02)
    assert _slope(travel_b, force_b, 4.0, 7.5) == pytest.approx(200.0, rel=0.02)


def test_swap_object_mid_run_changes_spring_and_travel():
    with Plant.make(object="nominal", motor="native") as plant:
        plant.voltage = 3.0
        plant.step(2000)
        plant.swap_object("hard")
        assert plant.stiffness == OBJECTS["hard"].stiffness
        assert plant.config.object.name == "hard"
        with pytest.raises(ValueError, match="sponge"):
            plant.swap_object("sponge")


def test_same_inputs_give_bit_identical_trajectories():
    runs = [run_open_loop(voltage=_voltage_profile, duration=0.5, object="soft",
                          motor="callback") for _ in range(2)]
    for field in ("t", "current", "jaw_position", "jaw_velocity", "rotor_angle",
                  "contact_force"):
        assert np.array_equal(getattr(runs[0], field), getattr(runs[1], field)), field


def test_encoder_is_rotor_angle_of_the_screw():
    """Encoder = gear·travel, sampled like every sensor at the start of the step."""
    traj = run_open_loop(voltage=12.0, duration=0.3, object="nominal", motor="native")
    assert traj.rotor_angle[0] == 0.0
    assert np.allclose(traj.rotor_angle[1:], DEFAULT_DRIVE.gear * traj.jaw_position[:-1],
                       rtol=1e-12, atol=1e-15)


#: s: docs/physics.md, "every object reaches the 10 N command within 1.4 s of closing from the open
#: gap". Measured at 24 V from rest at the 5 mm gap: soft 1.196 s, nominal 0.328 s, hard
#: 0.160 s, sponge 0.493 s.
GRIP_TIME = 1.4


@pytest.mark.parametrize("name", list(OBJECTS))
def test_every_object_gripped_to_ten_newtons_within_1_4_s_from_the_open_gap(name):
    with Plant.make(object=name, motor="callback") as plant:
        # At rest at the grip cycle's open gap: OPEN_POSITION short of the object's face.
        jaw = int(plant.model.joint(NAMES.carriage).qposadr[0])
        plant.data.qpos[jaw] = plant.contact_travel - OPEN_POSITION
        mujoco.mj_forward(plant.model, plant.data)
        assert plant.contact_force == 0.0 and plant.current == 0.0
        start = plant.time
        plant.voltage = DEFAULT_DRIVE.supply_voltage
        while plant.contact_force < GripCycle().force_command:
            plant.step()
            assert plant.time - start <= GRIP_TIME


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"object": "sofft"}, "did you mean 'soft'"),
        ({"object": "nominal", "motor": "nativ"}, "did you mean 'native'"),
        ({"object": "nominal", "current_update": "exactly"}, "did you mean 'exact'"),
    ],
)
def test_bad_names_are_reported_with_suggestion(kwargs, message):
    with pytest.raises(ValueError, match=message):
        with Plant.make(**kwargs) as plant:
            plant.step()


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda p: p.set_stiffness(-5.0), "stiffness must be finite and > 0"),
        (lambda p: p.set_stiffness(float("nan")), "stiffness must be finite and > 0"),
        (lambda p: record(p, voltage=30.0, duration=0.1), "within ±24.0 V"),
        (lambda p: record(p, voltage=1.0, duration=0.0), "duration must be"),
        (lambda p: record(p, voltage=np.zeros(3), duration=0.1), "one value per physics step"),
    ],
)
def test_bad_plant_arguments_are_reported(call, message):
    with Plant.make(object="nominal", motor="native") as plant:
        with pytest.raises(ValueError, match=message):
            call(plant)


def test_stepping_callback_plant_outside_with_is_refused():
    plant = Plant.make(object="nominal", motor="callback")
    with pytest.raises(RuntimeError, match="motor callback is not installed"):
        plant.step()
