"""The study engine: any study's runs, keyed by their configuration, run on local processes
or on Ray, resumable, with progress and a session record.

The engine runs a :class:`Definition` (its runs, each a :class:`Run`, and the function
that runs one); the grid study is :mod:`pso_mujoco.studies.grid`'s :class:`~pso_mujoco.
studies.grid.Study`, its one run :mod:`pso_mujoco.studies.run`'s :func:`~pso_mujoco.studies.
run.simulate`.

**Resumable.** Each finished run is written at once, atomically, to
``OUT/runs/KEY.json`` (:mod:`pso_mujoco.atomic`): an interrupted sweep loses nothing
finished, and a rerun reuses every run whose file is there and succeeded (it says how
many), and runs the rest, failed ones included. A run that raises is recorded as failed,
with its message, and the sweep goes on. Each sweep appends its counts, wall time and the
machine's load to ``OUT/sessions.json``.

**Backends.** ``local`` (default): ``workers`` processes started with multiprocessing's
'spawn' (MuJoCo's callbacks are process-global), or this process for one worker. ``ray``:
a new embedded Ray instance (``ray.init(address="local", num_cpus=workers,
include_dashboard=False)``, usage statistics off: never a cluster running, or recorded in
``/tmp/ray/ray_current_cluster``, on the machine), or the cluster at ``address`` (or
``RAY_ADDRESS``) only when one is given, one CPU per run. The
same grid gives the same table on every backend; only ``wall_s`` differs.

**Stopping.** An interrupt (Ctrl-C, or SIGTERM under :func:`pso_mujoco.interrupt.stoppable`)
abandons the runs in flight: the local workers (:func:`pso_mujoco.interrupt.process_pool`,
which ignore SIGINT) are terminated and joined, an embedded Ray instance is shut down, and
the interrupt propagates; every run finished before it is on disk, whole.

**Bad input** (an unknown name, an empty grid, a budget a tuner cannot run, an unwritable
results folder, Ray missing, its address unreachable or not a Ray cluster) raises
:class:`StudyError`, with a one-line message, before any run starts.

**Any study on the engine** (:class:`Definition`): a name, its runs (each a :class:`Run`:
a key, its configuration as data, its table columns and a one-line label), the module-level
function that runs one, and its outputs. :class:`~pso_mujoco.studies.grid.Study` (grids) is
one; the paper's reproduction
(:class:`pso_mujoco.studies.reproduction_study.ReproductionStudy`) is another. Both run on
the same backends, resume the same way and are listed in
:data:`pso_mujoco.studies.suites.SUITES`.

Imports no mujoco until a MuJoCo run is executed.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import signal
import socket
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, runtime_checkable

from pso_mujoco.atomic import atomic_output
from pso_mujoco.interrupt import Terminated, deferred, process_pool, reclaim, stopping
from pso_mujoco.model.params import _unknown_name_message
from pso_mujoco.provenance import versions

__all__ = [
    "BACKENDS",
    "Definition",
    "Progress",
    "RECORD_FIELDS",
    "Run",
    "SCHEMA",
    "StudyError",
    "StudyResult",
    "canonical_json",
    "check_backend",
    "load_records",
    "load_sessions",
    "record_session",
    "run_key",
    "run_study",
    "save_record",
    "stored_result",
    "sweep",
    "validate",
]

SCHEMA = 1  # the run record's layout: part of every key


#: The fields the runner puts in a run's record around what the run function returned.
RECORD_FIELDS = ("schema", "key", "config", "label", "status", "error", "traceback", "wall_s")


BACKENDS = ("local", "ray")


class StudyError(ValueError):
    """Bad input to a study, found before any run starts (a one-line message)."""


# --- the seam: what the runner runs -------------------------------------------------------
@runtime_checkable
class Run(Protocol):
    """One run of a study, as the runner sees it."""

    @property
    def key(self) -> str:
        """16 hex digits of the SHA-256 of :func:`canonical_json` of :meth:`as_dict`."""
        ...

    def as_dict(self) -> dict:
        """The full configuration as plain data (stored with the record, compared on reuse)."""
        ...

    def columns(self) -> dict:
        """The configuration as flat table columns."""
        ...

    @property
    def label(self) -> str:
        """A few words for the progress line."""
        ...


@runtime_checkable
class Definition(Protocol):
    """A study the runner can run: its runs, how one runs, what it writes."""

    name: str
    description: str

    def runs(self) -> list[Run]:
        """Every run, each once, in report order; StudyError on bad input."""
        ...

    @property
    def run_function(self) -> Callable[[Run], dict]:
        """The module-level function (it must pickle) that runs one: plain data out."""
        ...

    def write_outputs(self, result: StudyResult, *, command: str,
                      docs: Path | None) -> dict[str, Path]:
        """Write the study's outputs into ``result.out`` (and its page into ``docs``, where
        it has one and ``docs`` is given); what was written, by name."""
        ...


def run_key(config: Run) -> str:
    """The key of any run: a hash of its configuration (the one definition)."""
    return hashlib.sha256(canonical_json(config.as_dict()).encode()).hexdigest()[:16]


def canonical_json(value) -> str:
    """Sorted keys, no whitespace, ASCII: the same text for the same data everywhere."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=True)


