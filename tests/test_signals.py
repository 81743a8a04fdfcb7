"""Every command stops cleanly (issue 19, part 2), and Ray is embedded or a cluster as asked
(part 3).

Real signals to real processes. Each command starts in a session of its own
(``start_new_session``), with SIGINT at the terminal's default (a background job, as CI
runs us, inherits it ignored), and once it has really started work (its first finished
run, its log's first iteration, its fit) it gets one of the three ways a command is
stopped: Ctrl-C (SIGINT to its process group: its workers get it too), SIGINT to it alone
(``timeout -s INT``), SIGTERM to it alone (``timeout``, ``kill``, schedulers). Then it
exits within seconds with 130 or 143 and no traceback; no process of its session is left
(its worker processes, the embedded Ray instance's processes: found in /proc by session
id); what it finished is kept, and reused by the next run; nothing is half-written.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent

#: way -> (signal, to the whole process group)
WAYS = {"ctrl-c": (signal.SIGINT, True), "sigint": (signal.SIGINT, False),
        "sigterm": (signal.SIGTERM, False)}
STATUS = {signal.SIGINT: 130, signal.SIGTERM: 143}
STOP_WITHIN = 10.0  # s from the signal to the exit (a study run below lasts far longer)
READY_WITHIN = 180.0  # s for a command to start work on a busy machine


# --- running a command, signalling it, and what it left --------------------------------------
def _start(argv: list[str], folder: Path, env: dict | None = None) -> subprocess.Popen:
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / "stdout", "w") as out, open(folder / "stderr", "w") as err:
        return subprocess.Popen(
            [sys.executable, *argv], cwd=ROOT, stdout=out, stderr=err,
            env={**os.environ, "MUJOCO_GL": "egl", "RAY_USAGE_STATS_ENABLED": "0",
                 **(env or {})},
            start_new_session=True,
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _session(sid: int) -> list[str]:
    """The live processes of session ``sid`` (zombies have ended): 'pid command' each."""
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            command = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ")
        except OSError:  # gone meanwhile
            continue
        fields = stat.rsplit(")", 1)[1].split()  # after "pid (comm)": state ppid pgrp session
        if int(fields[3]) == sid and fields[0] != "Z":
            found.append(f"{entry} {command.decode(errors='replace')[:160]}")
    return found


def _running(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _kill_session(sid: int) -> None:
    for line in _session(sid):
        with contextlib.suppress(OSError):
            os.kill(int(line.split()[0]), signal.SIGKILL)


@dataclass
class Case:
    """One command started to be stopped one way."""

    way: str
    folder: Path  # its own: stdout, stderr and whatever it writes
    process: subprocess.Popen
    kept: object = None  # what it had finished when signalled (the test's snapshot)
    stderr: str = ""


def _three_ways(tmp_path: Path, argv, ready, *, kept=lambda folder: None, what: str,
                env: dict | None = None, ways=tuple(WAYS)) -> list[Case]:
    """The command ``argv(folder)`` started once per way, all at once (so that their
    startups overlap); each signalled its way as soon as ``ready(folder, pid)``, with
    ``kept(folder)`` noted then; each checked to stop cleanly: within STOP_WITHIN s, with
    130 or 143, no traceback on stderr, no process of its session left."""
    cases: list[Case] = []
    try:
        for way in ways:
            folder = tmp_path / way
            cases.append(Case(way, folder, _start(argv(folder), folder, env)))
        sent: dict[str, float] = {}
        deadline = time.monotonic() + READY_WITHIN
        while len(sent) < len(cases):
            for case in cases:
                if case.way in sent:
                    continue
                if ready(case.folder, case.process.pid):
                    case.kept = kept(case.folder)
                    signum, group = WAYS[case.way]
                    (os.killpg if group else os.kill)(case.process.pid, signum)
                    sent[case.way] = time.monotonic()
                elif case.process.poll() is not None:
                    pytest.fail(f"{case.way}: exited ({case.process.returncode}) before "
                                f"{what}:\n{(case.folder / 'stderr').read_text()[-3000:]}")
            assert time.monotonic() < deadline, f"no {what} within {READY_WITHIN:.0f} s"
            time.sleep(0.05)
        for case in cases:
            _check_stopped(case, sent[case.way])
    finally:
        for case in cases:
            _kill_session(case.process.pid)
            if case.process.poll() is None:
                case.process.kill()
            case.process.wait()
    return cases


def _check_stopped(case: Case, sent: float) -> None:
    try:
        case.process.wait(timeout=max(0.0, sent + STOP_WITHIN - time.monotonic()))
    except subprocess.TimeoutExpired:
        pytest.fail(f"{case.way}: still running {STOP_WITHIN:.0f} s after the signal: "
                    f"{_session(case.process.pid)}")
    took = time.monotonic() - sent
    case.stderr = (case.folder / "stderr").read_text()
    status = STATUS[WAYS[case.way][0]]
    assert case.process.returncode == status, \
        f"{case.way}: exit {case.process.returncode}, not {status}:\n{case.stderr}"
    assert "Traceback" not in case.stderr, f"{case.way}:\n{case.stderr}"
    deadline = time.monotonic() + 5.0  # a helper that ends on its parent's exit (EOF)
    while (left := _session(case.process.pid)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not left, f"{case.way}: processes left behind, exit {took:.1f} s after the " \
                     f"signal: {left}"


def _last_line(case: Case) -> str:
    return case.stderr.strip().splitlines()[-1]


def _workers(sid: int) -> list[str]:
    """The multiprocessing workers of session ``sid``."""
    return [line for line in _session(sid) if "multiprocessing.spawn" in line]


def _half_written(folder: Path) -> list[Path]:
    """Temporary files of atomic writes (pso_mujoco.atomic) left anywhere under ``folder``."""
    return [path for path in folder.rglob(".tmp-*")]


def _records(out: Path) -> dict[str, int]:
    """A study's finished runs: file name -> modification time (ns). Not the atomic
    writer's ".tmp-*.json" (a record being written; it becomes a run's file by a rename
    with its mtime, so counting it made the snapshot race the rename: seen once in CI)."""
    return {path.name: path.stat().st_mtime_ns for path in (out / "runs").glob("*.json")
            if not path.name.startswith(".")}


def _script(name: str):
    spec = importlib.util.spec_from_file_location(f"{name}_script", ROOT / "scripts"
                                                  / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# --- study.py: local worker processes, and an embedded Ray instance ---------------------------
# On the pure-numpy toy plant (no MuJoCo import in the workers: quick to start): two runs of
# the fixed controller (milliseconds), then two of the hybrid tuned for 400 x 10 cycles
# (half a minute each, far more than STOP_WITHIN). Signalled once the quick ones are kept,
# the study has a run in flight on each of its two workers.
BUDGET = ["--plant", "toy", "--seeds", "2", "--iterations", "400", "--particles", "10"]
STUDY = ["scripts/study.py", "--controllers", "fixed,hybrid", *BUDGET, "--workers", "2",
         "--no-progress"]


def _study_stops_and_resumes(tmp_path: Path, *extra: str, env: dict | None = None
                             ) -> list[Case]:
    cases = _three_ways(tmp_path, lambda folder: [*STUDY, "--out", str(folder / "out"),
                                                  *extra],
                        lambda folder, _: len(_records(folder / "out")) >= 2,
                        kept=lambda folder: _records(folder / "out"), what="two finished runs",
                        env=env)
    study = _script("study")
    for case in cases:
        out = case.folder / "out"
        assert _last_line(case) == (
            f"study.py: interrupted: 2 finished runs kept in {out}/runs; rerun the same "
            "command to resume"), f"{case.way}:\n{case.stderr}"
        assert _records(out) == case.kept, f"{case.way}: the runs in flight finished"
        assert not _half_written(out) and not (out / "results.csv").exists(), case.way
        # The next run reuses both (the same configurations: the same keys), rewriting none.
        again = study.main(["--controllers", "fixed", *BUDGET, "--workers", "1", "--out",
                            str(out), "--no-progress"])
        assert (again.reused, again.ran, again.failed) == (2, 0, 0), case.way
        assert _records(out) == case.kept, case.way
    return cases


def test_study_on_local_workers_stops_cleanly_and_resumes(tmp_path):
    _study_stops_and_resumes(tmp_path)


@pytest.fixture
def ray_temp():
    """A Ray temporary folder of this test's own (RAY_TMPDIR), with a stale
    ray_current_cluster in it: the record of a cluster long gone, at a dead address. Short,
    for the Unix sockets Ray puts under it (at most 107 characters)."""
    pytest.importorskip("ray")
    folder = Path(tempfile.mkdtemp(prefix="ray-", dir="/tmp"))
    (folder / "ray").mkdir()
    (folder / "ray" / "ray_current_cluster").write_text("127.0.0.1:1\n")
    yield folder
    import shutil

    shutil.rmtree(folder, ignore_errors=True)


def test_study_on_embedded_ray_ignores_a_stale_cluster_and_stops_cleanly(tmp_path,
                                                                       ray_temp):
    """--backend ray without an address starts a new local instance: a stale recorded
    cluster is not joined (before: "cannot start Ray: When connecting to an existing
    cluster, num_cpus and num_gpus must not be provided"), and a signal stops the instance's
    processes (its raylet, GCS and workers: in the study's session) with the study."""
    cases = _study_stops_and_resumes(tmp_path, "--backend", "ray",
                                     env={"RAY_TMPDIR": str(ray_temp)})
    for case in cases:
        assert "Started a local Ray instance" in case.stderr, case.way
    assert (ray_temp / "ray" / "ray_current_cluster").read_text() == "127.0.0.1:1\n"


# --- the Ray address ---------------------------------------------------------------------------
@pytest.fixture
def not_ray():
    """host:port of a TCP server that answers like a web server, not a Ray cluster."""
    server = socket.create_server(("127.0.0.1", 0))
    stop = threading.Event()

    def answer():
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                connection, _ = server.accept()
            except OSError:
                continue
            with connection:
                connection.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")

    thread = threading.Thread(target=answer, daemon=True)
    thread.start()
    yield f"127.0.0.1:{server.getsockname()[1]}"
    stop.set()
    thread.join()
    server.close()


@pytest.mark.parametrize("given", ["--address", "RAY_ADDRESS"])
@pytest.mark.parametrize("where", ["dead", "not ray"])
def test_an_unreachable_ray_cluster_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch,
                                                           not_ray, given, where):
    """A dead address, or one where something other than Ray answers (ray.init would retry
    it for minutes), is refused at once."""
    pytest.importorskip("ray")
    address = {"dead": "127.0.0.1:1", "not ray": not_ray}[where]
    args = ["--address", address] if given == "--address" else []
    if given == "RAY_ADDRESS":
        monkeypatch.setenv("RAY_ADDRESS", address)
    start = time.monotonic()
    with pytest.raises(SystemExit) as stop:
        _script("study").main(["--plant", "toy", "--backend", "ray", *args, "--out",
                               str(tmp_path / "out")])
    took = time.monotonic() - start
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err.count("\n") == 1, err
    assert err.startswith(f"study.py: error: cannot reach the Ray cluster at {address!r}: "), err
    assert took < 10.0, f"{took:.0f} s to refuse {address}"
    assert not (tmp_path / "out").exists()  # nothing started


# --- realism.py and reproduce_paper.py: studies on the same runner ----------------------------
def test_realism_stops_cleanly(tmp_path):
    cases = _three_ways(tmp_path, lambda folder: [
        "scripts/realism.py", "--quick", "--workers", "2", "--no-progress", "--out",
        str(folder / "out"), "--docs", str(folder / "realism.md")],
        lambda folder, _: _records(folder / "out"), what="a finished run")
    for case in cases:
        assert _last_line(case).startswith(
            f"realism.py: interrupted: the finished runs are kept in {case.folder}/out/runs"
        ), f"{case.way}:\n{case.stderr}"
        assert _records(case.folder / "out") and not _half_written(case.folder), case.way
        assert not (case.folder / "realism.md").exists(), case.way


def test_reproduce_paper_stops_cleanly(tmp_path):
    """Signalled while its two workers are inside their first tasks (the MuJoCo plant's
    learning and adaptation: ten seconds each)."""
    busy: dict[Path, float] = {}

    def ready(folder: Path, pid: int) -> bool:  # two workers, then 1.5 s: into the tasks
        if len(_workers(pid)) == 2 and "running 8 on local with 2 workers" in (
                folder / "stderr").read_text():
            busy.setdefault(folder, time.monotonic())
        return folder in busy and time.monotonic() > busy[folder] + 1.5

    cases = _three_ways(tmp_path, lambda folder: [
        "scripts/reproduce_paper.py", "--quick", "--processes", "2", "--runs",
        str(folder / "runs"), "--out", str(folder / "report"), "--results",
        str(folder / "results.json")], ready, kept=lambda folder: _records(folder / "runs"),
        what="two busy workers")
    for case in cases:
        assert _last_line(case).startswith(
            "reproduce_paper.py: interrupted: the finished tasks are kept in"), case.stderr
        assert _records(case.folder / "runs") == case.kept, case.way
        assert not _half_written(case.folder), case.way
        assert not (case.folder / "report").exists(), case.way
        assert not (case.folder / "results.json").exists(), case.way


# --- grip.py and identify.py: one process ---------------------------------------------------
def test_grip_stops_cleanly_keeping_only_its_log(tmp_path):
    def ready(folder: Path, _) -> bool:
        log = folder / "out" / "nominal.log"
        return log.exists() and "iteration 1:" in log.read_text()

    cases = _three_ways(tmp_path, lambda folder: [
        "scripts/grip.py", "--object", "nominal", "--iterations", "12", "--particles", "6",
        "--no-video", "--out", str(folder / "out")], ready, what="a first iteration")
    for case in cases:
        last = _last_line(case)
        assert last.startswith("grip.py: interrupted after ") and "of 12 iterations" in last
        assert os.listdir(case.folder / "out") == ["nominal.log"], \
            f"{case.way}: no partial summary, figure or video"
        assert "interrupted after" in (case.folder / "out" / "nominal.log").read_text()


def test_grip_ctrl_c_while_writing_the_video_keeps_only_its_log(tmp_path):
    """Ctrl-C reaches ffmpeg too, which then fails the video's write: still an interrupt
    (before: "rendering failed", exit 1, the summary and figure left)."""
    def ready(folder: Path, pid: int) -> bool:
        return any("ffmpeg" in line for line in _session(pid))

    [case] = _three_ways(tmp_path, lambda folder: [
        "scripts/grip.py", "--object", "hard", "--iterations", "1", "--particles", "2",
        "--out", str(folder / "out")], ready, what="ffmpeg", ways=("ctrl-c",))
    assert _last_line(case).startswith("grip.py: interrupted after 1 of 1 iterations")
    assert os.listdir(case.folder / "out") == ["hard.log"], "no summary, figure or video"


@pytest.fixture(scope="module")
def recorded_log(tmp_path_factory) -> Path:
    """A log of the testbed (the paper's plant, with noise), as scripts/record.py writes."""
    from pso_mujoco.evaluate.recording import record_log
    from pso_mujoco.model.identify import write_log

    path = tmp_path_factory.mktemp("log") / "nominal.csv"
    write_log(str(path), record_log(noise=True, rng=np.random.default_rng(0)))
    return path


def test_identify_stops_cleanly_writing_nothing(tmp_path, recorded_log):
    fitting: dict[Path, float] = {}

    def ready(folder: Path, _) -> bool:  # 0.5 s into the fit (10 s or more)
        if "fitting" in (folder / "stdout").read_text():
            fitting.setdefault(folder, time.monotonic())
        return folder in fitting and time.monotonic() > fitting[folder] + 0.5

    def argv(folder: Path) -> list[str]:
        (folder / "out").mkdir(parents=True)
        return ["scripts/identify.py", str(recorded_log), "--out",
                str(folder / "out" / "fit.toml"), "--figure", str(folder / "out" / "fit.png")]

    for case in _three_ways(tmp_path, argv, ready, what="the fit"):
        assert case.stderr.strip().splitlines() == ["identify.py: interrupted"], case.stderr
        assert os.listdir(case.folder / "out") == [], \
            f"{case.way}: no plant file, no figure, no temporary file"


# --- the mechanism, in this process -------------------------------------------------------------
def _sleep(seconds: float) -> float:
    time.sleep(seconds)
    return seconds


def test_a_signal_in_a_critical_section_is_raised_at_its_end_and_once():
    from pso_mujoco.interrupt import Terminated, deferred, exit_code, stoppable

    before = signal.getsignal(signal.SIGTERM)  # SIG_DFL, or a handler an in-process ray.init
    finished = []                               # of an earlier test in this process left
    with pytest.raises(Terminated) as raised, stoppable():
        with deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)  # delivered: held, not raised here
            finished.append("section")
        finished.append("after")  # not reached: raised as the section ends
    assert finished == ["section"] and exit_code(raised.value) == 143
    with stoppable():  # a second signal while the first unwinds is not raised again
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
        except KeyboardInterrupt as interrupt:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)
            assert exit_code(interrupt) == 130  # the first signal's status
        else:
            pytest.fail("SIGINT did not interrupt")
    assert signal.getsignal(signal.SIGTERM) == before  # handlers put back


