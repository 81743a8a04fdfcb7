"""The viscoelastic object (kind "sls", the built-in "gel"): a standard linear solid, checked
against its closed forms within 1 %.

Standard linear solid (Zener): a long-term spring K∞ in parallel with a Maxwell arm, a spring
K1 in series with a dashpot c1; K0 = K∞ + K1, τ = c1/K1.

* relaxation: a squeeze x0 held from t = 0 pushes back with F(t) = K∞·x0 + K1·x0·e^(−t/τ);
* creep: a force F held from t = 0 squeezes x(t) = F/K∞ − F·(1/K∞ − 1/K0)·e^(−t/τc),
  τc = c1·(K∞ + K1)/(K∞·K1) = τ·K0/K∞.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import os

import mujoco
import numpy as np
import pytest
from scipy import signal
from scipy.optimize import curve_fit
from test_plant import _hold_at  # the servo hold of the plant's slope tests
from test_standalone_mjcf import _assert_same_model

from pso_mujoco.control import ControllerConfig
from pso_mujoco.control.cycle import GripCycle, Phase
from pso_mujoco.control.types import ImpedanceParams
from pso_mujoco.evaluate.batch import BatchEvaluator, run_sequential
from pso_mujoco.evaluate.online import InStepEvaluator
from pso_mujoco.model.params import (
    DEFAULT_DRIVE,
    MAXWELL_NODE_MASS,
    OBJECTS,
    SPRING_PAD_MASS,
    TABLE_I,
    ObjectParams,
    maxwell_arm,
)
from pso_mujoco.model.plant import Plant
from pso_mujoco.model.plantfile import load_plant
from pso_mujoco.model.scene import SceneConfig, load_model, write_standalone_mjcf

GEL = OBJECTS["gel"]
K_INF, K0, TAU = GEL.stiffness, GEL.instantaneous_stiffness, GEL.relaxation_time
K1, C1 = maxwell_arm(GEL)
TAU_CREEP = TAU * K0 / K_INF


def _exponential(t, final, excess, tau):
    return final + excess * np.exp(-t / tau)


def test_the_gel_is_a_pad_with_a_maxwell_arm_in_parallel():
    assert (K_INF, K0, TAU) == (500.0, 1000.0, 0.5)
    assert (K1, C1) == (500.0, 250.0)  # K1 = K0 − K∞, c1 = K1·τ
    assert TAU_CREEP == pytest.approx(C1 * (K_INF + K1) / (K_INF * K1))
    with Plant.make(object="gel", motor="native") as plant:
        m = plant.model
        pad, node = m.joint("object/spring"), m.joint("object/maxwell")
        arm = m.tendon("object/maxwell_spring")
        assert m.jnt_stiffness[pad.id] == K_INF and m.dof_damping[pad.dofadr[0]] == GEL.damping
        assert tuple(m.jnt_range[pad.id]) == (-GEL.max_compression, 0.002)
        assert m.dof_damping[node.dofadr[0]] == C1 and m.jnt_stiffness[node.id] == 0
        assert m.body_mass[m.body("object/maxwell").id] == MAXWELL_NODE_MASS
        assert m.body_mass[m.body("object/pad").id] == SPRING_PAD_MASS
        assert m.tendon_stiffness[arm.id] == K1
        assert tuple(m.tendon_lengthspring[arm.id]) == (0.0, 0.0)
        # The tendon is x − y: the pad's joint less the node's.
        adr = m.tendon_adr[arm.id]
        assert [(int(m.wrap_objid[adr + i]), m.wrap_prm[adr + i]) for i in range(2)] == [
            (pad.id, 1.0), (node.id, -1.0)]
        # The node has no geom: the jaw meets the spring pad's face, 10 mm into its travel.
        assert plant.contact_travel == pytest.approx(0.010, abs=1e-6)
        assert plant.object_compression == 0.0
        # Only spring pads share one geometry: no swap, no stiffness change.
        with pytest.raises(ValueError, match="'gel' is a sls object; only spring objects"):
            plant.swap_object("nominal")
        with pytest.raises(ValueError, match="'gel' is not a spring object"):
            plant.set_stiffness(200.0)


def test_the_gel_standalone_mjcf_compiles_to_the_builders_model(tmp_path):
    loaded = mujoco.MjModel.from_xml_path(
        write_standalone_mjcf(tmp_path / "gel.xml", object="gel"))
    _assert_same_model(load_model(SceneConfig.make(object="gel", motor="native")), loaded)


@pytest.mark.parametrize("motor", ["callback", "native"])
def test_a_held_squeeze_relaxes_as_the_closed_form(motor):
    """F(t) = K∞·x0 + K1·x0·e^(−t/τ) within 1 %: long-term force, instantaneous force, τ.

    The squeeze is a step at t = 0 (the state set directly: the pad at −x0, the Maxwell
    node at rest at 0, the motor's current already pushing K0·x0), then the jaw's servo
    holds it (_hold_at, 10 ms at a time: the force trace is its 10 ms means). The servo and
    the contact hold the jaw with about 130 kN/m, not rigidly: the squeeze creeps by 0.4 %
    as the force relaxes, so x0 is the pad's measured squeeze (at the start for the
    instantaneous force, at the end for the long-term one), and a Maxwell arm held through
    a stiffness k relaxes with τ·(1 + K1/(K∞ + k)). Measured: both forces within 0.01 %, τ
    0.34 % long (the rig's 0.38 %, less the Euler step's h/(2τ) = 0.05 %; the node's mass
    adds m·K1/c1² = 8e-9).
    """
    x0 = 0.010  # m: 10 N at first, 5 N relaxed
    with Plant.make(object="gel", motor=motor) as plant:
        m, d = plant.model, plant.data
        force0 = K0 * x0
        # The jaw on the pad's face, into the contact by its ~5e5 N/m compliance.
        d.qpos[m.joint("gripper/carriage").qposadr[0]] = plant.contact_travel + x0 + force0 / 5e5
        d.qpos[m.joint("object/spring").qposadr[0]] = -x0
        assert d.qpos[m.joint("object/maxwell").qposadr[0]] == 0.0  # unrelaxed
        current = force0 / (DEFAULT_DRIVE.gear * TABLE_I.torque_constant)
        d.act[m.actuator_actadr[m.actuator("gripper/motor").id]] = current
        mujoco.mj_forward(m, d)
        # The servo's target past the jaw by the error at which it gives the held current.
        kp = ControllerConfig().kp  # V/rad
        target = plant.jaw_position + TABLE_I.resistance * current / (kp * plant.gear)
        start = plant.time
        window = 0.010  # s
        t, force, squeeze = [], [], []
        for _ in range(int(round(3.0 / window))):  # six τ
            force.append(_hold_at(plant, target, seconds=window)[1])
            # A window's mean force is that of its middle (to (w/τ)²/24 = 2e-5); the load
            # cell reads the state one step before.
            t.append(plant.time - start - 0.5 * window - 0.5 * plant.timestep)
            squeeze.append(plant.object_compression)
        assert all(w.number == 0 for w in d.warning)
    t, force, squeeze = map(np.array, (t, force, squeeze))
    held = float(np.mean(squeeze))
    assert np.ptp(squeeze) <= 5e-3 * held, "the servo holds the squeeze"
    assert held == pytest.approx(x0, rel=5e-3)
    (final, excess, tau), _ = curve_fit(_exponential, t, force, p0=(5.0, 5.0, 0.5))
    assert final == pytest.approx(K_INF * squeeze[-1], rel=0.01)  # long-term force
    assert final + excess == pytest.approx(K0 * squeeze[0], rel=0.01)  # instantaneous force
    assert tau == pytest.approx(TAU, rel=0.01)
    # Held still, the grip loses half its force: what force control during a hold answers.
    one_second = np.argmin(np.abs(t - 1.0))
    assert force[one_second] == pytest.approx(
        K_INF * x0 + K1 * x0 * math.exp(-1.0 / TAU), rel=0.01)  # 5.68 N


def _pad_transfer_function() -> tuple[list[float], np.ndarray]:
    """The gel's X(s)/F(s), squeeze per push on its pad: 1/(m_p s² + c_p s + K∞ + K1·τs/(τs + 1)).

    The SLS with the pad's mass and its own damping (c_p, ζ = 2 at K0) on its face.
    """
    return [TAU, 1.0], np.polyadd(np.polymul([SPRING_PAD_MASS, GEL.damping, K_INF],
                                             [TAU, 1.0]), [K1 * TAU, 0.0])


def _creep(obj: ObjectParams, force: float, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """The pad pushed with a constant ``force`` (N) from rest, the jaw open: (t, squeeze)."""
    with Plant.make(object=obj, motor="native") as plant:
        plant.data.qfrc_applied[plant.model.joint("object/spring").dofadr[0]] = -force
        t, squeeze = [], []
        for _ in range(int(round(seconds / plant.timestep))):
            plant.step()
            t.append(plant.time)
            squeeze.append(plant.object_compression)
        assert plant.contact_force == 0.0, "the jaw stays clear"
        assert all(w.number == 0 for w in plant.data.warning)
    return np.array(t), np.array(squeeze)


def test_a_held_force_creeps_as_the_closed_form():
    """x(t) = F/K∞ − F·(1/K∞ − 1/K0)·e^(−t/τc), τc = τ·K0/K∞, within 1 %.

    The pad is pushed directly (the jaw stays open). The ideal SLS has a massless face; the
    gel's is its 20 g pad with its own damping c_p (ζ = 2 at K0) in parallel, which a
    creeping pad drags along: it lengthens τc by 1.8 % (the slow root of X(s)/F(s)'s
    denominator). So the ideal closed form is checked on the gel with the pad's damping at
    ζ = 0.25 (its ringing gone by 0.3 s; measured: long-term compliance exact, the creep's
    size 0.45 %, τc 0.20 %, the curve 0.19 % of F/K∞), and the gel as built against its
    transfer function (the curve within 0.22 % of F/K∞ after 50 ms, τc 0.02 %).
    """
    force = 10.0  # N: 10 mm at once, 20 mm at length
    light = dataclasses.replace(GEL, damping=0.25 * 2.0 * math.sqrt(K0 * SPRING_PAD_MASS))
    t, squeeze = _creep(light, force, 6.0)
    late = t > 0.3
    (final, excess, tau), _ = curve_fit(_exponential, t[late], squeeze[late],
                                        p0=(0.02, -0.01, 1.0))
    assert final == pytest.approx(force / K_INF, rel=0.01)  # long-term compliance
    assert -excess == pytest.approx(force * (1 / K_INF - 1 / K0), rel=0.01)  # the creep
    assert final + excess == pytest.approx(force / K0, rel=0.01)  # instantaneous compliance
    assert tau == pytest.approx(TAU_CREEP, rel=0.01)
    ideal = force / K_INF - force * (1 / K_INF - 1 / K0) * np.exp(-t / TAU_CREEP)
    assert np.max(np.abs(squeeze - ideal)[late]) <= 0.01 * force / K_INF

    # The gel as built: its pad's damping lengthens the creep, as X(s)/F(s) says.
    t, squeeze = _creep(GEL, force, 6.0)
    numerator, denominator = _pad_transfer_function()
    slow = -1.0 / max(np.roots(denominator).real)
    assert slow == pytest.approx(1.018 * TAU_CREEP, rel=1e-3)
    _, response = signal.step((numerator, denominator), T=t)
    assert np.max(np.abs(squeeze - force * response)[t > 0.05]) <= 0.01 * force / K_INF
    late = t > 0.3
    (final, _, tau), _ = curve_fit(_exponential, t[late], squeeze[late], p0=(0.02, -0.01, 1.0))
    assert final == pytest.approx(force / K_INF, rel=0.01)
    assert tau == pytest.approx(slow, rel=0.01)


def test_force_control_holds_the_gel_while_it_creeps():
    """A grip cycle's hold on the gel: the force stays at the command while the jaw keeps
    closing (a held position would have lost 40 % of it: the relaxation test), and the pad's
    squeeze is X(s)/F(s) of the force the load cell read, within 0.1 % of F/K∞ over the
    hold (measured: 0.014 %; with read = t - step, the soft contact's timing, 0.10 %)."""
    cycle = GripCycle(hold_time=2.0)
    seen = []  # (s, pad squeeze m), every 10 ms
    with Plant.make(object="gel", motor="native") as plant, \
            InStepEvaluator(plant=plant, cycle=cycle) as evaluator:
        trace = evaluator.record(20_000)
        result = evaluator.run_cycle(ImpedanceParams(m=0.01, b=15.4, k=5.4), observe=lambda:
                                     seen.append((plant.time, plant.object_compression)))
    assert result.failed == "" and result.reached_band
    t, force, phase = (trace.column(c) for c in ("t", "force", "phase"))
    hold = np.flatnonzero(phase == int(Phase.HOLDING))
    last = hold[t[hold] > t[hold[-1]] - 0.5]
    assert np.all(np.abs(force[last] - cycle.force_command) <= 0.01 * cycle.force_command)
    observed, squeeze = np.array(seen).T
    during = (observed >= t[hold[0]]) & (observed <= t[hold[-1]])
    assert squeeze[during][-1] - squeeze[during][0] > 0.008, "the jaw closes on by 8 mm"
    # the reading is the force at the end of the step just taken (tests/test_sensor_timing.py;
    # under contact="soft" it ran about a step ahead: read = t - step fitted it)
    read = t
    _, response, _ = signal.lsim(_pad_transfer_function(), force, read - read[0])
    expected = np.interp(observed[during], read, response)
    assert np.max(np.abs(squeeze[during] - expected)) <= 1e-3 * cycle.force_command / K_INF


PARTICLES = [
    ImpedanceParams(m=0.01, b=15.4, k=5.4),
    ImpedanceParams(m=1.0, b=1.0, k=1.0),
    ImpedanceParams(m=100.0, b=500.0, k=900.0),
]


def test_batch_mode_grips_the_gel_as_online():
    """Batch mode: every particle's cycle is its sequential one bit for bit, and the first
    one scores as online with the same (native) motor within 1 % (measured: 0.12 %; the
    callback motor's Euler current update scores 6 % higher online on the gel)."""
    cycle = GripCycle(hold_time=1.0)
    evaluator = BatchEvaluator(object="gel", cycle=cycle, threads=2)
    results = evaluator.run_cycles(PARTICLES)
    for params, result in zip(PARTICLES, results, strict=True):
        assert result.failed == ""
        assert result == run_sequential(params, start=evaluator.start, object="gel",
                                        cycle=evaluator.cycle)
    assert len({r.ise for r in results}) == len(PARTICLES)
    with Plant.make(object="gel", motor="native") as plant, \
            InStepEvaluator(plant=plant, cycle=cycle) as online:
        first = online.run_cycle(PARTICLES[0])
    assert results[0].ise == pytest.approx(first.ise, rel=0.01)
    # The gel's relaxation costs hold ISE that the nominal pad (the same K0) does not.
    (nominal,) = BatchEvaluator(object="nominal", cycle=cycle).run_cycles(PARTICLES[:1])
    assert results[0].ise > 1.2 * nominal.ise
    # One object for all simulations: an sls object has bodies a spring pad has not.
    with pytest.raises(ValueError, match="'gel' is a sls object; per-simulation objects"):
        evaluator.run_cycles(PARTICLES[:2], objects=["gel", "gel"])
    with pytest.raises(ValueError, match="only spring objects"):
        evaluator.set_object(OBJECTS["nominal"])


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"instantaneous_stiffness": 500.0}, r"must exceed the long-term stiffness \(K∞, 500"),
        ({"relaxation_time": 0.0}, "relaxation_time must be finite and > 0"),
        ({"relaxation_time": math.inf}, "relaxation_time must be finite and > 0"),
        ({"kind": "spring"}, "are for kind 'sls' only"),
    ],
)
def test_bad_viscoelastic_params_are_refused(changes, message):
    with pytest.raises(ValueError, match=message):
        dataclasses.replace(GEL, **changes)


