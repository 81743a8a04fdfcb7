"""Issue 23: the load cell's reading in the controller's band, against the F/V of docs/physics.md.

The sine sweep (open loop, in contact) and a full-voltage reversal at 10 N, on the contact
of rounds 1-2 (``contact="soft"``: the test documents its defect) and on the
``contact="implicit"`` interface, the default since issue 23 (the same contact under
MuJoCo's discrete integrator, params.py "issue 23"). Bounds: amplitude 2 %, phase 3°,
the switch 2 %.
"""

from __future__ import annotations

import functools

import mujoco
import numpy as np
import pytest

from pso_mujoco.model.params import SimParams
from pso_mujoco.model.plant import Plant
from pso_mujoco.model.sweep import (
    backward_difference_force,
    steady_force_response,
    switch_reading,
)

AMPLITUDE, PHASE, SWITCH = 0.02, 3.0, 0.02  # issue 23's bounds: 2 %, 3 deg, 2 %


@functools.cache
def _measured(obj: str, frequency: float, contact: str, timestep: float = 5e-4):
    """(Response, the backward-difference form) of one sine, measured once per session."""
    sim = SimParams(timestep=timestep, integrator="euler")
    with Plant.make(object=obj, contact=contact, current_update="exact", sim=sim) as plant:
        return (steady_force_response(plant, frequency),
                backward_difference_force(plant, frequency))


def _response(obj: str, frequency: float, *, contact: str, timestep: float = 5e-4):
    return _measured(obj, frequency, contact, timestep)[0]


def _within(response) -> bool:
    return abs(response.amplitude_error) <= AMPLITUDE and abs(response.phase_error) <= PHASE


@pytest.mark.parametrize("obj", ["soft", "nominal", "hard"])
def test_implicit_interface_follows_the_transfer_function_to_25_hz(obj):
    for frequency in (1.0, 10.0, 25.0):
        response = _response(obj, frequency, contact="implicit")
        assert _within(response), (obj, frequency, response.amplitude_error,
                                   response.phase_error)


@pytest.mark.parametrize("obj", ["soft", "nominal", "hard"])
def test_implicit_interface_is_the_documented_physics_under_implicit_euler_to_50_hz(obj):
    """Against the same F/V with the mechanics' s as implicit Euler's backward difference
    (sweep.backward_difference_force): within 1 % and 0.5 deg from 1 to 50 Hz (measured at
    most 0.62 %, 0.17 deg with scripts/contact_band.py; hard's -0.4 % at every frequency is
    the contact's own remaining series compliance, 5000 N/m against some 1.2e6 N/m). So what
    is left against the continuous closed form at 50 Hz (+3..4 %) is the integrator's
    first-order error, not the contact; the soft contact misses this discrete form as it
    misses the continuous one."""
    for frequency in (1.0, 10.0, 25.0, 50.0):
        response, discrete = _measured(obj, frequency, "implicit")
        ratio = response.gain / discrete
        assert abs(abs(ratio) - 1) <= 0.01, (frequency, abs(ratio))
        assert abs(np.degrees(np.angle(ratio))) <= 0.5, (frequency, np.angle(ratio))
    response, discrete = _measured(obj, 25.0, "soft")
    ratio = response.gain / discrete
    assert abs(abs(ratio) - 1) > 0.01 or abs(np.degrees(np.angle(ratio))) > 0.5


@pytest.mark.parametrize("obj", ["soft", "nominal", "hard"])
def test_todays_contact_is_the_compliant_element_in_the_band(obj):
    """The defect, documented: the same sweep on today's contact fails the bounds at 25 Hz
    on every object (measured: soft +4.0 %, nominal -22.6 % and +13 deg, hard -21.2 % and
    +10 deg, with the exact current update)."""
    response = _response(obj, 25.0, contact="soft")
    assert not _within(response)
    if obj != "soft":  # the 20 g pad does not follow the jaw: some 20 % low, 10 deg ahead
        assert response.amplitude_error < -10 * AMPLITUDE
        assert response.phase_error > 2 * PHASE


def test_at_50_hz_the_error_is_the_integrators_first_order_one():
    """At 50 Hz the implicit interface is 3-4 % high at the default 0.5 ms step (implicit
    Euler's first-order error, not the contact's), and within the bounds at 0.25 ms; today's
    contact stays some 50 deg off at 0.25 ms (the note: it needs ~0.1 ms at 25 Hz)."""
    default = _response("nominal", 50.0, contact="implicit")
    assert AMPLITUDE < default.amplitude_error < 2.5 * AMPLITUDE
    assert abs(default.phase_error) <= PHASE
    halved = _response("nominal", 50.0, contact="implicit", timestep=2.5e-4)
    assert _within(halved), (halved.amplitude_error, halved.phase_error)
    assert halved.amplitude_error < 0.6 * default.amplitude_error  # first order in h
    today = _response("nominal", 50.0, contact="soft", timestep=2.5e-4)
    assert not _within(today)


