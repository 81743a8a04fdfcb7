"""Issue 21, item 5: the rest of the seams. The time-optimal baseline and the floor take the
plant file's motor and drive; a plant file's own objects are scenarios of the study runner
(``--scenarios FILE.toml:foam``); the identification writes its plant file with the reader's
own format definition and reads back what it wrote."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from pso_mujoco.control.baselines import TimeOptimal
from pso_mujoco.control.userlaw import resolve_controller as controller
from pso_mujoco.evaluate.metrics import speed_limited_floor
from pso_mujoco.model import plantfile
from pso_mujoco.model.identify import Rig, fit
from pso_mujoco.model.params import TABLE_I
from pso_mujoco.model.plantfile import MOTOR_KEYS, format_key, load_plant, parse_plant
from pso_mujoco.studies.engine import StudyError, validate
from pso_mujoco.studies.grid import Grid, Study, expand
from pso_mujoco.studies.run import simulate

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GEARMOTOR = os.path.join(ROOT, "examples", "gearmotor.toml")


def _grid(scenarios, **extra):
    return Study(name="s", grids=(Grid(scenarios=scenarios, tuners=(),
                                       controllers=("time-optimal",), seeds=(0,),
                                       iterations=2, particles=3, fixed_cycles=1,
                                       **extra),))


def test_the_time_optimal_baseline_takes_the_plants_motor():
    spec = load_plant(GEARMOTOR)
    c = controller("time-optimal")
    assert c.law_for(TABLE_I) == c.law == TimeOptimal()
    assert c.law_for(spec.motor) == TimeOptimal(motor=spec.motor)


def test_a_plant_files_object_is_a_scenario_on_that_plant():
    (run,) = expand(_grid((f"{GEARMOTOR}:foam",)))
    spec = load_plant(GEARMOTOR)
    assert run.plant_file == GEARMOTOR and run.plant_text == open(GEARMOTOR).read()
    assert run.scenario.first_object == spec.object("foam") == run.scenario.final_object
    assert run.scenario.as_dict()["own_object"]["stiffness"] == 400.0
    (builtin,) = expand(_grid(("nominal",)))
    assert "own_object" not in builtin.scenario.as_dict()  # the built-ins' keys unchanged
    result = simulate(run)["metrics"]
    floor = speed_limited_floor(stiffness=400.0, band=2.0,
                                jaw_speed=spec.drive.jaw_speed(spec.motor))
    assert result["floor"] == pytest.approx(floor, rel=1e-12)  # the plant's motor and drive
    # the time-optimal reference on the plant's own motor comes close to that floor
    assert 0.8 < result["final_ise_over_floor"] < 1.2 and math.isfinite(result["final_ise"])


@pytest.mark.parametrize(("scenarios", "extra", "message"), [
    ((f"{GEARMOTOR}:fom",), {}, "did you mean 'foam'"),
    (("nope.toml:foam",), {}, "plant file nope.toml: cannot read it"),
    ((f"{GEARMOTOR}:foam",), {"plant_file": os.path.join(ROOT, "examples", "paper.toml")},
     "is on the plant file .*gearmotor.toml; the grid's plant file is .*paper.toml"),
    ((f"{GEARMOTOR}:foam",), {"plant": "toy"}, "is for the MuJoCo plant"),
    # one registry of plants (evaluate.protocol.PLANTS): the paper's is known, not a grid's
    (("nominal",), {"plant": "paper"}, "the paper plant runs in the paper's reproduction"),
    (("nominal",), {"plant": "papr"}, "did you mean 'paper'"),
])
def test_bad_plant_scenarios_are_one_line(scenarios, extra, message):
    with pytest.raises(StudyError, match=message):
        validate(_grid(scenarios, **extra), out=None)


def test_every_dimensional_key_is_written_as_it_is_read():
    """format_key: the reader's own units, so that a writer's value comes back exactly."""
    base = open(GEARMOTOR).read()
    for table, key, value in (
            ("motor", "resistance", 2.0123456789012345), ("motor", "inductance", 5.1234567e-3),
            ("motor", "rotor_inertia", 6.0123456789e-3), ("drive", "lead", 0.0081234567891),
            ("drive", "supply_voltage", 23.456789012345), ("rig", "moving_mass", 0.123456789),
            ("rig", "stroke", 0.0923456789), ("rig", "force_band", 1.23456789012),
            ("servo", "bandwidth", 12.3456789012), ("servo", "damping_ratio", 0.7654321)):
        line = format_key(table, key, value)
        spec = parse_plant(_set(base, table, key, line), source="f.toml")
        got = {"motor": spec.motor, "drive": spec.drive, "rig": spec.rig,
               "servo": spec.servo}[table]
        assert getattr(got, key) == value, line
    with pytest.raises(ValueError, match="did you mean 'motor.inductance'"):
        format_key("motor", "inductanse", 1.0)


def _set(text: str, table: str, key: str, line: str) -> str:
    lines = [ln for ln in text.splitlines() if not ln.startswith(f"{key} =")]
    if f"[{table}]" not in lines:
        lines.append(f"[{table}]")
    at = lines.index(f"[{table}]") + 1
    lines.insert(at, line)
    return "\n".join(lines) + "\n"


def test_the_identification_writes_the_keys_it_knows_and_reads_them_back(tmp_path):
    from pso_mujoco.evaluate.recording import record_log

    spec = load_plant(GEARMOTOR)
    log = record_log(plant=spec, contact=False, noise=False, rng=np.random.default_rng(0))
    result = fit(log, Rig(lead=spec.drive.lead, moving_mass=0.1), tie_km_to_kb=True)
    text = result.plant_toml(drive=spec.drive)
    back = parse_plant(text, source="identified.toml")
    for name in MOTOR_KEYS:  # bit for bit: the reader's units, the floats' repr
        assert getattr(back.motor, name) == result.estimates[name].value, name
    assert back.drive == spec.drive
    assert back.rig.moving_mass == 0.1 and "[rig]" in text
    assert "moving_mass = \"0.1 kg\"" in text
    assert plantfile.si_unit("motor", "inductance") == "H"


def test_the_plant_file_format_has_one_writer():
    """plantfile.format_plant writes what the reader reads (identify.py writes with it);
    a table or key the reader does not know is refused when written, not when read."""
    spec = load_plant(GEARMOTOR)
    text = plantfile.format_plant(
        [("motor", [(name, getattr(spec.motor, name), "a comment") for name in MOTOR_KEYS]),
         ("drive", [("lead", spec.drive.lead, None),
                    ("supply_voltage", spec.drive.supply_voltage, "given")])],
        description="written", comments=("a header",))
    assert text.startswith("# a header\n\ndescription = \"written\"\n\n[motor]\n")
    back = parse_plant(text, source="written.toml")
    assert back.motor == spec.motor and back.drive == spec.drive
    with pytest.raises(ValueError, match="unknown table 'motr'"):
        plantfile.format_plant([("motr", [])])
    with pytest.raises(ValueError, match="unknown key 'motor.resistence'"):
        plantfile.format_plant([("motor", [("resistence", 1.0, None)])])