PLANT = """
[motor]
resistance = "2 ohm"
inductance = "30 mH"
torque_constant = "0.1 N*m/A"
back_emf_constant = "0.1 V*s/rad"
viscous_friction = "0.2 N*m*s/rad"
rotor_inertia = "2e-5 kg*m^2"

[drive]
lead = "50 mm"
supply_voltage = "24 V"

[objects.putty]
kind = "sls"
stiffness = "300 N/m"
instantaneous_stiffness = "0.9 N/mm"
relaxation_time = "800 ms"
max_compression = "60 mm"
"""


def test_a_plant_file_declares_a_viscoelastic_object(tmp_path):
    path = tmp_path / "plant.toml"
    path.write_text(PLANT)
    putty = load_plant(path).object("putty")
    assert (putty.kind, putty.stiffness, putty.instantaneous_stiffness,
            putty.relaxation_time) == ("sls", 300.0, 900.0, 0.8)
    assert putty.damping == pytest.approx(2 * 2.0 * math.sqrt(900.0 * SPRING_PAD_MASS))
    with Plant.make(object=putty, motor="native") as plant:
        m = plant.model
        assert m.tendon_stiffness[m.tendon("object/maxwell_spring").id] == 600.0
        assert m.dof_damping[m.joint("object/maxwell").dofadr[0]] == pytest.approx(480.0)
    for old, new, message in [
        ('kind = "sls"\n', "", "objects.putty.instantaneous_stiffness: only for a viscoelastic"),
        ('relaxation_time = "800 ms"\n', "", "objects.putty.relaxation_time: missing"),
        ('"0.9 N/mm"', '"0.2 N/mm"', "must exceed stiffness (the long-term stiffness, 300"),
        ('"sls"', '"maxwell"', "objects.putty.kind: unknown value 'maxwell'"),
    ]:
        path.write_text(PLANT.replace(old, new))
        with pytest.raises(ValueError, match=f"plant file .*{message}".replace("(", r"\(")):
            load_plant(path)


