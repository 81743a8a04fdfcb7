"""The plant file (issue 14 item 1): format, validation, the step rule, the servo derivation,
examples/paper.toml as the default plant, and examples/gearmotor.toml tuning end to end."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os

import mujoco
import numpy as np
import pytest

from pso_mujoco.cli import main
from pso_mujoco.control import ControllerConfig
from pso_mujoco.control.sensors import SensorModel
from pso_mujoco.control.servo import inner_loop_gains, servo_gains
from pso_mujoco.evaluate.batch import BatchEvaluator
from pso_mujoco.evaluate.online import InStepEvaluator
from pso_mujoco.job import JobConfig
from pso_mujoco.model import plantfile
from pso_mujoco.model.params import (
    DEFAULT_DRIVE,
    DEFAULT_SIM,
    TABLE_I,
    MotorParams,
    ServoParams,
    SimParams,
    _pad_damping,
)
from pso_mujoco.model.plant import Plant
from pso_mujoco.model.plantfile import (
    CONTROL_PERIOD,
    SENSOR_FIELDS,
    PlantSpec,
    automatic_timestep,
    load_plant,
    timestep_problem,
)
from pso_mujoco.model.scene import SceneConfig, load_model

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PAPER = os.path.join(ROOT, "examples", "paper.toml")
GEARMOTOR = os.path.join(ROOT, "examples", "gearmotor.toml")

#: The motor the issue tried: R 1.2 Ω, L 2 mH, Km = Kb = 0.05, Table I's B and J.
ISSUE_MOTOR = dataclasses.replace(TABLE_I, resistance=1.2, inductance=2e-3,
                                  torque_constant=0.05, back_emf_constant=0.05)

MOTOR = """[motor]
resistance = "2 ohm"
inductance = "30 mH"
torque_constant = "0.1 N*m/A"
back_emf_constant = "0.1 V*s/rad"
viscous_friction = "0.2 N*m*s/rad"
rotor_inertia = "2e-5 kg*m^2"
"""
DRIVE = """[drive]
lead = "50 mm"
supply_voltage = "24 V"
"""


def _model_bytes(model: mujoco.MjModel) -> bytes:
    buffer = np.zeros(mujoco.mj_sizeModel(model), dtype=np.uint8)
    mujoco.mj_saveModel(model, None, buffer)
    return buffer.tobytes()


def _write(tmp_path, text: str) -> str:
    path = tmp_path / "plant.toml"
    path.write_text(text)
    return str(path)


# --- examples/paper.toml is today's plant --------------------------------------------------
@pytest.mark.parametrize("motor", ["callback", "native"])
def test_paper_toml_compiles_to_exactly_the_default_model(motor):
    spec = load_plant(PAPER)
    assert (spec.motor, spec.drive, spec.sim) == (TABLE_I, DEFAULT_DRIVE, DEFAULT_SIM)
    assert (spec.sensors, spec.objects) == ((), ())
    for obj in ("soft", "sponge"):
        default = load_model(SceneConfig.make(object=obj, motor=motor))
        from_file = load_model(SceneConfig.make(object=obj, motor=motor, **spec.scene_options()))
        assert _model_bytes(from_file) == _model_bytes(default)


def test_no_plant_is_the_default_plant_and_controller():
    spec = PlantSpec()
    assert (spec.motor, spec.drive, spec.sim) == (TABLE_I, DEFAULT_DRIVE, DEFAULT_SIM)
    assert ControllerConfig.for_plant(TABLE_I, DEFAULT_DRIVE) == ControllerConfig()
    assert automatic_timestep(TABLE_I) == DEFAULT_SIM.timestep  # the rule gives 0.5 ms
    config = JobConfig(object="soft")
    assert config.resolved_plant == PlantSpec() and config.resolved_sensors == SensorModel()
    assert CONTROL_PERIOD == ControllerConfig().control_period


# --- the format ----------------------------------------------------------------------------
def test_units_convert_exactly(tmp_path):
    path = _write(tmp_path, """
