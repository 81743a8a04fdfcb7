"""The seams: layers that import one way, a user's evaluator and a user's control law.

* The package's layers (model → control → evaluate → tune → studies → job, env, render)
  import one way, and the pure-numerics modules import no mujoco.
* A fourth evaluator, written here in pure numpy as a user would write one for a rig or
  another simulator, is driven by the unchanged :class:`OnlineTuner`.
* A user's PI force law plugs into the hybrid controller's envelope (the same bang-bang,
  grip cycle, guards, force limit and metrics), in its scalar and vectorised forms, and
  is tuned by the unchanged PSO on the nominal MuJoCo object.
* The controller's gear comes from the compiled model: a scene with another lead opens the
  jaw where the cycle says.
"""

from __future__ import annotations

import ast
import dataclasses
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from pso_mujoco.control import (
    ControllerConfig,
    HybridForceController,
    ScalarHybridForceController,
)
from pso_mujoco.control.baselines import PI_SPACE, PIForce, PIParams
from pso_mujoco.control.cycle import GripCycle
from pso_mujoco.control.types import (
    NOMINAL_OPTIMUM,
    ParameterSpace,
    control_steps,
    cycle_failure,
)
from pso_mujoco.evaluate.batch import BatchEvaluator, run_sequential
from pso_mujoco.evaluate.online import InStepEvaluator
from pso_mujoco.evaluate.protocol import Evaluator
from pso_mujoco.model.params import DriveParams, check_swap, object_params
from pso_mujoco.model.plant import Plant
from pso_mujoco.studies.toy import ToyRig
from pso_mujoco.tune.pso import PSOConfig
from pso_mujoco.tune.tuner import OnlineTuner, TunerConfig

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGE = os.path.join(ROOT, "pso_mujoco")

# --- layers -------------------------------------------------------------------------------
#: The layer of each part of the package: a module may import only its own layer or lower.
LAYERS = {"atomic": 0, "interrupt": 0, "provenance": 0, "model": 0, "models": 0, "control": 1,
          "firmware": 1, "evaluate": 2, "rig": 2, "tune": 3, "studies": 4, "job": 5, "env": 5,
          "render": 5, "compare_video": 5, "outputs": 5, "benchmark": 5, "cliargs": 5,
          "cli": 6, "rigcli": 6, "__main__": 6, "commands": 7}
PURE = ["pso_mujoco.interrupt", "pso_mujoco.provenance", "pso_mujoco.control",
        "pso_mujoco.control.protocol", "pso_mujoco.control.impedance",
        "pso_mujoco.control.controller", "pso_mujoco.control.servo",
        "pso_mujoco.evaluate.metrics", "pso_mujoco.evaluate.factory",
        "pso_mujoco.control.cycle",
        "pso_mujoco.control.sensors", "pso_mujoco.firmware", "pso_mujoco.firmware.cross",
        "pso_mujoco.control.types", "pso_mujoco.control.userlaw", "pso_mujoco.tune.pso",
        "pso_mujoco.tune.tuner",
        "pso_mujoco.model.params", "pso_mujoco.model.paper_plant", "pso_mujoco.model.analytic",
        "pso_mujoco.evaluate.protocol", "pso_mujoco.evaluate.faults", "pso_mujoco.tune.tuners",
        "pso_mujoco.control.baselines", "pso_mujoco.studies.scenarios",
        "pso_mujoco.studies.toy", "pso_mujoco.studies.engine",
        "pso_mujoco.studies.grid", "pso_mujoco.studies.run",
        "pso_mujoco.studies.tables", "pso_mujoco.studies.suites", "pso_mujoco.rig.protocol",
        "pso_mujoco.rig.server", "pso_mujoco.rig.host"]


def _modules():
    for folder, _, files in os.walk(PACKAGE):
        for name in files:
            if name.endswith(".py"):
                path = os.path.join(folder, name)
                rel = os.path.relpath(path, PACKAGE).split(os.sep)
                yield path, rel[0].removesuffix(".py")