def _check_folder(out: Path) -> None:
    try:
        (out / "runs").mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out / "runs", prefix=".probe-"):
            pass
    except OSError as error:
        raise StudyError(f"cannot write the results folder {str(out)!r}: "
                         f"{error.strerror or error}") from None


def _import_ray():
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    try:
        import ray
    except ImportError:
        raise StudyError("the ray backend needs Ray: pip install 'pso_mujoco[study]' "
                         "(or pip install 'ray>=2')") from None
    return ray


# An HTTP/2 client's connection preface and an empty SETTINGS frame (RFC 9113, 3.4): a Ray
# cluster (its GCS, or a ray:// client server) speaks gRPC, and answers with its own SETTINGS.
_HTTP2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes((0, 0, 0, 4, 0, 0, 0, 0, 0))


def _check_address(address: str, timeout: float = 3.0) -> None:
    """A Ray address (host:port or ray://host:port) answers as a gRPC server within
    ``timeout`` s: ray.init would retry an address that does not for minutes."""
    if address in ("auto", "local"):
        return
    target = address.split("://", 1)[1] if "://" in address else address
    host, _, port = target.rpartition(":")
    try:
        with socket.create_connection((host or "127.0.0.1", int(port)),
                                      timeout=timeout) as connection:
            connection.settimeout(timeout)
            connection.sendall(_HTTP2_PREFACE)
            head = connection.recv(9)  # the server's first frame header
    except (OSError, ValueError) as error:
        reason = getattr(error, "strerror", None) or str(error) or type(error).__name__
        raise StudyError(f"cannot reach the Ray cluster at {address!r}: {reason}") from None
    if len(head) < 4 or head[3] != 4:  # not an HTTP/2 SETTINGS frame
        raise StudyError(f"cannot reach the Ray cluster at {address!r}: what answers there "
                         "is not a Ray cluster (no gRPC)")


def validate(study: Definition, *, out: Path | None, backend: str = "local", workers: int = 2,
             address: str | None = None) -> list[Run]:
    """Check everything a run could trip on before it starts; the runs. Raises StudyError."""
    runs = study.runs()
    check_backend(out=out, backend=backend, workers=workers, address=address)
    return runs


def check_backend(*, out: Path | None, backend: str = "local", workers: int = 2,
                  address: str | None = None) -> None:
    """The backend, workers, Ray address and results folder; StudyError on bad ones."""
    if backend not in BACKENDS:
        raise StudyError(_unknown_name_message("backend", backend, BACKENDS))
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise StudyError(f"workers must be an int >= 1, got {workers!r}")
    if backend == "ray":
        _import_ray()
        if address:
            _check_address(address)
    elif address:
        raise StudyError("an address is for the ray backend: add --backend ray")
    if out is not None:
        _check_folder(Path(out))


