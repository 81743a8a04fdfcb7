"""Reproduce the paper's claims on its own plant (eq. 4–6) and on the MuJoCo plant.

For each seed and each plant: PSO learning at nominal (Fig. 4), the frozen
nominal-tuned controller after the environment change 1000 → 200 (Fig. 5), the
adaptive tuner after the same change (Fig. 6), and 1000 → 5000 as an extra row;
learning with and without bang-bang (safety); log against linear search space.
Writes ``reproduction.md`` and its figures into ``--out`` (default docs/reports/); a ``--quick``
smoke run writes nothing unless ``--out`` is given, and prints its claim table.

It is one study on the study runner (``scripts/study.py --suite reproduction`` is the
same): every task is written to ``--runs`` (default studies/reproduction/) as it
finishes, a rerun resumes, and ``--backend ray`` runs it on Ray (``--address`` or
RAY_ADDRESS for a cluster). A ``--quick`` run keeps its runs in a temporary folder.
Ctrl-C, SIGINT or SIGTERM stops it within seconds (exit 130, or 143 for SIGTERM), its
workers with it, every finished task kept and nothing half-written.

    python scripts/reproduce_paper.py                         # full run, into docs/reports/
    python scripts/reproduce_paper.py --quick                 # smoke run: prints, writes nothing
    python scripts/reproduce_paper.py --quick --out /tmp/rep  # smoke run, report in /tmp/rep
    python scripts/reproduce_paper.py --backend ray           # on an embedded Ray instance
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import sys
import tempfile
from pathlib import Path

from pso_mujoco.atomic import atomic_output
from pso_mujoco.cliargs import ExitParser, positive_int
from pso_mujoco.interrupt import exit_code, stoppable
from pso_mujoco.studies.engine import BACKENDS, StudyError, load_sessions, run_study
from pso_mujoco.studies.reproduction_study import ReproductionStudy, Settings, results_of

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUT = ROOT / "docs" / "reports"


def parse(argv: list[str] | None) -> tuple[Settings, argparse.Namespace]:
    parser = ExitParser(prog="reproduce_paper.py", description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog="\n".join(__doc__.splitlines()[1:]))
    parser.add_argument("--seeds", type=positive_int, help="seeds per experiment (10)")
    parser.add_argument("--iterations", type=positive_int, help="PSO iterations (12)")
    parser.add_argument("--particles", type=positive_int, help="swarm size (24)")
    parser.add_argument("--adapt-iterations", type=positive_int,
                        help="re-tuning iterations after each change (8)")
    parser.add_argument("--processes", type=positive_int,
                        help="worker processes, or CPUs of an embedded Ray instance (2)")
    parser.add_argument("--backend", default="local", choices=BACKENDS,
                        help="the study runner's backend (local)")
    parser.add_argument("--address", help="a Ray cluster's address (default $RAY_ADDRESS; "
                                          "with --backend ray)")
    parser.add_argument("--runs", type=Path,
                        help="where each finished task is kept, to resume (default "
                             "studies/reproduction/; --quick: a temporary folder)")
    parser.add_argument("--quick", action="store_true",
                        help="tiny settings (1 seed, 3 particles, 2 iterations): a smoke run; "
                             "writes nothing unless --out is given")
    parser.add_argument("--out", type=Path, default=None,
                        help=f"folder for reproduction.md and its figures (default "
                             f"{DEFAULT_OUT.relative_to(ROOT)}/, not with --quick)")
    parser.add_argument("--results", type=Path,
                        help="also write the raw results as JSON to this file")
    parser.add_argument("--report-only", type=Path, metavar="RESULTS",
                        help="rebuild the report from a --results file, without simulating")
    args = parser.parse_args(argv)
    if args.report_only is not None:
        args.saved = _saved(parser, args.report_only)
    base = (Settings(seeds=1, iterations=2, particles=3, adapt_iterations=1, processes=1)
            if args.quick else Settings())
    given = {name: getattr(args, name) for name in ("seeds", "iterations", "particles",
                                                    "adapt_iterations", "processes")}
    out = args.out if args.out is not None else (None if args.quick else DEFAULT_OUT)
    settings = dataclasses.replace(base, out=out, quick=args.quick,
                                   **{k: v for k, v in given.items() if v is not None})
    return settings, args


def _saved(parser: argparse.ArgumentParser, path: Path) -> dict:
    """A --results file, read and checked (one line and exit 2 if it is not one)."""
    try:
        saved = json.loads(path.read_text())
        Settings(**saved["settings"])
        saved["results"], saved["wall"]  # noqa: B018 - present, or not a --results file
    except OSError as error:
        parser.error(f"argument --report-only: cannot read {str(path)!r}: "
                     f"{error.strerror or error}")
    except (ValueError, KeyError, TypeError) as error:
        parser.error(f"argument --report-only: {str(path)!r} is not a --results file "
                     f"({type(error).__name__}: {' '.join(str(error).split())})")
    return saved


def simulate(settings: Settings, args: argparse.Namespace, command: str):
    """The study on the runner, its report written where ``settings.out`` says: (the
    runner's result, the tasks' results, the store's sweeps)."""
    store = args.runs or (None if settings.quick else ROOT / "studies" / "reproduction")
    with (tempfile.TemporaryDirectory(prefix="reproduction-") if store is None
          else contextlib.nullcontext(store)) as folder:
        result = run_study(ReproductionStudy(settings=settings), out=Path(folder),
                           backend=args.backend, workers=settings.processes,
                           address=args.address, command=command,
                           report=settings.out is not None, docs=settings.out)
        return result, results_of(result.records), load_sessions(Path(folder))


def main(argv: list[str] | None = None) -> Path | None:
    """Run (or rebuild) the reproduction; the report's path, None if nothing was written."""
    argv = sys.argv[1:] if argv is None else argv
    with stoppable("reproduce_paper.py"):
        return _main(argv)


def _main(argv: list[str]) -> Path | None:
    from pso_mujoco.studies.reproduction import claim_table, write_report

    settings, args = parse(argv)
    command = " ".join(["python", "scripts/reproduce_paper.py", *argv])
    if args.report_only is not None:
        saved = args.saved
        settings = dataclasses.replace(Settings(**saved["settings"]), out=settings.out)
        path = write_report(saved["results"], settings, saved["wall"],
                            command=saved.get("command", command),
                            sessions=saved.get("sessions", []))
        print(f"wrote {path}", flush=True)
        return path
    print(f"reproduce_paper: {settings}", flush=True)
    try:
        result, results, sessions = simulate(settings, args, command)
    except StudyError as error:
        print(f"reproduce_paper.py: error: {error}", file=sys.stderr)
        raise SystemExit(2) from None
    except KeyboardInterrupt as interrupt:  # Ctrl-C, or SIGTERM (interrupt.Terminated)
        print("reproduce_paper.py: interrupted: the finished tasks are kept in "
              f"{args.runs or 'studies/reproduction'}/runs (a --quick run keeps none); rerun "
              "the same command to resume", file=sys.stderr)
        raise SystemExit(exit_code(interrupt)) from None
    if args.results is not None:
        fields = {k: v for k, v in dataclasses.asdict(settings).items() if k != "out"}
        wall = sum(s["wall_s"] for s in sessions) or result.wall  # as the report says
        with atomic_output(str(args.results)) as tmp:
            Path(tmp).write_text(json.dumps({"settings": fields, "wall": wall,
                                             "command": command, "sessions": sessions,
                                             "results": results}))
    if settings.out is None:
        print(claim_table(results))
        print(f"smoke run ({result.wall:.0f} s): nothing written; --out DIR writes the "
              "report", flush=True)
        return None
    path = result.files["report"]
    print(f"wrote {path} ({result.wall:.0f} s)", flush=True)
    return path


if __name__ == "__main__":
    main(sys.argv[1:])