def _imports(path: str):
    tree = ast.parse(open(path).read())
    for node in ast.walk(tree):  # function-level (lazy) imports count too
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "pso_mujoco":
                yield from (alias.name for alias in node.names)
            elif node.module.startswith("pso_mujoco."):
                yield node.module.split(".")[1]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("pso_mujoco."):
                    yield alias.name.split(".")[1]


def test_every_module_belongs_to_a_layer():
    parts = {part for _, part in _modules()} - {"__init__"}
    assert parts <= set(LAYERS), f"modules without a layer: {sorted(parts - set(LAYERS))}"


def test_imports_run_one_way():
    wrong = []
    for path, part in _modules():
        if part == "__init__":
            continue
        for target in _imports(path):
            if LAYERS[target] > LAYERS[part]:
                wrong.append(f"{os.path.relpath(path, ROOT)} imports pso_mujoco.{target}")
    assert not wrong, "\n".join(wrong)


def test_the_layer_check_sees_an_upward_import(tmp_path):
    # The checker itself can fail: an upward import in a module is found.
    path = tmp_path / "probe.py"
    path.write_text("def f():\n    from pso_mujoco.job import run_job\n")
    assert list(_imports(str(path))) == ["job"]


def test_pure_numerics_import_no_mujoco():
    code = ("import sys\n" + "".join(f"import {name}\n" for name in PURE)
            + "bad = [m for m in sys.modules if m == 'mujoco' or m.startswith('mujoco.')]\n"
            "print(bad)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=False, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


# --- one definition of each -------------------------------------------------------------
def test_control_steps_is_the_one_check():
    assert control_steps(1e-3, 5e-4) == 2
    assert control_steps(1e-3, 1e-3) == 1
    for period in (7.5e-4, 2.5e-4, math.nan):
        with pytest.raises(ValueError, match="whole number of plant steps"):
            control_steps(period, 5e-4)


def test_failure_order_is_one_rule():
    assert cycle_failure() == ""
    assert cycle_failure(supervisor="cycle did not finish", warned=True) == "MuJoCo warning"
    assert cycle_failure(supervisor="MuJoCo error: x", finite=False) == "MuJoCo error: x"
    assert cycle_failure(supervisor="travel end", finite=False) == "non-finite state"
    assert cycle_failure(supervisor="MuJoCo error: x", tripped=True) == "force limit"


def test_max_cycle_duration_is_the_cycles():
    cycle = GripCycle(hold_time=2.0)
    assert cycle.max_duration == cycle.open_timeout + cycle.close_timeout + 2.0 + 1.0


def test_only_spring_objects_swap():
    check_swap(object_params("nominal"), object_params("soft"))
    with pytest.raises(ValueError, match="'sponge' is a flex object"):
        check_swap(object_params("nominal"), object_params("sponge"))


# --- a fourth evaluator -------------------------------------------------------------------
# ToyRig (pso_mujoco.studies.toy) is an evaluator in pure numpy outside evaluate/: the
# hybrid controller on θ̇ = K0·V, F = K·(θ − θc)⁺, as a hardware rig's driver would wrap it.


def test_a_users_evaluator_is_driven_by_the_unchanged_tuner():
    rig = ToyRig()
    assert isinstance(rig, Evaluator)
    tuner = OnlineTuner(evaluator=rig, rng=np.random.default_rng(3),
                        config=TunerConfig(pso=PSOConfig(particles=6, iterations=4)))
    reports = tuner.run(4)
    assert all(math.isfinite(r.best_cost) for r in reports)
    assert [r.best_cost for r in reports] == sorted((r.best_cost for r in reports),
                                                    reverse=True)
    assert rig.time == pytest.approx(reports[-1].sim_time)
    # The tuned rig holds the command inside the band, better than the first swarm's worst.
    trace = rig.record(20000)
    (again,) = rig.run_cycles([tuner.best])
    assert again.reached_band and not again.failed
    assert abs(trace.column("force")[-1] - 10.0) < 2.0
    assert again.ise < np.max(reports[0].costs[np.isfinite(reports[0].costs)])
    # An environment change reaches the rig through the protocol.
    rig.set_object(object_params("soft"))
    assert rig.stiffness == 200.0


# --- a user's control law -----------------------------------------------------------------
# PIForce (pso_mujoco.control.baselines) is a law outside control/impedance.py, plugged in
# through the ControlLaw seam alone: PI_SPACE for its parameters, a scalar and a vector form.


def test_pi_law_scalar_and_vector_forms_agree_in_the_envelope():
    rng = np.random.default_rng(0)
    config = ControllerConfig(force_limit=30.0)
    gains = np.array([[0.5, 20.0], [2.0, 5.0]])
    vector = HybridForceController(config=config, gear=125.0, law=PIForce(), n=2)
    vector.set_params(gains)
    scalars = [ScalarHybridForceController(config=config, gear=125.0, law=PIForce())
               for _ in range(2)]
    for controller, row in zip(scalars, gains, strict=True):
        controller.set_params(tuple(row))
    for step in range(400):  # in and out of the band, with a trip near the end
        force = 10.0 + 3.0 * math.sin(step / 15.0) + rng.normal(0.0, 0.5, 2)
        if step >= 390:  # held over as a glitch for 5 ticks, then taken as real: a trip
            force[1] = 40.0
        angle = rng.normal(1.0, 0.01, 2)
        out = vector.update(10.0, force, angle).copy()
        expected = [c.update(10.0, float(f), float(a))
                    for c, f, a in zip(scalars, force, angle, strict=True)]
        assert out.tolist() == expected
        assert vector.in_band.tolist() == [c.in_band for c in scalars]
    assert vector.tripped.tolist() == [False, True]


# --- the point type ------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class _NoTuple:
    """A point type as a newcomer wrote it (issue 22): from_array, no as_tuple."""

    kp: float
    ki: float

    @classmethod
    def from_array(cls, values):
        kp, ki = (float(v) for v in values)
        return cls(kp=kp, ki=ki)


class _Bare:
    def __init__(self, kp: float, ki: float) -> None:
        self.kp, self.ki = kp, ki


@dataclasses.dataclass(frozen=True)
class _OneValue(PIParams):
    """Fields right, but from_array builds from one value only."""

    @classmethod
    def from_array(cls, values):
        (kp,) = values
        return cls(kp=float(kp), ki=1.0)


def _space(kind, names=("kp", "ki")):
    return ParameterSpace(names=names, units=("V/N", "V/(N·s)"), lower=(0.01, 0.01),
                          upper=(100.0, 100.0), type=kind)


@pytest.mark.parametrize(("kind", "names", "message"), [
    (_NoTuple, ("kp", "ki"), r"^ParameterSpace\.type _NoTuple lacks as_tuple\(\): a point type "
                             r"needs a classmethod from_array\(values\), building it from the "
                             r"values of \(kp, ki\) in that order, and as_tuple\(\), giving "
                             r"them back in that order$"),
    (_Bare, ("kp", "ki"), r"^ParameterSpace\.type _Bare lacks from_array\(\) and as_tuple\(\): "),
    (PIParams, ("ki", "kp"), r"^ParameterSpace\.type PIParams has the fields \(kp, ki\), not "
                             r"the names \(ki, kp\) in order$"),
    (_OneValue, ("kp", "ki"), r"^ParameterSpace\.type _OneValue cannot be built from the values "
                              r"of \(kp, ki\): _OneValue\.from_array\(\(0\.01, 0\.01\)\) "
                              r"raised ValueError: too many values to unpack"),
    ((0.0, 1.0), ("kp", "ki"), r"^ParameterSpace\.type must be a class"),
])
def test_a_point_type_without_its_members_is_refused_where_the_space_is_made(kind, names,
                                                                             message):
    # Was: the space took it, and the first tuned cycle raised AttributeError ('as_tuple').
    with pytest.raises(ValueError, match=message):
        _space(kind, names)


def test_a_point_type_with_its_members_is_taken():
    space = _space(PIParams)
    assert space.make([2.0, 3.0]) == PIParams(kp=2.0, ki=3.0)
    assert space.make([2.0, 3.0]).as_tuple() == (2.0, 3.0)
    assert PI_SPACE.type is PIParams


def test_pi_law_tuned_by_the_unchanged_pso_on_the_nominal_plant():
    rng = np.random.default_rng(1)
    config = TunerConfig(pso=PSOConfig(particles=5, iterations=3))
    with Plant.make(object="nominal") as plant, \
            InStepEvaluator(plant=plant, rng=rng, law=PIForce()) as evaluator:
        assert evaluator.parameters is PI_SPACE
        tuner = OnlineTuner(evaluator=evaluator, rng=rng, config=config)
        reports = tuner.run(3)
        best = tuner.best
        assert isinstance(best, PIParams)
        trace = evaluator.record(20000)
        (result,) = evaluator.run_cycles([best])
    assert math.isfinite(reports[-1].best_cost)
    assert reports[-1].best_cost <= reports[0].best_cost
    assert result.reached_band and not result.failed
    force = trace.column("force")
    assert abs(float(np.mean(force[-200:])) - 10.0) < 0.5  # holds the command at the end
    # The same law in batch mode (vector form): each cycle equals its sequential reference.
    with BatchEvaluator(object="nominal", law=PIForce()) as batch:
        (swarm,) = batch.run_cycles([best])
        alone = run_sequential(best, start=batch.start, object="nominal", law=PIForce(),
                               cycle=batch.cycle)
    assert swarm == alone
    assert math.isfinite(swarm.ise)


# --- the gear is the plant's ------------------------------------------------------------
def test_controller_gear_comes_from_the_compiled_model():
    drive = DriveParams(lead=0.025, supply_voltage=24.0)
    with Plant.make(object="nominal", drive=drive) as plant, \
            InStepEvaluator(plant=plant, rng=np.random.default_rng(0)) as evaluator:
        assert plant.gear == pytest.approx(2 * math.pi / 0.025, rel=1e-12)
        assert evaluator.controller.gear == plant.gear
        opened = []

        def observe() -> None:
            if not opened and evaluator.runner.command > 0:  # the close command: opened
                opened.append(plant.jaw_position)

        evaluator.run_cycle(NOMINAL_OPTIMUM, observe=observe)
    # The jaw opened to the cycle's open position, measured by MuJoCo, not by the encoder.
    assert opened[0] == pytest.approx(evaluator.cycle.open_position, abs=3e-4)



def test_every_evaluator_is_built_in_one_place():
    """evaluate.factory.open_evaluator builds the job's, the runner's and the reproduction's
    evaluators (their modules build none themselves), by the one registry of plant names."""
    from pso_mujoco.evaluate.factory import open_evaluator
    from pso_mujoco.evaluate.paper import PaperEvaluator

    for module in ("job.py", os.path.join("studies", "run.py"),
                   os.path.join("studies", "reproduction.py")):
        source = open(os.path.join(PACKAGE, module)).read()
        for built in ("InStepEvaluator(", "BatchEvaluator(", "PaperEvaluator("):
            assert built not in source, f"{module} builds {built[:-1]} itself"
    with open_evaluator(object=object_params("nominal")) as online:
        assert isinstance(online, InStepEvaluator) and online.plant.model.nuserdata > 0
    with open_evaluator(kind="paper", object=object_params("nominal")) as paper:
        assert isinstance(paper, PaperEvaluator)
    with pytest.raises(ValueError, match="did you mean 'paper'"):
        open_evaluator(kind="papr").__enter__()
    with pytest.raises(ValueError, match="paper's plant runs online"):
        open_evaluator(kind="paper", mode="batch", object=object_params("nominal")).__enter__()
    with pytest.raises(ValueError, match="pso_mujoco.studies.toy"):
        open_evaluator(kind="toy").__enter__()
