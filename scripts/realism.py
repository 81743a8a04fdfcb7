"""What each hardware-realism feature does to the paper's controller: docs/reports/realism.md.

Each variant (``pso_mujoco.studies.realism.VARIANTS``: a plant file of examples/realism/
with one feature on, or another object) and the paper's plant on the same objects: the
hybrid controller tuned online by PSO, then one recorded cycle with the best, over seeds.
A study on the study runner: every run is kept in ``--out`` (default studies/realism/) as
it finishes, a rerun resumes, ``--backend ray`` runs it on Ray.

    python scripts/realism.py                      # docs/reports/realism.md (5 seeds, 12 x 6)
    python scripts/realism.py --quick              # smoke run: prints the page, writes no docs
    python scripts/realism.py --backend ray        # on an embedded Ray instance

Bad input gets one line and exit 2 before any run starts. Ctrl-C, SIGINT or SIGTERM stops it
within seconds (exit 130, or 143 for SIGTERM), its workers with it, every finished run kept.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
from pathlib import Path

from pso_mujoco.cliargs import ExitParser, positive_int
from pso_mujoco.interrupt import exit_code, stoppable
from pso_mujoco.studies.engine import BACKENDS, StudyError, load_sessions, run_study, stored_result
from pso_mujoco.studies.realism import RealismStudy, markdown, write_page

ROOT = Path(__file__).resolve().parent.parent
PROG = "realism.py"


def parser() -> argparse.ArgumentParser:
    p = ExitParser(prog=PROG, description=__doc__.splitlines()[0],
                formatter_class=argparse.RawDescriptionHelpFormatter,
                epilog="\n".join(__doc__.splitlines()[1:]))
    p.add_argument("--seeds", type=positive_int, help="seeds 0..N-1 (5)")
    p.add_argument("--iterations", type=positive_int, help="PSO iterations online (6)")
    p.add_argument("--particles", type=positive_int, help="candidates per iteration (12)")
    p.add_argument("--quick", action="store_true",
                   help="1 seed, 3 candidates x 2 iterations: prints the page, writes no docs "
                        "(its runs go to a temporary folder unless --out is given)")
    p.add_argument("--out", type=Path, help="results folder (default studies/realism/)")
    p.add_argument("--docs", type=Path, help="the page (default docs/reports/realism.md)")
    p.add_argument("--backend", default="local", help=f"{', '.join(BACKENDS)} (local)")
    p.add_argument("--workers", type=positive_int, default=2,
                   help="local processes, or CPUs of an embedded Ray instance (2)")
    p.add_argument("--address", help="a Ray cluster's address (default $RAY_ADDRESS; with "
                                     "--backend ray)")
    p.add_argument("--report-only", action="store_true",
                   help="rebuild the page from the runs in --out, simulating nothing")
    p.add_argument("--no-progress", action="store_true", help="no progress output")
    return p


def study_from(args) -> RealismStudy:
    base = (RealismStudy(seeds=(0,), iterations=2, particles=3) if args.quick
            else RealismStudy())
    given = {"iterations": args.iterations, "particles": args.particles}
    study = dataclasses.replace(base, root=str(ROOT),
                                **{k: v for k, v in given.items() if v is not None})
    if args.seeds is not None:
        study = dataclasses.replace(study, seeds=tuple(range(args.seeds)))
    return study


def main(argv: list[str] | None = None) -> Path | None:
    """Run (or rebuild) the realism study; the page's path (None: printed, not written)."""
    argv = sys.argv[1:] if argv is None else argv
    with stoppable(PROG):
        return _main(argv)


def _main(argv: list[str]) -> Path | None:
    args = parser().parse_args(argv)
    command = " ".join(["python", "scripts/realism.py", *argv])
    study = study_from(args)
    docs = args.docs or (None if args.quick else ROOT / "docs" / "reports" / "realism.md")
    out = args.out
    temporary = None
    if out is None:
        if args.quick:
            temporary = tempfile.TemporaryDirectory(prefix="realism-")
            out = Path(temporary.name)
        else:
            out = ROOT / "studies" / "realism"
    try:
        if args.report_only:
            records = stored_result(study, out).records
        else:
            result = run_study(study, out=out, backend=args.backend, workers=args.workers,
                               address=args.address, progress=not args.no_progress,
                               command=command, report=False)
            records = result.records
        if docs is None:
            print(markdown(study, records, command=command, sessions=load_sessions(out)))
            return None
        page = write_page(study, records, path=docs, command=command,
                          sessions=load_sessions(out))
    except StudyError as error:
        print(f"{PROG}: error: {error}", file=sys.stderr)
        raise SystemExit(2) from None
    except KeyboardInterrupt as interrupt:  # Ctrl-C, or SIGTERM (interrupt.Terminated)
        kept = "" if temporary is None else " (a --quick run without --out keeps none)"
        print(f"{PROG}: interrupted: the finished runs are kept in {out}/runs{kept}; rerun "
              "the same command to resume", file=sys.stderr)
        raise SystemExit(exit_code(interrupt)) from None
    finally:
        if temporary is not None:
            temporary.cleanup()
    print(f"wrote {page}", file=sys.stderr)
    return page


if __name__ == "__main__":
    main()