[motor]
resistance = "2 Ω"
inductance = "30 mH"
torque_constant = "60 mN·m/A"
back_emf_constant = "6.283185307179586 V/krpm"
viscous_friction = "20 uN*m*s/rad"
rotor_inertia = "600 g·cm²"
[drive]
lead = "8 mm/rev"
supply_voltage = "12 V"
[simulation]
timestep = "500 us"
[sensors]
force_noise = "30 mN"
force_cutoff = "0.2 kHz"
encoder_counts = 1024
[objects.foam]
stiffness = "0.4 N/mm"
max_compression = "60 mm"
damping = "3 N*s/m"
""")
    spec = load_plant(path)
    m = spec.motor
    assert (m.resistance, m.inductance, m.torque_constant, m.viscous_friction,
            m.rotor_inertia) == (2.0, 0.03, 0.06, 2e-5, 6e-5)
    assert m.back_emf_constant == pytest.approx(0.06, rel=1e-15)  # 6.28 V per 1000 rpm
    assert (spec.drive.lead, spec.drive.supply_voltage, spec.sim.timestep) == (0.008, 12.0, 5e-4)
    assert SensorModel(**spec.sensor_settings()) == SensorModel.realistic()
    foam = spec.object("foam")
    assert (foam.kind, foam.stiffness, foam.max_compression, foam.damping) == (
        "spring", 400.0, 0.06, 3.0)


def test_sensor_fields_are_the_sensor_models():
    assert set(SENSOR_FIELDS) == {f.name for f in dataclasses.fields(SensorModel)}


@pytest.mark.parametrize(("text", "key", "message"), [
    (MOTOR.replace("inductance", "inductanse") + DRIVE, "motor.inductanse",
     "expected one of motor.resistance, motor.inductance,"),
    (MOTOR + DRIVE + "[moter]\n", "'moter'", "did you mean 'motor'?"),
    (MOTOR.replace('"2 ohm"', "2.0") + DRIVE, "motor.resistance",
     'expected a string with its unit, e.g. "1 ohm" (units: ohm, mohm, kohm), got 2.0'),
    (MOTOR.replace("30 mH", "30 mh") + DRIVE, "motor.inductance",
     "unknown unit 'mh': expected one of H, mH, uH; did you mean 'mH'?"),
    (MOTOR + DRIVE.replace("50 mm", "50 V"), "drive.lead", "unknown unit 'V': expected one of m"),
    (MOTOR.replace("30 mH", "30") + DRIVE, "motor.inductance",
     "has no unit: give one of H, mH, uH"),
    (MOTOR.replace('"2 ohm"', '"-2 ohm"') + DRIVE, "motor.resistance", "must be > 0, got '-2 ohm'"),
    (MOTOR.replace('"2 ohm"', '"nan ohm"') + DRIVE, "motor.resistance",
     "expected a number and its unit"),
    (MOTOR.replace('inductance = "30 mH"\n', "") + DRIVE, "motor.inductance",
     "missing: [motor] needs resistance, inductance, torque_constant, back_emf_constant, "
     "viscous_friction, rotor_inertia (this one in H, mH or uH)"),
    (MOTOR, "[drive]", "missing: a plant file needs [motor] and [drive]"),
    (MOTOR + DRIVE + 'current_limit = "3 V"\n', "drive.current_limit", "unknown unit 'V'"),
    (MOTOR + DRIVE + "[sensors]\nencoder_counts = 10.5\n", "sensors.encoder_counts",
     "expected a whole number"),
    (MOTOR + DRIVE + '[sensors]\nforce_noise = "-1 N"\n', "sensors.force_noise", "must be >= 0"),
    (MOTOR + DRIVE + '[simulation]\nintegrator = "rk4"\n', "simulation.integrator",
     "unknown value 'rk4': expected one of euler, implicitfast, implicit"),
    (MOTOR + DRIVE + '[simulation]\ncontact = "implict"\n', "simulation.contact",
     "unknown value 'implict': expected one of soft, implicit"),
    (MOTOR + DRIVE + '[simulation]\nintegrator = "implicitfast"\ncontact = "implicit"\n',
     "simulation.contact", "'implicit' runs MuJoCo's discrete integrator in place of Euler"),
    (MOTOR + DRIVE + '[simulation]\ntimestep = "0.3 ms"\n', "simulation.timestep",
     "does not divide the 1 ms control period"),
    (MOTOR.replace("30 mH", "2 mH") + DRIVE + '[simulation]\ntimestep = "0.5 ms"\n',
     "simulation.timestep", "0.5 ms is 2 steps per electrical time constant L/R = 1 ms; the "
     "step rule needs at least 30"),
    (MOTOR + DRIVE + '[objects.soft]\nstiffness = "1 N/m"\nmax_compression = "1 mm"\n',
     "objects.soft", "the name 'soft' is built in"),
    (MOTOR + DRIVE + '[objects.foam]\nstiffness = "1 N/m"\nmax_compression = "200 mm"\n',
     "objects.foam.max_compression", "must be > 0 and at most 90 mm"),
    (MOTOR + DRIVE + '[objects.foam]\nstiffness = "1 N/m"\n', "objects.foam.max_compression",
     "missing: [objects.foam] needs stiffness, max_compression"),
    (MOTOR + DRIVE + "[objects.foam]\nstiffnes = 1\n", "objects.foam.stiffnes",
     "did you mean 'objects.foam.stiffness'?"),
    (MOTOR + "[drive\n", "not valid TOML", "line"),
])
def test_a_bad_file_is_one_line_naming_the_file_and_key(tmp_path, text, key, message):
    path = _write(tmp_path, text)
    with pytest.raises(ValueError) as caught:
        load_plant(path)
    text = str(caught.value)
    assert "\n" not in text
    assert text.startswith(f"plant file {path}: ")
    assert key in text and message in text, text


def test_the_simulation_contact_key_sets_the_interface(tmp_path):
    """[simulation] contact (issue 23): left out, scene.resolve_contact's rule (the implicit
    interface on the paper's plant, Euler where an integrator is named); "soft" puts
    rounds 1-2's Euler contact back, in the scene of every evaluator."""
    default = load_plant(_write(tmp_path, MOTOR + DRIVE))
    assert default.contact is None
    assert SceneConfig.make(**default.scene_options()).contact == "implicit"
    soft = load_plant(_write(tmp_path, MOTOR + DRIVE + '[simulation]\ncontact = "soft"\n'))
    assert soft.contact == "soft"
    model = load_model(SceneConfig.make(**soft.scene_options()))
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert BatchEvaluator(plant=soft).scene.contact == "soft"
    with Plant.make(**soft.scene_options()) as plant:
        assert plant.model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    named = load_plant(_write(tmp_path, MOTOR + DRIVE + '[simulation]\nintegrator = '
                                                         '"implicitfast"\n'))
    assert SceneConfig.make(**named.scene_options()).contact == "soft"