def _attempt(run: Callable[[Run], dict], config: Run) -> dict:
    """A run's record: what ``run`` returned, or the error it raised; always returns."""
    start = time.perf_counter()
    record = {"schema": SCHEMA, "key": config.key, "config": config.as_dict(),
              "label": config.label, "status": "ok", "error": ""}
    try:
        record.update(run(config))
    except Exception as error:  # a failing run is recorded and the sweep goes on
        record["status"] = "failed"
        record["error"] = f"{type(error).__name__}: {' '.join(str(error).split())}"
        record["traceback"] = traceback.format_exc(limit=8)
    record["wall_s"] = time.perf_counter() - start
    return record


# --- storage -------------------------------------------------------------------------------
def _path(out: Path, key: str) -> Path:
    return Path(out) / "runs" / f"{key}.json"


def save_record(out: Path, record: dict) -> None:
    path = _path(out, record["key"])
    with deferred(), atomic_output(str(path)) as tmp:  # a finished run is kept whole
        Path(tmp).write_text(json.dumps(record, sort_keys=True, indent=1) + "\n")


def load_records(out: Path, runs: list[Run]) -> dict[str, dict]:
    """The stored records of ``runs`` (by key) whose configuration matches."""
    found = {}
    for config in runs:
        path = _path(out, config.key)
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if record.get("config") == json.loads(canonical_json(config.as_dict())):
            found[config.key] = record
    return found


def _now() -> str:
    import datetime

    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


def record_session(out: Path, session: dict) -> None:
    """Append one sweep's summary (date, command, backend, counts, wall_s) to
    ``OUT/sessions.json``, atomically: what a report rebuilt later quotes."""
    path = Path(out) / "sessions.json"
    sessions = load_sessions(out)
    sessions.append(session)
    with deferred(), atomic_output(str(path)) as tmp:
        Path(tmp).write_text(json.dumps(sessions, indent=1) + "\n")


def load_sessions(out: Path) -> list[dict]:
    try:
        return list(json.loads((Path(out) / "sessions.json").read_text()))
    except (OSError, ValueError):
        return []


# --- progress ------------------------------------------------------------------------------
class Progress:
    """Runs done, failed and time left for the whole grid: a bar on a terminal, else a line
    per finished run."""

    def __init__(self, *, total: int, reused: int, stream=None, enabled: bool = True) -> None:
        self.stream = stream or sys.stderr
        self.total, self.reused = total, reused
        self.done = self.failed = 0
        self.start = time.perf_counter()
        self.enabled = enabled
        self.bar = None
        if enabled and getattr(self.stream, "isatty", lambda: False)():
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=reused, unit="run", file=self.stream,
                            dynamic_ncols=True, desc="study")

    def left(self) -> float:
        """s left at the rate of this session's runs (nan before the first)."""
        finished = self.done + self.failed
        remaining = self.total - self.reused - finished
        return math.nan if finished == 0 else (time.perf_counter() - self.start) \
            / finished * remaining

    def update(self, record: dict) -> None:
        if record["status"] == "ok":
            self.done += 1
        else:
            self.failed += 1
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.set_postfix_str(f"done {self.reused + self.done}, failed {self.failed}")
            self.bar.update(1)
            return
        left = self.left()
        when = "" if math.isnan(left) else f", ~{_duration(left)} left"
        mark = "ok" if record["status"] == "ok" else f"FAILED ({record['error']})"
        print(f"[{self.reused + self.done + self.failed}/{self.total}] {record['label']}: {mark} "
              f"{record['wall_s']:.1f} s (done {self.reused + self.done}, failed "
              f"{self.failed}{when})", file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 60}m{seconds % 60:02d}s" if seconds >= 60 else f"{seconds}s"


