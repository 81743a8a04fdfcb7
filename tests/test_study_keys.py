"""What a study run is keyed and seeded on (pso_mujoco/studies/grid.py's docstring).

* **The key.** Every field of :class:`RunConfig`, of its :class:`Scenario` and of its
  controller's definition changes the run key: the fields are iterated from the dataclasses,
  so a field added later without a place in the key (or in the table below) fails here. A
  field left out of the key would make a resumed sweep reuse another run's result.
* **The seed streams.** A run's three Generators (plant noise, faults, tuner) come from its
  seed and scenario only: they differ from one another, between scenarios and between
  seeds, and are the same for the runs of one seed and scenario (paired runs).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from pso_mujoco.control.controller import CONTROLLERS, ControllerPreset
from pso_mujoco.control.types import ImpedanceParams
from pso_mujoco.control.userlaw import Law, Param
from pso_mujoco.model.params import object_params
from pso_mujoco.studies import grid, run
from pso_mujoco.studies.grid import RunConfig
from pso_mujoco.studies.scenarios import SCENARIOS, Scenario
from pso_mujoco.tune.tuners import TUNERS

ROOT = Path(__file__).resolve().parents[1]
GEARMOTOR = ROOT / "examples" / "gearmotor.toml"


def _base(*, plant_file: bool) -> RunConfig:
    extra = ({"plant_file": "examples/gearmotor.toml", "plant_text": GEARMOTOR.read_text()}
             if plant_file else {})
    return RunConfig(scenario=SCENARIOS["nominal"], tuner="pso", controller="hybrid", seed=0,
                     iterations=2, particles=4, **extra)


#: A different valid value of every RunConfig field (the base is _base's).
RUN_CHANGES = {
    "scenario": SCENARIOS["soft"],
    "tuner": "cma",
    "controller": "pi",
    "seed": 1,
    "iterations": 3,
    "particles": 5,
    "plant": "toy",
    "mode": "batch",
    "log_space": False,
    "reevaluate_best": False,
    "fixed_cycles": 4,
    "plant_file": "my/gearmotor.toml",
    "plant_text": GEARMOTOR.read_text() + "\n# the same motor, another file\n",
}
#: ... of every Scenario field (the base is SCENARIOS["nominal"]).
SCENARIO_CHANGES = {
    "name": "nominal-again",
    "object": "hard",
    "description": "another description",
    "change_to": "soft",
    "change_at": 0.25,
    "realistic_sensors": True,
    "faults": SCENARIOS["nominal-sag"].faults,
    # A plant file's own object of the same name (scenarios.plant_scenario): its numbers
    # are the run's plant, so they must be keyed.
    "own_object": dataclasses.replace(object_params("nominal"), stiffness=1200.0),
}
#: ... of every field of the controller's definition (the base is CONTROLLERS["fixed"]: it
#: has given parameters, so that it may be made tuned and back).
CONTROLLER_CHANGES = {
    "name": "fixed-renamed",
    "law": CONTROLLERS["pi"].law,
    "bang_bang": False,
    "tuned": True,
    "given": ImpedanceParams(m=0.02, b=10.0, k=3.0),
    "identity": {"class": "examples/p_law.py:PLaw", "repr": "PLaw()", "source_sha256": "0"},
}
#: Not part of what a run is: the words that describe a controller (its definition is the
#: law, envelope, tuned and given parameters: grid.py's docstring, ControllerPreset.as_dict),
#: and ``for_motor``, the code that makes the time-optimal law for the run's motor: the
#: motor is keyed, as the run's plant file's text.
CONTROLLER_NOT_KEYED = {"description", "for_motor"}


def _field_names(cls) -> set[str]:
    return {f.name for f in dataclasses.fields(cls)}


def test_the_change_tables_cover_every_field():
    """A field added to a dataclass must be given a change here (and so be keyed)."""
    assert set(RUN_CHANGES) == _field_names(RunConfig)
    assert set(SCENARIO_CHANGES) == _field_names(Scenario)
    assert set(CONTROLLER_CHANGES) | CONTROLLER_NOT_KEYED == _field_names(ControllerPreset)
    assert RUN_CHANGES["tuner"] in TUNERS and RUN_CHANGES["controller"] in CONTROLLERS


#: Each field on the paper's plant and on a plant file's, but the file's name alone: without
#: its text a name is no configuration (the paper's plant keeps the keys it had before plant
#: files, RunConfig.as_dict).
RUN_CASES = [pytest.param(name, plant_file, id=f"{name}-{'file' if plant_file else 'paper'}")
             for name in sorted(RUN_CHANGES) for plant_file in (False, True)
             if (name, plant_file) != ("plant_file", False)]


@pytest.mark.parametrize(("name", "plant_file"), RUN_CASES)
def test_every_run_config_field_changes_the_key(name, plant_file):
    base = _base(plant_file=plant_file)
    value = RUN_CHANGES[name]
    assert getattr(base, name) != value, "a different value"
    changed = dataclasses.replace(base, **{name: value})
    assert changed.key != base.key, f"{name} is not part of the run key"
    assert changed.as_dict() != base.as_dict()
    assert dataclasses.replace(changed, **{name: getattr(base, name)}).key == base.key


@pytest.mark.parametrize("name", sorted(SCENARIO_CHANGES))
def test_every_scenario_field_changes_the_key(name):
    base = _base(plant_file=False)
    scenario = base.scenario
    value = SCENARIO_CHANGES[name]
    assert getattr(scenario, name) != value
    changed = dataclasses.replace(base, scenario=dataclasses.replace(scenario, **{name: value}))
    assert changed.key != base.key, f"Scenario.{name} is not part of the run key"


@pytest.mark.parametrize("name", sorted(CONTROLLER_CHANGES))
def test_every_controller_definition_field_changes_the_key(name, monkeypatch):
    base = dataclasses.replace(_base(plant_file=False), controller="fixed",
                               tuner=grid.NO_TUNER)
    before = base.key
    controller = CONTROLLERS[base.controller]
    value = CONTROLLER_CHANGES[name]
    assert getattr(controller, name) != value
    replaced = dataclasses.replace(controller, **{name: value})
    monkeypatch.setitem(CONTROLLERS, base.controller, replaced)  # the registry the key reads
    assert base.study_controller is replaced
    assert base.key != before, f"ControllerPreset.{name} is not part of the run key"


class _Gain(Law):
    kp = Param("V/N", 0.01, 100.0)

    def __init__(self, limit: float = 1.0) -> None:
        self.limit = limit

    def update(self, s, active):
        return self.kp * s.error


class _OtherGain(_Gain):  # the same parameters and repr's settings, another class
    pass


def test_a_users_law_is_keyed_by_its_class_repr_and_source():
    base = _base(plant_file=False)
    p_law = dataclasses.replace(base, controller=f"{ROOT}/examples/p_law.py:PLaw")
    assert p_law.key == dataclasses.replace(base, controller=f"{ROOT}/examples/p_law.py:PLaw").key
    identity = p_law.as_dict()["controller"]["identity"]
    assert identity["class"].endswith("examples/p_law.py:PLaw") and identity["repr"] == "PLaw()"
    keys = {dataclasses.replace(base, controller=law).key
            for law in (_Gain(), _Gain(limit=2.0), _OtherGain())}
    assert len(keys | {p_law.key, base.key}) == 5, "class and settings each change the key"
    assert dataclasses.replace(base, controller=_Gain()).key == \
        dataclasses.replace(base, controller=_Gain(limit=1.0)).key, "equal laws, one key"


def test_a_controllers_description_is_not_its_definition(monkeypatch):
    base = dataclasses.replace(_base(plant_file=False), controller="fixed",
                               tuner=grid.NO_TUNER)
    before = base.key
    controller = CONTROLLERS[base.controller]
    monkeypatch.setitem(CONTROLLERS, base.controller,
                        dataclasses.replace(controller, description="other words"))
    assert base.key == before


# --- the seed streams ---------------------------------------------------------------------
def _draws(config: RunConfig, n: int = 4) -> list[tuple[float, ...]]:
    return [tuple(rng.random(n)) for rng in run._streams(config)]


def test_a_runs_streams_differ_from_one_another_and_repeat():
    config = _base(plant_file=False)
    draws = _draws(config)
    assert len(draws) == 3, "plant noise, faults, tuner"
    assert len(set(draws)) == 3, "the three streams are not one stream"
    assert _draws(config) == draws, "the same configuration draws the same numbers"


def test_seed_streams_differ_between_scenarios_and_seeds():
    base = _base(plant_file=False)
    by_scenario = {name: _draws(dataclasses.replace(base, scenario=s))
                   for name, s in SCENARIOS.items()}
    for stream in range(3):
        firsts = {draws[stream] for draws in by_scenario.values()}
        assert len(firsts) == len(SCENARIOS), f"stream {stream}: scenarios share draws"
    every = [d for draws in by_scenario.values() for d in draws]
    assert len(set(every)) == len(every), "no stream of one scenario is another's"
    seeds = [_draws(dataclasses.replace(base, seed=seed)) for seed in range(5)]
    assert len({d for draws in seeds for d in draws}) == 15


def test_paired_runs_share_their_streams():
    """The runs of one seed and scenario draw the same numbers whatever else differs."""
    base = _base(plant_file=False)
    draws = _draws(base)
    for name, value in RUN_CHANGES.items():
        if name in ("scenario", "seed"):
            continue
        assert _draws(dataclasses.replace(base, **{name: value})) == draws, name
    assert np.isfinite(np.array(draws)).all()