@pytest.mark.parametrize("obj", ["soft", "nominal", "hard"])
def test_full_voltage_reversal_at_10_N_reads_the_closed_form(obj):
    with Plant.make(object=obj, contact="implicit", current_update="exact") as plant:
        _, readings, closed = switch_reading(plant)
    assert np.max(np.abs(readings - closed) / np.abs(closed)) <= SWITCH
    with Plant.make(object=obj, contact="soft", current_update="exact") as plant:
        _, readings, closed = switch_reading(plant)
    # today's contact: the +24 V jolt throws the 20 g pad off the jaw (the reading falls
    # to 0 within a few ms)
    assert np.max(np.abs(readings - closed) / np.abs(closed)) > 10 * SWITCH


@pytest.mark.parametrize("obj", ["nominal", "hard"])
def test_implicit_interface_is_stable_at_the_end_stops_under_full_voltage(obj):
    """Full voltage into the object for 5 s (nominal bottoms out on its 60 mm stop, hard
    stalls on its spring), then full reverse onto the carriage's open stop: no MuJoCo
    warning, a finite state, the stall force N·Km·V/R (within 1 %) where the spring holds
    it."""
    with Plant.make(object=obj, contact="implicit") as plant:
        plant.voltage = 24.0
        plant.step(10000)
        stall = plant.contact_force
        plant.voltage = -24.0
        plant.step(6000)
        assert plant.state_finite
        assert not any(w.number for w in plant.data.warning)
        assert plant.jaw_position == pytest.approx(plant.jaw_range[0], abs=1e-3)
    if obj == "nominal":  # 60 mm of squeeze: the stall (151 N) is past its stop
        assert stall > 60.0
    else:
        assert stall == pytest.approx(2 * np.pi / 0.05 * 0.1 * 24.0 / 2.0, rel=0.01)


def test_contact_option_resolves_by_one_rule_and_is_checked():
    from pso_mujoco.model.params import SimParams
    from pso_mujoco.model.scene import SceneConfig, load_model

    assert SceneConfig.make().contact == "implicit"  # the default since issue 23
    assert load_model(SceneConfig.make()).opt.integrator == mujoco.mjtIntegrator.mjINT_DISCRETE
    assert load_model(SceneConfig.make(contact="soft")).opt.integrator == \
        mujoco.mjtIntegrator.mjINT_EULER
    # where the discrete integrator cannot run the scene, the rule gives "soft"
    assert SceneConfig.make(object="sponge").contact == "soft"
    from pso_mujoco.model.params import ScrewParams as _Screw

    assert SceneConfig.make(screw=_Screw(coulomb_friction=1.0)).contact == "soft"
    fast = SimParams(timestep=5e-4, integrator="implicitfast")
    assert SceneConfig.make(sim=fast).contact == "soft"
    with pytest.raises(ValueError, match="contact='implicit' runs MuJoCo's discrete "
                                         "integrator, so sim.integrator must be 'euler'"):
        SceneConfig.make(sim=fast, contact="implicit")
    with pytest.raises(ValueError, match="unknown contact 'implict'.*did you mean 'implicit'"):
        SceneConfig.make(contact="implict")
    from pso_mujoco.model.params import ScrewParams

    with pytest.raises(ValueError, match="contact='implicit' with screw thread friction"):
        SceneConfig.make(contact="implicit", screw=ScrewParams(coulomb_friction=1.0))
    with pytest.raises(ValueError, match="contact='implicit' with the 'sponge' object is "
                                         "refused: MuJoCo's discrete integrator"):
        SceneConfig.make(object="sponge", contact="implicit")
    assert SceneConfig.make(object="gel", contact="implicit").contact == "implicit"


@pytest.mark.parametrize("obj", ["soft", "nominal", "hard"])
def test_implicit_interface_holds_the_pad_under_the_bang_bang_envelope(obj):
    """Closed loop, the controller in the step: the nominal optimum and a relay that
    bang-bangs at ±24 V through the hold. With contact="implicit" no cycle fails, no
    reading is held over as implausible, MuJoCo warns of nothing, and in the hold the pad
    never leaves the jaw (the reading stays above the band's lower edge, 8 N, less
    0.3 N); today's contact throws the pad off under the relay on nominal and hard (the
    reading falls to 0 in the hold)."""
    from pso_mujoco.control.cycle import GripCycle, Phase
    from pso_mujoco.control.types import ImpedanceParams
    from pso_mujoco.evaluate.online import InStepEvaluator

    good, relay = ImpedanceParams(m=0.01, b=15.4, k=5.4), ImpedanceParams(m=0.01, b=0.01, k=0.01)

    def hold_minimum(contact: str, params: ImpedanceParams) -> float:
        with Plant.make(object=obj, contact=contact) as plant, InStepEvaluator(
                plant=plant, cycle=GripCycle(hold_time=0.3)) as evaluator:
            trace = evaluator.record(20_000)
            result = evaluator.run_cycle(params)
            assert not result.failed and result.glitches == 0 and result.reached_band
            assert not any(w.number for w in plant.data.warning)
            holding = trace.column("phase") == int(Phase.HOLDING)
            return float(trace.column("force")[holding].min())

    for params in (good, relay):
        assert hold_minimum("implicit", params) > 7.7
    if obj != "soft":
        assert hold_minimum("soft", relay) == 0.0