# --- backends ------------------------------------------------------------------------------
def _run_local(pending: list[Run], run, workers: int,
               on_record: Callable[[dict], None]) -> None:
    if workers == 1 or len(pending) == 1:
        for config in pending:
            on_record(_attempt(run, config))
        return
    from concurrent.futures import as_completed
    from concurrent.futures.process import BrokenProcessPool

    todo, broken_once = list(pending), set()
    while todo:
        retry: list[Run] = []
        # an interrupt (or any error) leaving this block stops and joins every worker
        with process_pool(min(workers, len(todo))) as pool:
            futures = {pool.submit(_attempt, run, config): config for config in todo}
            for future in as_completed(futures):
                config = futures[future]
                try:
                    record = future.result()
                except BrokenProcessPool as error:  # a worker died (not a raise in a run)
                    if stopping():  # by the signal that stops the sweep (SIGTERM to all)
                        raise KeyboardInterrupt from None
                    if config.key in broken_once:
                        record = _died(config, error)
                    else:
                        broken_once.add(config.key)
                        retry.append(config)
                        continue
                on_record(record)
        todo = retry


def _died(config: Run, error: BaseException) -> dict:
    return {"schema": SCHEMA, "key": config.key, "config": config.as_dict(),
            "label": config.label, "status": "failed",
            "error": f"worker process died: {type(error).__name__}: "
                     f"{' '.join(str(error).split())}", "wall_s": math.nan}


def _run_ray(pending: list[Run], run, workers: int, address: str | None,
             on_record: Callable[[dict], None]) -> None:
    ray = _import_ray()
    started = not ray.is_initialized()  # a Ray the caller started is left running
    waiting: list = []
    try:
        if started:
            _init_ray(ray, address=address, workers=workers)
        remote = ray.remote(num_cpus=1, max_retries=0)(_attempt)
        refs = {remote.remote(run, config): config for config in pending}
        waiting = list(refs)
        while waiting:
            ready, waiting = ray.wait(waiting, num_returns=1)
            for ref in ready:
                try:
                    record = ray.get(ref)
                except Exception as error:  # the worker died, or Ray lost the task
                    if stopping():  # by the signal that stops the sweep (SIGTERM to all)
                        raise KeyboardInterrupt from None
                    record = _died(refs[ref], error)
                on_record(record)
    except BaseException:
        for ref in waiting:
            with contextlib.suppress(Exception):
                ray.cancel(ref, force=True)
        raise
    finally:
        if started:  # also after an interrupt inside ray.init: no Ray process is left
            ray.shutdown()


def _init_ray(ray, *, address: str | None, workers: int) -> None:
    """Connect to the cluster at ``address``, or start a new local instance."""
    try:
        # An interrupt is held until ray.init returns: stopped halfway, it leaves the
        # instance's agents running for a minute; started, ray.shutdown stops them all.
        with deferred():
            if address:
                ray.init(address=address, log_to_driver=False)
            else:  # a new instance: never one running, or recorded, on this machine
                # The driver's shutdown waits for its task events to reach the instance's
                # GCS (5 s by default); a Ctrl-C stops that GCS too: the wait only delays.
                ray.init(address="local", num_cpus=workers, include_dashboard=False,
                         log_to_driver=False,
                         _system_config={"task_events_shutdown_flush_timeout_ms": 300})
    except SystemExit as error:  # a SIGTERM met ray.init's own handler: sys.exit(15)
        if error.code == signal.SIGTERM:
            raise Terminated from None
        raise
    except Exception as error:
        raise StudyError(f"cannot start Ray{f' at {address!r}' if address else ''}: "
                         f"{' '.join(str(error).split())[:300]}") from None
    finally:
        reclaim()  # ray.init's SIGTERM handler exits at once, skipping the cleanup