def _grip_script():
    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                        "scripts", "grip.py")
    spec = importlib.util.spec_from_file_location("grip_script", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


grip = _grip_script()  # at import, as tests/test_grip.py: not under a test's capsys


@pytest.mark.parametrize("mode", ["online", "batch"])
def test_grip_script_tunes_and_grips_the_gel(mode, tmp_path, capsys):
    # 2 x 4: with 1 x 2 the best of three draws is luck (under the default contact seed
    # 0's best, b 116 N·s/m and k 366 N/m, leaves 1.6 N; 2 x 4 finds 0.02 N)
    code = grip.main(["--object", "gel", "--mode", mode, "--iterations", "2", "--particles",
                      "4", "--no-video", "--out", str(tmp_path)])
    assert code == 0
    data = json.loads((tmp_path / "gel.json").read_text())
    assert data["object"] == "gel" and data["stiffness_N_per_m"] == K_INF  # long-term
    assert data["final"]["ise"] > 0 and abs(data["final"]["steady_state_error_N"]) < 0.5
    assert (tmp_path / "gel.png").is_file()
    assert "gel" in capsys.readouterr().out
    # A mid-run swap is for the spring pads only: one line, exit 2.
    code = grip.main(["--object", "gel", "--change-to", "nominal", "--change-at", "1",
                      "--no-video", "--out", str(tmp_path / "swap")])
    assert code == 2
    assert "'gel' is a sls object; only spring objects" in capsys.readouterr().err
