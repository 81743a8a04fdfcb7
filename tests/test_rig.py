"""The virtual rig over a pty: tuning through the wire, link faults, the command line.

* ``pso-rig --virtual tune`` gives the in-process job's summary and CSV (``grip.py
  --no-video``, the same seed) bit for bit, but for the wall clock and the output paths;
  another tuner (CMA-ES) through :class:`RigEvaluator` gives the in-process reports bit for
  bit too.
* Faults injected on the virtual rig's link: corrupted bytes (retried: the same results
  bit for bit), a dropped link (the rig's watchdog cuts force control within its stated
  ticks and opens the jaw; the cycle fails "link lost", learning goes on), a stalled rig
  (the host aborts the cycle; it fails, the rig recovers, learning goes on).
* The command line: flash-info, grip, record, the scripts (its bad input and a missing
  port are rows of tests/test_bad_input.py's table).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from pso_mujoco import cli, rigcli
from pso_mujoco.control.types import NOMINAL_OPTIMUM
from pso_mujoco.evaluate.online import InStepEvaluator
from pso_mujoco.model.plant import Plant
from pso_mujoco.rig.host import RigEvaluator, RigLink, RigLinkError
from pso_mujoco.rig.protocol import HEARTBEAT_TIMEOUT_TICKS
from pso_mujoco.rig.virtual import spawn
from pso_mujoco.tune.pso import PSOConfig
from pso_mujoco.tune.tuner import OnlineTuner, TunerConfig

WALL = {"wall_time_s", "realtime_factor", "figure", "trace"}
# The host cannot know a rig's physics: its summary's "contact" is null (docs/job.md)
LOCAL = WALL | {"contact"}


def test_rig_tune_gives_the_in_process_summary(tmp_path, capsys):
    small = ["--iterations", "2", "--particles", "3", "--seed", "3"]
    assert cli.main(["--object", "soft", "--no-video", "--out", str(tmp_path / "a"), *small]) == 0
    assert rigcli.main(["--virtual", "tune", "--object", "soft", "--out", str(tmp_path / "b"),
                        *small]) == 0
    a, b = (json.loads((tmp_path / d / "soft.json").read_text()) for d in "ab")
    assert a.keys() == b.keys()
    assert {k: v for k, v in a.items() if k not in LOCAL} == {
        k: v for k, v in b.items() if k not in LOCAL}
    assert (a["contact"], b["contact"]) == ("implicit", None)
    assert a["control_code"] == "c" and a["iterations"] == 2
    assert (tmp_path / "a" / "soft.csv").read_bytes() == (tmp_path / "b" / "soft.csv").read_bytes()
    assert (tmp_path / "b" / "soft.png").stat().st_size > 0


def _tuner(evaluator, rng, tuner="pso"):
    return OnlineTuner(evaluator=evaluator, rng=rng, config=TunerConfig(
        tuner=tuner, pso=PSOConfig(particles=3, iterations=2)))


def _reports(tuner):
    return [(r.best_cost, r.best, list(r.costs), r.sim_time, r.failures)
            for r in (tuner.step_iteration() for _ in range(2))]


def test_another_tuner_through_the_wire_is_bit_identical():
    with Plant.make(object="nominal") as plant, InStepEvaluator(
            plant=plant, rng=np.random.default_rng(5)) as evaluator:
        here = _reports(_tuner(evaluator, np.random.default_rng(5), "cma"))
    with spawn(object="nominal") as port, RigLink(port=port) as link:
        there = _reports(_tuner(RigEvaluator(link=link), np.random.default_rng(5), "cma"))
        # Then one cycle with its trace and the per-tick telemetry, every 10th tick.
        result, rows = link.run_cycle(NOMINAL_OPTIMUM.as_tuple(), cycle_id=1000, record=True,
                                      telemetry=True, decimation=10)
        telemetry = [frame for _, frame in link.telemetry]
    assert here == there
    assert result.failure == 0 and result.trace_rows == len(rows) > 100
    by_tick = {int(round(row.t * 1e3)): row for row in rows}
    ticks = [frame.tick for frame in telemetry]
    assert len(ticks) > 100 and ticks == sorted(set(ticks))
    for frame in telemetry:  # f32 copies of the trace's rows
        row = by_tick[frame.tick]
        assert (frame.force, frame.voltage) == tuple(
            float(np.float32(v)) for v in (row.force, row.voltage))


def test_corrupted_bytes_are_retried_to_the_same_results():
    with Plant.make(object="soft") as plant, InStepEvaluator(
            plant=plant, rng=np.random.default_rng(1)) as evaluator:
        clean = _reports(_tuner(evaluator, np.random.default_rng(1)))
    with spawn(object="soft", link_faults=("corrupt:0.15", "seed:4")) as port, \
            RigLink(port=port, reply_timeout=0.05) as link:
        noisy = _reports(_tuner(RigEvaluator(link=link), np.random.default_rng(1)))
        status = link.get_status()
        assert link.retransmits > 0 and status.rx_errors > 0  # the faults did happen
        assert link.decoder.rx_errors > 0
    assert noisy == clean


def _cycles(link, n, **settings):
    evaluator = RigEvaluator(link=link, **settings)
    return evaluator, evaluator.run_cycles([NOMINAL_OPTIMUM] * n)


def test_a_dropped_link_trips_the_watchdog_and_learning_goes_on():
    # Real-time pacing (1 kHz of wall clock, the firmware's watchdog in ticks), the nominal
    # object and a short hold: three cycles of about 0.6 s; the link drops both ways for
    # 0.5 s from the second cycle's start.
    lines = []
    with spawn(object="nominal", realtime=True, link_faults=("drop:2:0.5",)) as port, \
            RigLink(port=port, stall_timeout=1.0, log=lines.append) as link:
        evaluator, results = _cycles(link, 2, hold_time=0.2)
        status = link.get_status()  # after the lost cycle's recovery
        results += evaluator.run_cycles([NOMINAL_OPTIMUM])
        faults = list(link.faults)
    first, lost, after = results
    assert not first.failed and not after.failed
    assert lost.failed.startswith("link lost: ") and lost.recovery == "opened"
    assert math.isinf(lost.cost)
    # The stated bound: force control stopped 200 ticks after the last host frame, at the
    # virtual rig's next look (every 10 ticks). (Its FAULT frame went into the dead link.)
    ticks = int(lost.failed.split()[2])
    assert HEARTBEAT_TIMEOUT_TICKS <= ticks < HEARTBEAT_TIMEOUT_TICKS + 10
    assert not [f for f in faults if f.code == 1]
    assert status.watchdog_trips == 1 and status.voltage == 0.0  # the drive is cut
    (recovery,) = evaluator.recoveries
    assert recovery.reason == lost.failed and recovery.cycle == 1
    assert abs(recovery.jaw_position - evaluator.cycle.open_position) <= \
        evaluator.cycle.open_tolerance  # the jaw is open
    assert after.ise == pytest.approx(first.ise, rel=0.05)  # the next grips as before
    assert len(lines) <= 1, lines  # the host's one line, if it saw the silence too


def test_a_stalled_rig_gives_a_failed_cycle_and_learning_goes_on():
    lines = []
    with spawn(object="soft", link_faults=("stall:2:1.5",)) as port, \
            RigLink(port=port, stall_timeout=0.5, log=lines.append) as link:
        evaluator, results = _cycles(link, 3)
    first, stalled, after = results
    assert stalled.failed == "aborted by the host: the host gave up waiting"
    assert stalled.recovery == "opened" and not first.failed and not after.failed
    assert [r.reason for r in evaluator.recoveries] == [stalled.failed]
    assert sum("sent nothing" in line for line in lines) == 1  # one clear line
    assert after.ise == pytest.approx(first.ise, rel=0.05)


def test_a_dead_link_is_reported_in_one_line():
    with spawn(object="soft", link_faults=("drop:2:30",)) as port, \
            RigLink(port=port, stall_timeout=0.3, reply_timeout=0.05, retries=2) as link:
        evaluator, (first,) = _cycles(link, 1)
        with pytest.raises(RigLinkError) as error:
            evaluator.run_cycles([NOMINAL_OPTIMUM])
    assert not first.failed
    message = str(error.value)
    assert "did not answer ABORT: 21 tries over" in message and "\n" not in message


def test_grip_record_and_flash_info(tmp_path, capsys):
    from pso_mujoco.evaluate.recording import record_log
    from pso_mujoco.model.identify import read_log

    assert rigcli.main(["--virtual", "flash-info"]) == 0
    out = capsys.readouterr().out
    assert "pso_mujoco virtual rig" in out and "200 ticks" in out
    csv = tmp_path / "grip.csv"
    assert rigcli.main(["--virtual", "grip", "--impedance", "0.01", "15.4", "5.4", "--hold",
                        "0.5", "--csv", str(csv)]) == 0
    assert "ISE" in capsys.readouterr().out and csv.read_text().count("\n") > 500
    log = tmp_path / "log.csv"
    assert rigcli.main(["--virtual", "--object", "nominal", "record", str(log),
                        "--no-contact"]) == 0
    got, want = read_log(log), record_log(object="nominal", contact=False)
    for name in ("t", "voltage", "current", "angle", "force"):
        assert np.array_equal(getattr(got, name), getattr(want, name)), name


def test_the_script_and_the_console_script_run_the_rig_cli():
    from importlib.metadata import entry_points

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    (script,) = [e for e in entry_points(group="console_scripts") if e.name == "pso-rig"]
    assert script.load() is rigcli.console_main  # main(prog="pso-rig")
    code = subprocess.run([sys.executable, os.path.join(root, "scripts", "rig.py"), "--help"],
                          capture_output=True, text=True)
    assert code.returncode == 0 and "flash-info" in code.stdout


def test_the_virtual_rig_runs_a_plant_files_whole_rig(tmp_path):
    """A plant file's [servo] and [rig] reach the virtual rig's controller as they reach the
    job's (ControllerConfig.for_spec): its servo's bandwidth, band and force limit."""
    from pso_mujoco.control import ControllerConfig
    from pso_mujoco.model.plantfile import load_plant
    from pso_mujoco.rig import protocol as P
    from pso_mujoco.rig.virtual import VirtualBackend

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    text = open(os.path.join(root, "examples", "small12v.toml")).read()
    path = tmp_path / "rig.toml"
    path.write_text(text + '\n[servo]\nbandwidth = "150 rad/s"\n\n[rig]\n'
                    'force_band = "1.5 N"\nload_cell_rating = "100 N"\n')
    spec = load_plant(str(path))
    backend = VirtualBackend(object="firm", plant=spec)
    try:
        backend.configure(P.Configure(10.0, 1.0, 0.01, math.nan, math.nan, 1, 0))
        expected = ControllerConfig.for_spec(spec, objects=(backend.object,))
        got = backend.evaluator.controller_config
        assert got == expected
        assert (got.error_upper, got.force_limit) == (1.5, 100.0)
        assert got.kp != ControllerConfig.for_plant(spec.motor, spec.drive).kp  # [servo]'s
        assert backend.period == spec.rig.control_period
    finally:
        backend.close()