def test_a_missing_file_is_one_line(tmp_path):
    with pytest.raises(ValueError, match=r"plant file .*nope.toml: cannot read it: No such file"):
        load_plant(tmp_path / "nope.toml")


# --- the step rule -------------------------------------------------------------------------
def test_the_step_rule_picks_a_whole_fraction_of_the_control_period():
    assert automatic_timestep(TABLE_I) == 5e-4  # L/R 15 ms: 1 ms/2
    assert automatic_timestep(ISSUE_MOTOR) == 1e-3 / 18  # L/R 1.67 ms: 55.6 µs
    assert load_plant(GEARMOTOR).sim.timestep == 1e-3 / 12  # L/R 2.5 ms, no timestep given
    assert timestep_problem(5e-4, TABLE_I) is None
    problem = timestep_problem(5e-4, ISSUE_MOTOR)
    assert "3.33 steps per electrical time constant" in problem
    assert "at most 55.56 us" in problem and "1 ms/18" in problem
    assert PlantSpec(motor=ISSUE_MOTOR).sim == SimParams(timestep=1e-3 / 18, integrator="euler")
    with pytest.raises(ValueError, match="PlantSpec.sim.timestep: 0.5 ms is 3.33 steps"):
        PlantSpec(motor=ISSUE_MOTOR, sim=DEFAULT_SIM)


# --- the servo follows the motor (the design itself: tests/test_servo.py) -------------------
def test_the_paper_plant_keeps_its_servo_and_others_are_placed():
    assert servo_gains(TABLE_I) == inner_loop_gains()  # 60 rad/s, ζ 0.8, reduced model
    assert servo_gains(TABLE_I, DEFAULT_DRIVE) == (ControllerConfig().kp, ControllerConfig().kd)
    # Issue 14's motor, and the two issue 21 found refused (poles too close, complex): placed.
    close = MotorParams(3.0, 4.5e-3, 0.05, 0.05, 4e-6, 6e-6)  # L/R 1.5 ms, 7 ms mechanical
    complex_poles = MotorParams(1.0, 10e-3, 0.1, 0.1, 1e-6, 1e-5)
    for motor in (ISSUE_MOTOR, close, complex_poles):
        kp, kd = servo_gains(motor)
        assert kp > 0 and math.isfinite(kd)
    with pytest.raises(ValueError, match=r"servo: a bandwidth of 2000 rad/s is more than the "
                                         r"1000 Hz control rate supports"):
        servo_gains(TABLE_I, servo=ServoParams(bandwidth=2000.0))


