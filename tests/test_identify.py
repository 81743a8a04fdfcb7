"""Identification from a log (issue 14 item 4): scripts/record.py and scripts/identify.py.

A log recorded from the testbed with known, non-default parameters and realistic sensor noise
gives back every parameter within 2 %, as a plant file grip.py reads; a log without contact
says which parameters it cannot determine instead of inventing them; a bad log is one line
and exit 2.
"""

from __future__ import annotations

import importlib.util
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from pso_mujoco.evaluate.recording import record_log
from pso_mujoco.job import JobConfig
from pso_mujoco.model.identify import LOG_COLUMNS, MIN_SAMPLES, Log, Rig, fit, write_log
from pso_mujoco.model.params import _pad_damping
from pso_mujoco.model.plantfile import load_plant

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: A plant unlike the paper's: a smaller, faster motor on a 10 mm lead, a 800 N/m object.
PLANT = """
[motor]
resistance = "2.5 ohm"
inductance = "5 mH"
torque_constant = "0.05 N*m/A"
back_emf_constant = "0.05 V*s/rad"
viscous_friction = "4e-4 N*m*s/rad"
rotor_inertia = "3e-5 kg*m^2"
[drive]
lead = "10 mm"
supply_voltage = "24 V"
[objects.foam]
stiffness = "800 N/m"
max_compression = "60 mm"
"""
TRUE = {"resistance": 2.5, "inductance": 5e-3, "torque_constant": 0.05,
        "back_emf_constant": 0.05, "viscous_friction": 4e-4, "rotor_inertia": 3e-5}


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, os.path.join(ROOT, "scripts",
                                                                     f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


record, identify = _script("record"), _script("identify")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """(plant file, log) of the plant above, recorded with realistic noise by record.py."""
    folder = tmp_path_factory.mktemp("identify")
    plant = folder / "plant.toml"
    plant.write_text(PLANT)
    log = folder / "foam.csv"
    assert record.main([str(log), "--plant", str(plant), "--object", "foam", "--noise",
                        "--seed", "3"]) == 0
    return str(plant), str(log)


def test_a_noisy_log_gives_every_parameter_within_2_percent(recorded, capsys):
    plant, log = recorded
    out = log.replace(".csv", "-fit.toml")
    figure = log.replace(".csv", ".png")
    assert identify.main([log, "--plant", plant, "--out", out, "--figure", figure]) == 0
    printed = capsys.readouterr().out
    assert "95 % interval" in printed and "not identifiable" not in printed
    assert os.path.getsize(figure) > 10_000  # measured against fitted
    spec = load_plant(out)  # the plant file grip.py --plant reads
    for name, value in TRUE.items():
        assert getattr(spec.motor, name) == pytest.approx(value, rel=0.02), name
    assert spec.drive == load_plant(plant).drive
    found = spec.object("identified")
    assert found.stiffness == pytest.approx(800.0, rel=0.02)
    assert found.damping == pytest.approx(_pad_damping(800.0), rel=0.02)
    config = JobConfig(plant=load_plant(out), object="identified")  # servo placed, object named
    assert config.resolved_object.stiffness == found.stiffness


def test_the_readme_example_on_the_default_plant_says_what_it_cannot_determine(tmp_path):
    """docs/identification.md: ``record.py LOG --noise`` on the default plant,
    then ``identify.py LOG``: J is not identifiable (its pole is faster than a 2 kHz log
    resolves), so no plant file and exit 1, with one line. Under MuJoCo 4.2.0 the fit
    drifted J towards 0 off the Jacobian's null direction and its interval overflowed (a
    traceback); CI runs this under the locked and the oldest supported MuJoCo."""
    log, out = str(tmp_path / "nominal.csv"), str(tmp_path / "nominal.toml")
    run = [sys.executable, os.path.join(ROOT, "scripts", "record.py"), log, "--noise"]
    assert subprocess.run(run, capture_output=True, text=True).returncode == 0
    done = subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "identify.py"), log,
                           "--out", out, "--no-figure"], capture_output=True, text=True)
    assert done.returncode == 1, done.stderr
    assert "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines() == [
        "identify.py: no plant file: rotor_inertia not identifiable from this log; --fix "
        "what you know of them (a datasheet's)"]
    assert "rotor_inertia                  -" in done.stdout
    assert not os.path.exists(out)


