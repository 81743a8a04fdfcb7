"""The whole rig in the plant file (issue 21, item 2): [rig]'s keys, units, ranges and
"did you mean", the paper's defaults, and each key reaching the model, the controller and
the job."""

from __future__ import annotations

import os

import mujoco
import pytest

from pso_mujoco.control import ControllerConfig
from pso_mujoco.job import JobConfig
from pso_mujoco.model.params import LOAD_CELL_RATING_N, PAPER_RIG, RigParams
from pso_mujoco.model.plant import Plant
from pso_mujoco.model.plantfile import PlantSpec, load_plant, parse_plant

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMALL = open(os.path.join(ROOT, "examples", "small12v.toml")).read()


def _rig(text: str) -> PlantSpec:
    return parse_plant(SMALL + "[rig]\n" + text, source="r.toml")


def test_the_paper_rig_is_the_default_written_out():
    spec = load_plant(os.path.join(ROOT, "examples", "paper.toml"))
    assert spec.rig == PAPER_RIG == RigParams() == PlantSpec().rig
    assert PAPER_RIG.force_limit == LOAD_CELL_RATING_N == ControllerConfig().force_limit
    assert PAPER_RIG.control_period == ControllerConfig().control_period
    assert ControllerConfig.for_spec(spec) == ControllerConfig() == ControllerConfig.for_spec(
        PlantSpec())
    assert spec.scene_options().keys() == PlantSpec().scene_options().keys()


def test_every_rig_key_reaches_the_model_controller_and_job():
    spec = _rig('moving_mass = "250 g"\nstroke = "60 mm"\nload_cell_rating = "50 kgf"\n'
                'safety_factor = 2\ncontrol_rate = "2 kHz"\nforce_command = "20 N"\n'
                'force_band = "1.5 N"\n')
    rig = spec.rig
    assert (rig.moving_mass, rig.stroke, rig.control_rate) == (0.25, 0.06, 2000.0)
    assert rig.force_limit == pytest.approx(50 * 9.80665 / 2)
    plant = Plant.make(object="soft", **spec.scene_options())
    carriage = plant.model.body("gripper/carriage").id
    assert plant.model.body_mass[carriage] == pytest.approx(0.25)
    assert tuple(plant.model.joint("gripper/carriage").range) == pytest.approx((0.0, 0.06))
    # the step rule divides the 0.5 ms period: L/R 0.667 ms needs 1 ms/45 at 1 kHz, 0.5 ms/23
    assert spec.sim.timestep == pytest.approx(0.5e-3 / 23)
    config = ControllerConfig.for_spec(spec)
    assert (config.control_period, config.force_limit) == (0.5e-3, rig.force_limit)
    assert (config.error_upper, config.error_lower) == (1.5, -1.5)
    # the servo is designed for the rig's rate and moving mass: not the 1 kHz, 0.1 kg one
    assert config.kp != ControllerConfig.for_spec(parse_plant(SMALL, source="s.toml")).kp
    job = JobConfig(plant=spec, object="firm")
    assert job.force == 20.0
    assert JobConfig(plant=spec, object="firm", force=12.0).force == 12.0
    with pytest.raises(ValueError, match=r"^force: expected a force > 0 N and below the force "
                                         r"limit 245.2 N \(.*\), got 300"):
        JobConfig(plant=spec, object="firm", force=300.0)


def test_the_grip_runs_on_a_changed_rig():
    spec = _rig('moving_mass = "250 g"\ncontrol_rate = "2 kHz"\nforce_command = "15 N"\n')
    from pso_mujoco.job import run_job

    result = run_job(JobConfig(plant=spec, object="firm", iterations=1, particles=2,
                               final_hold=0.3))
    assert sum(r.trips + r.failures for r in result.reports) == 0
    assert abs(result.final.force[-1] - 15.0) < 2.0  # held at the rig's command, in the band


@pytest.mark.parametrize(("text", "message"), [
    ('load_cel_rating = "100 N"\n', "did you mean 'rig.load_cell_rating'"),
    ('moving_mass = "0.1 kgs"\n', "rig.moving_mass: unknown unit 'kgs'"),
    ('moving_mass = "0.1"\n', "has no unit: give one of kg, g"),
    ('moving_mass = "-1 kg"\n', "rig.moving_mass: must be > 0"),
    ('stroke = "120 mm"\n', r"rig.stroke: must be > 0 and at most 100 mm"),
    ('stroke = "12 mm"\n', "rig.stroke: must be at least 15 mm"),
    ("safety_factor = 0.5\n", r"rig.safety_factor: must be >= 1"),
    ('control_rate = "5 Hz"\n', r"rig.control_rate: must be in \[10 Hz, 100 kHz\]"),
    ('force_band = "12 N"\n', r"rig.force_band: must be below the force command \(10 N\)"),
    ('load_cell_rating = "5 N"\n', "rig.force_command: must be below the force limit"),
    ('stroke = "35 mm"\n', r"objects.firm.max_compression: must be at most the stroke less"),
])
def test_bad_rig_values_are_one_line_naming_the_key(text, message):
    with pytest.raises(ValueError, match=message) as error:
        _rig(text)
    assert "\n" not in str(error.value) and str(error.value).startswith("plant file r.toml: ")


def test_the_moving_mass_reaches_the_compiled_model_exactly_only_when_given():
    default = Plant.make(object="soft").model
    same = Plant.make(object="soft", **_rig('moving_mass = "0.1 kg"\n').scene_options()).model
    assert default.body_mass.tobytes() == same.body_mass.tobytes()
    assert mujoco.mj_sizeModel(default) == mujoco.mj_sizeModel(same)


def test_grip_checks_the_force_against_the_plants_force_limit(tmp_path):
    from pso_mujoco.cli import _job_config, parse
    from pso_mujoco.cliargs import UsageError

    def config(argv):  # JobConfig checks the force, the command line names the flag
        return _job_config(parse(argv))

    path = tmp_path / "big.toml"
    path.write_text(SMALL + '[rig]\nload_cell_rating = "50 kgf"\nsafety_factor = 2\n')
    assert config(["--plant", str(path), "--object", "firm", "--force", "200"]).force == 200.0
    with pytest.raises(UsageError, match=r"^argument --force: expected a force > 0 N and below "
                       r"the force limit 245.2 N \(the load-cell rating 490.3 N over the "
                       r"safety factor 2\), got 300.0$"):
        config(["--plant", str(path), "--object", "firm", "--force", "300"])
    assert parse(["--plant", str(path), "--object", "firm"]).force is None  # the rig's 10 N