# --- the study -----------------------------------------------------------------------------
@dataclass
class StudyResult:
    """What :func:`run_study` did: every run's record in the study's order, and the counts."""

    study: Definition
    out: Path | None
    records: list[dict]
    reused: int
    ran: int
    failed: int
    wall: float
    files: dict[str, Path] = field(default_factory=dict)


def sweep(study: Definition, runs: list[Run], *, out: Path, backend: str = "local",
          workers: int = 2, address: str | None = None,
          run: Callable[[Run], dict] | None = None, progress: bool = True, stream=None,
          command: str = "") -> StudyResult:
    """Run every run of ``runs`` (validated: :func:`validate`) not already finished in
    ``out``, on ``backend``; record the session. No outputs (:func:`run_study` writes them).
    ``run``: the run function, by default the study's."""
    stream = stream or sys.stderr
    run = run or study.run_function
    out = Path(out)
    start, load_before = time.perf_counter(), os.getloadavg()[0]
    stored = load_records(out, runs)
    done = {key: r for key, r in stored.items() if r.get("status") == "ok"}
    pending = [config for config in runs if config.key not in done]
    retried = sum(1 for config in pending if config.key in stored)
    print(f"study {study.name}: {len(runs)} runs; reused {len(done)} finished, running "
          f"{len(pending)}" + (f" ({retried} failed before)" if retried else "")
          + f" on {backend} with {workers} worker{'s' if workers != 1 else ''}",
          file=stream, flush=True)
    bar = Progress(total=len(runs), reused=len(done), stream=stream, enabled=progress)
    records = dict(done)

    def on_record(record: dict) -> None:
        save_record(out, record)
        records[record["key"]] = record
        bar.update(record)

    try:
        if pending:
            if backend == "ray":
                _run_ray(pending, run, workers, address, on_record)
            else:
                _run_local(pending, run, workers, on_record)
    finally:
        bar.close()
    ordered = [records[config.key] for config in runs]
    result = StudyResult(study=study, out=out, records=ordered, reused=len(done),
                         ran=len(pending), failed=sum(r["status"] != "ok" for r in ordered),
                         wall=time.perf_counter() - start)
    record_session(out, {"date": _now(), "command": command, "backend": backend,
                         "workers": workers, "runs": len(runs), "reused": result.reused,
                         "ran": result.ran, "failed": result.failed, "wall_s": result.wall,
                         "load_before": load_before, "load_after": os.getloadavg()[0],
                         "versions": versions()})
    return result


def stored_result(study: Definition, out: Path) -> StudyResult:
    """The result of ``study`` from the runs stored in ``out``, simulating nothing (a
    ``--report-only``); StudyError, one line, if any run has no stored result."""
    runs = validate(study, out=None)
    found = load_records(Path(out), runs)
    missing = [c for c in runs if c.key not in found]
    if missing:
        raise StudyError(f"--report-only: {len(missing)} of {len(runs)} runs have no result in "
                         f"{out}; run without --report-only to finish them")
    records = [found[c.key] for c in runs]
    return StudyResult(study=study, out=Path(out), records=records, reused=len(records), ran=0,
                       failed=sum(r["status"] != "ok" for r in records), wall=0.0)


def run_study(study: Definition, *, out: Path, backend: str = "local", workers: int = 2,
              address: str | None = None, run: Callable[[Run], dict] | None = None,
              progress: bool = True, stream=None, report: bool = True, command: str = "",
              docs: Path | None = None) -> StudyResult:
    """Run every run of ``study`` not already in ``out`` (module doc); write its outputs
    (``report``) into ``out``, and its page into ``docs`` where it has one. ``run`` is the
    run function (module level, so that it pickles): the study's by default."""
    address = address or (os.environ.get("RAY_ADDRESS") if backend == "ray" else None)
    runs = validate(study, out=out, backend=backend, workers=workers, address=address)
    result = sweep(study, runs, out=out, backend=backend, workers=workers, address=address,
                   run=run, progress=progress, stream=stream, command=command)
    if report:
        result.files = study.write_outputs(result, command=command, docs=docs)
    return result