def test_evaluators_build_the_controller_from_the_plant():
    spec = load_plant(GEARMOTOR)
    expected = ControllerConfig.for_plant(spec.motor, spec.drive)
    assert (expected.kp, expected.kd) == servo_gains(spec.motor, spec.drive)
    assert (expected.kp, expected.kd) != (ControllerConfig().kp, ControllerConfig().kd)
    plant = Plant.make(object=spec.object("foam"), **spec.scene_options())
    assert plant.timestep == spec.sim.timestep
    assert InStepEvaluator(plant=plant).controller_config == expected
    batch = BatchEvaluator(object="foam", plant=spec)  # the plant file's object, by name
    assert batch.object == spec.object("foam")
    assert batch.controller_config == expected
    assert batch.model.opt.timestep == spec.sim.timestep
    with pytest.raises(ValueError, match="not both"):
        BatchEvaluator(object="soft", plant=spec, drive=spec.drive)


# --- the job, the command line, the environment --------------------------------------------
def test_job_config_takes_a_plant_file(tmp_path):
    config = JobConfig(object="foam", plant=load_plant(GEARMOTOR), change_to="soft", change_at=1,
                       iterations=1)
    assert config.resolved_object.stiffness == 400.0
    assert config.resolved_object.damping == _pad_damping(400.0)
    assert config.resolved_plant == load_plant(GEARMOTOR)
    path = _write(tmp_path, MOTOR + DRIVE + '[sensors]\nforce_noise = "0.03 N"\n')
    assert JobConfig(plant=load_plant(path)).resolved_sensors == SensorModel(force_noise=0.03)
    with pytest.raises(ValueError, match=r"\[sensors\]; give sensors there or here"):
        JobConfig(plant=load_plant(path), sensors=SensorModel.realistic())
    bad = _write(tmp_path, MOTOR + DRIVE + '[servo]\nbandwidth = "2 kHz"\n')
    with pytest.raises(ValueError, match=r"^plant file .*plant.toml: servo: a bandwidth of "
                                         r"1.257e\+04 rad/s is more than"):
        JobConfig(plant=load_plant(bad))
    # plant= is one type below the boundary: a path is read once, where it is given
    with pytest.raises(TypeError, match=r"plant must be a PlantSpec or None, got str .*"
                                        r"pso_mujoco.load_plant\(path\)"):
        JobConfig(plant=GEARMOTOR)
    assert plantfile.plant_spec(GEARMOTOR) == load_plant(GEARMOTOR)
    assert plantfile.plant_spec(None) == PlantSpec()
    spec = load_plant(GEARMOTOR)
    assert plantfile.plant_spec(spec) is spec
    with pytest.raises(TypeError, match="got int"):
        plantfile.plant_spec(3)