def test_an_overflowing_fit_is_one_line_and_exit_1(tmp_path, capsys, monkeypatch):
    path = _write(tmp_path, "log.csv", _csv())

    def overflow(*args, **kwargs):
        raise OverflowError("math range error")

    monkeypatch.setattr("pso_mujoco.model.identify.fit", overflow)
    assert identify.main([path, "--no-figure", "--out", str(tmp_path / "x.toml")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"identify.py: the fit of {path} failed: OverflowError: math range error"]
    assert not os.path.exists(tmp_path / "x.toml")


def test_without_contact_the_fit_says_what_it_cannot_determine(tmp_path, capsys):
    spec = load_plant(_write(tmp_path, "plant.toml", PLANT))
    log = record_log(plant=spec, contact=False, noise=True, rng=np.random.default_rng(1))
    assert log.force.max() < 0.5  # the load cell sees nothing
    result = fit(log, Rig(lead=spec.drive.lead))
    for name in ("torque_constant", "viscous_friction", "rotor_inertia", "stiffness",
                 "damping"):
        estimate = result.estimates[name]
        assert estimate.value is None and estimate.status == "not identifiable", name
    assert "moves with" in result.estimates["torque_constant"].note
    for name in ("resistance", "inductance", "back_emf_constant"):  # the circuit is seen
        assert result.estimates[name].value == pytest.approx(TRUE[name], rel=0.02)
    assert result.motor() is None
    path = str(tmp_path / "free.csv")
    write_log(path, log)
    out = str(tmp_path / "free.toml")
    plant = str(tmp_path / "plant.toml")
    assert identify.main([path, "--plant", plant, "--out", out, "--no-figure"]) == 1
    err = capsys.readouterr().err
    assert "torque_constant, viscous_friction, rotor_inertia not identifiable" in err
    assert not os.path.exists(out), "no plant file with invented values"
    # Km = Kb (SI) fixes the torque's scale: then J and B are determined too.
    assert identify.main([path, "--plant", plant, "--out", out, "--no-figure",
                          "--km-equals-kb"]) == 0
    motor = load_plant(out).motor
    for name, value in TRUE.items():
        assert getattr(motor, name) == pytest.approx(value, rel=0.02), name
    # So does a datasheet's Km, given rather than fitted.
    given = fit(log, Rig(lead=spec.drive.lead), fixed={"torque_constant": 0.05})
    assert given.estimates["torque_constant"].status == "given"
    for name in ("viscous_friction", "rotor_inertia"):
        assert given.estimates[name].value == pytest.approx(TRUE[name], rel=0.02), name


def _write(folder, name: str, text: str) -> str:
    path = folder / name
    path.write_text(text)
    return str(path)


def _csv(rows: int = 400, *, header=LOG_COLUMNS, edit=None) -> str:
    t = np.arange(rows) * 1e-3
    data = np.column_stack([t, np.sin(t), 0.1 * np.sin(t), t, np.zeros(rows)])
    if edit is not None:
        edit(data)
    lines = [",".join(header)] + [",".join(repr(float(v)) for v in row) for row in data]
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(("text", "message"), [
    (_csv(header=("time_s", "voltage_V", "angle_rad", "force_N", "x")),
     "missing column current_A: expected a header with time_s, voltage_V, current_A"),
    (_csv(edit=lambda d: d.__setitem__((7, 0), d[5, 0])), "time_s is not increasing at data "
                                                           "row 8"),
    (_csv(edit=lambda d: d.__setitem__((12, 4), math.nan)),
     "column force_N has a non-finite value (NaN or inf) at data row 13"),
    (_csv(rows=MIN_SAMPLES - 1), f"{MIN_SAMPLES - 1} samples; the fit needs at least "
                                 f"{MIN_SAMPLES}"),
    (_csv(edit=lambda d: d.__setitem__((slice(100, None), 0), d[100:, 0] + 0.5)),
     "time_s is not uniformly sampled"),
    (_csv().replace("0.0\n", "zero\n", 1), "expected a number, got 'zero'"),
    ("", "empty: expected a header row"),
])
def test_a_bad_log_is_one_line_and_exit_2(tmp_path, capsys, text, message):
    path = _write(tmp_path, "bad.csv", text)
    assert identify.main([path, "--no-figure"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"identify.py: error: log {path}: "), err
    assert message in err
    assert sorted(os.listdir(tmp_path)) == ["bad.csv"], "nothing written"


def test_log_checks_hold_in_python_too():
    t = np.arange(300) * 1e-3
    with pytest.raises(ValueError, match="column angle_rad has a non-finite value"):
        Log(t, t, t, np.full(300, math.inf), t)


def test_record_rejects_bad_input_with_one_line(tmp_path, capsys):
    assert record.main([str(tmp_path / "x.csv"), "--object", "sponge"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown spring object 'sponge'" in err
    assert record.main([str(tmp_path / "nope" / "x.csv")]) == 2
    assert "cannot write" in capsys.readouterr().err


def test_the_recording_is_of_the_plant_as_its_file_says():
    """record_log builds the plant file's plant, its hardware realism included: a current
    limit caps the logged current, where the ideal drive's log goes past it."""
    from pso_mujoco.evaluate.recording import record_log
    from pso_mujoco.model.params import CurrentLimit
    from pso_mujoco.model.plantfile import PlantSpec

    ideal = record_log(plant=PlantSpec(), contact=False)
    limited = record_log(plant=PlantSpec(current_limit=CurrentLimit(3.0)), contact=False)
    assert np.abs(ideal.current).max() > 6.0
    assert np.abs(limited.current).max() <= 3.0