def test_a_command_run_with_sigint_ignored_keeps_it_ignored():
    from pso_mujoco.interrupt import stoppable

    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)  # nohup, a background job
    try:
        with stoppable():
            assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)
    finally:
        signal.signal(signal.SIGINT, previous)


def test_leaving_a_process_pool_by_an_interrupt_stops_its_busy_workers_at_once():
    import multiprocessing

    from pso_mujoco.interrupt import process_pool

    start = time.monotonic()
    with pytest.raises(KeyboardInterrupt), process_pool(2, grace=1.0) as pool:
        futures = [pool.submit(_sleep, 60.0) for _ in range(4)]  # two busy, two queued
        workers = list(multiprocessing.active_children())
        assert len(workers) == 2
        for worker in workers:  # they ignore SIGINT, inherited: from their first moment
            status = Path(f"/proc/{worker.pid}/status").read_text().splitlines()
            ignored = int(next(row for row in status if row.startswith("SigIgn:")).split()[1],
                          16)
            assert ignored & (1 << (signal.SIGINT - 1)), f"worker {worker.pid} takes SIGINT"
        raise KeyboardInterrupt
    assert time.monotonic() - start < 30.0  # not the 60 s the tasks would take
    # By /proc, not is_alive(): that reads "alive" when the pool's own thread reaped it first.
    assert not [worker.pid for worker in workers if _running(worker.pid)]
    assert all(future.done() for future in futures)  # cancelled, or failed: the pool is shut
    with process_pool(2) as pool:  # left normally, it waits for its tasks
        assert list(pool.map(_sleep, [0.01, 0.02])) == [0.01, 0.02]