@pytest.mark.parametrize(("edit", "message"), [
    (lambda text: text.replace("inductance", "inductanse"), "did you mean 'motor.inductance'?"),
    (lambda text: text + '[servo]\nbandwidth = "700 rad/s"\n',
     ": servo: a bandwidth of 700 rad/s is more than the 1000 Hz control rate supports"),
])
def test_grip_with_a_bad_plant_file_exits_2_with_one_line(tmp_path, capsys, edit, message):
    path = _write(tmp_path, edit(MOTOR + DRIVE))
    out = tmp_path / "out"
    code = main(["--plant", path, "--out", str(out), "--no-video"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("grip.py: error: argument --plant: ")
    assert f"plant file {path}" in err and message in err
    assert not out.exists(), "nothing ran, nothing written"


def test_grip_knows_a_plant_files_objects(capsys, tmp_path):
    assert main(["--object", "foam", "--out", str(tmp_path), "--no-video"]) == 2
    assert "unknown object 'foam'" in capsys.readouterr().err
    assert main(["--plant", GEARMOTOR, "--object", "fome", "--out", str(tmp_path),
                 "--no-video"]) == 2
    assert "expected one of soft, nominal, hard, sponge, gel, foam; did you mean 'foam'?" in (
        capsys.readouterr().err)


def test_env_load_takes_a_plant():
    from pso_mujoco.env import load

    spec = load_plant(GEARMOTOR)
    env = load(plant=GEARMOTOR, object="foam", action="voltage", random=0)
    try:
        physics = env.physics
        assert physics.model.opt.timestep == spec.sim.timestep
        assert physics.model.jnt_stiffness[physics.model.joint("object/spring").id] == 400.0
        env.reset()
        env.step(np.array([24.0]))
    finally:
        env.close()
    with pytest.raises(ValueError, match=r"sets \[sensors\], which the environment does not"):
        load(plant=PlantSpec(sensors=(("force_noise", 0.03),)))


def test_gearmotor_tunes_and_grips_end_to_end(tmp_path, capsys):
    # The brief's command: grip.py --plant examples/gearmotor.toml --object soft
    # --iterations 2 --particles 3 --no-video.
    code = main(["--plant", GEARMOTOR, "--object", "soft", "--iterations", "2",
                 "--particles", "3", "--no-video", "--out", str(tmp_path)])
    assert code == 0, capsys.readouterr().err
    with open(tmp_path / "soft.json") as handle:
        data = json.load(handle)
    spec = load_plant(GEARMOTOR)
    assert data["plant"] == {"file": GEARMOTOR, "timestep_s": spec.sim.timestep,
                             "servo_kp_V_per_rad": servo_gains(spec.motor, spec.drive)[0],
                             "servo_kd_V_s_per_rad": servo_gains(spec.motor, spec.drive)[1],
                             "current_limit_A": None, "thermal": None, "screw": None}
    assert data["learning"]["force_limit_trips"] == 0
    assert all(math.isfinite(v) for v in data["best_ise_per_iteration"])
    final = data["final"]
    assert final["settle_time_s"] is not None and final["steady_state_error_N"] < 0.2
    with open(tmp_path / "soft.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    t = np.array([float(r["time_s"]) for r in rows])
    force = np.array([float(r["force_N"]) for r in rows])
    last = t >= t[-1] - 0.5  # the last half second of the 2 s hold: converged on 10 N
    assert abs(np.mean(force[last]) - 10.0) < 0.2 and np.std(force[last]) < 0.1


def test_the_plant_file_and_the_fit_import_no_mujoco():
    # grip.py reads --plant before it chooses MUJOCO_GL; the identification is pure numerics.
    import subprocess
    import sys

    code = ("import sys, pso_mujoco.model.plantfile, pso_mujoco.model.identify\n"
            "print([m for m in sys.modules if m == 'mujoco' or m.startswith('mujoco.')])")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True, cwd=ROOT)
    assert done.stdout.strip() == "[]"


def test_the_summary_says_which_hardware_realism_the_plant_turns_on(tmp_path, capsys):
    from pso_mujoco.model.native import screw as native_screw

    realism = os.path.join(ROOT, "examples", "realism")
    plant = tmp_path / "all.toml"
    heating = open(os.path.join(realism, "heating.toml")).read()
    plant.write_text(heating.replace('supply_voltage = "24 V"               '
                                     '# docs/physics.md, "Design choices"',
                                     'supply_voltage = "24 V"\ncurrent_limit = "5 A"')
                     + '\n[screw]\nfriction_coefficient = 0.15\nmean_diameter = "12 mm"\n'
                       'backlash = "0.2 mm"\n')
    code = main(["--plant", str(plant), "--object", "nominal", "--iterations", "1",
                 "--particles", "2", "--no-video", "--out", str(tmp_path)])
    assert code == 0, capsys.readouterr().err
    with open(tmp_path / "nominal.json") as handle:
        summary = json.load(handle)["plant"]
    spec = load_plant(plant)
    assert summary["current_limit_A"] == 5.0
    assert summary["thermal"] == {"thermal_resistance_K_per_W": 6.6,
                                  "thermal_capacitance_J_per_K": 22.0,
                                  "temperature_coefficient_per_K": 0.00393,
                                  "ambient_temperature_C": 25.0}
    assert summary["screw"] == {"coulomb_friction_N": 0.0, "viscous_friction_N_s_per_m": 0.0,
                                "forward_efficiency": spec.screw.forward_efficiency,
                                "back_efficiency": spec.screw.back_efficiency,
                                "self_locking": False, "backlash_m": 0.0002,
                                "code": "c" if native_screw.unavailable_reason() is None
                                else "python"}