def test_implicit_interface_integrates_both_motor_backends_alike():
    """Under Euler the native dcmotor and the callback with the exact current update agree
    to 1e-15 (tests/test_plant.py checks 1e-6). The discrete integrator also puts the
    actuators' own derivatives into its metric, which the dcmotor has and the callback's
    user dynamics do not: measured 3.1e-5 of the peak jaw speed, 4.0e-6 of the peak force,
    1.1e-6 of the travel and 3.1e-7 of the current on this profile; held here at 1e-4, and
    the readings at 1e-5."""
    import math

    from pso_mujoco.model.openloop import run_open_loop

    def profile(t: float) -> float:
        return 24.0 if t < 0.4 else (-6.0 if t < 0.5 else 6.0 + 18.0 * math.sin(30.0 * t))

    callback, native = (run_open_loop(voltage=profile, duration=1.0, object="hard",
                                      motor=motor, current_update="exact", contact="implicit")
                        for motor in ("callback", "native"))
    for field, within in (("current", 1e-5), ("jaw_position", 1e-5), ("jaw_velocity", 1e-4),
                          ("contact_force", 1e-5)):
        a, b = getattr(callback, field), getattr(native, field)
        assert np.max(np.abs(b)) > 0, field
        assert 0 < np.max(np.abs(a - b)) <= within * np.max(np.abs(b)), field


@pytest.mark.parametrize(("contact", "obj"), [("soft", "nominal"), ("soft", "hard"),
                                              ("implicit", "nominal"), ("implicit", "hard")])
def test_the_interfaces_static_stiffness_is_what_params_says(contact, obj):
    """Force over penetration (jaw travel past the touch, less the pad's squeeze) 2 s into
    a held 2 V and then 16 V (the pad settles in milliseconds; the force still creeps),
    against params' measured figures, within 5 %."""
    from pso_mujoco.model.params import IMPLICIT_CONTACT_STIFFNESS, SOFT_CONTACT_STIFFNESS

    expected = (SOFT_CONTACT_STIFFNESS if contact == "soft"
                else IMPLICIT_CONTACT_STIFFNESS[obj])
    with Plant.make(object=obj, contact=contact) as plant:
        plant.voltage = 24.0
        plant.step(600)  # into contact
        for volts in (2.0, 16.0):
            plant.voltage = volts
            plant.step(4000)
            penetration = (plant.jaw_position - plant.contact_travel
                           - plant.object_compression)
            assert plant.contact_force / penetration == pytest.approx(expected, rel=0.05)


def test_the_band_script_prints_the_table_and_refuses_bad_input(capsys):
    import importlib.util
    import pathlib

    path = pathlib.Path(__file__).parents[1] / "scripts" / "contact_band.py"
    spec = importlib.util.spec_from_file_location("contact_band", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    assert script.main(["--frequencies", "25", "--contacts", "implicit"]) == 0
    rows = [line for line in capsys.readouterr().out.splitlines() if "| nominal |" in line]
    assert len(rows) == 1 and "| implicit | 25 |" in rows[0]
    with pytest.raises(SystemExit) as exit_:
        script.main(["--frequencies", "0"])
    assert exit_.value.code == 2
    assert "argument --frequencies: a frequency must be in (0, 200] Hz, got '0'" in (
        capsys.readouterr().err)


def test_implicit_interface_is_stable_at_the_closed_end_stop_with_no_object():
    """The object removed, full voltage onto the carriage's closed stop (100 mm) for 1 s
    and back onto the open one: no warning, a finite state, each stop reached."""
    with Plant.make(object="nominal", contact="implicit") as plant:
        plant.set_object_present(False)
        for volts, stop in ((24.0, plant.jaw_range[1]), (-24.0, plant.jaw_range[0])):
            plant.voltage = volts
            plant.step(6000)
            assert plant.state_finite and not any(w.number for w in plant.data.warning)
            assert plant.jaw_position == pytest.approx(stop, abs=1e-3)
            assert plant.contact_force == 0.0


def test_the_job_summary_names_the_interface_it_ran():
    """The summary's "contact": the default interface on a spring object, Euler on the
    sponge (resolve_contact's rule), and a plant file's [simulation] contact."""
    from pso_mujoco.job import JobConfig, run_job
    from pso_mujoco.model.plantfile import PlantSpec
    from pso_mujoco.outputs import summary

    def contact(**options) -> str:
        result = run_job(JobConfig(controller="fixed", final_hold=0.2, **options))
        return summary(result, video=None, figure="")["contact"]

    assert contact(object="nominal") == "implicit"
    assert contact(object="sponge") == "soft"
    assert contact(object="nominal", plant=PlantSpec(contact="soft")) == "soft"
