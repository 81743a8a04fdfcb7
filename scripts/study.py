"""Run a study: a grid of scenario × tuner × controller × seed, resumable, locally or on Ray.

The ready-made suites (--list) include the benchmark (docs/reports/benchmark.md) and the paper's
reproduction (docs/reports/reproduction.md; scripts/reproduce_paper.py is the same study with its
own flags).

Every run is keyed by its full configuration and written to OUT/runs/KEY.json as it
finishes; a rerun reuses the finished ones. OUT gets results.csv (one row per run),
report.md (medians, IQR, paired Wilcoxon comparisons over seeds) and the figures.

    python scripts/study.py --scenarios nominal,nominal-to-soft --tuners pso,cma \\
        --controllers hybrid,pi --seeds 5 --iterations 6 --particles 8 --out studies/mine
    python scripts/study.py --suite quick                       # a minute on 2 cores
    python scripts/study.py --suite benchmark                   # docs/reports/benchmark.md
    python scripts/study.py --suite reproduction                # docs/reports/reproduction.md
    python scripts/study.py --suite quick --backend ray         # an embedded Ray instance
    python scripts/study.py --plant examples/gearmotor.toml --scenarios soft --seeds 3
    RAY_ADDRESS=HEAD_NODE:6379 python scripts/study.py --suite benchmark --backend ray
    python scripts/study.py --list                              # every name

Bad input (an unknown name, an empty grid, an unwritable --out, an unreachable Ray
address) gets one line and exit 2 before any run starts. Ctrl-C, SIGINT or SIGTERM stops it
within seconds (exit 130, or 143 for SIGTERM), its workers (processes, or the embedded Ray
instance) stopped with it, every finished run kept.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pso_mujoco.cliargs import ExitParser
from pso_mujoco.control import CONTROLLERS
from pso_mujoco.evaluate.protocol import MODES
from pso_mujoco.interrupt import exit_code, stoppable
from pso_mujoco.studies.engine import BACKENDS, StudyError, StudyResult, run_study, stored_result
from pso_mujoco.studies.grid import GRID_PLANTS, Grid, Study
from pso_mujoco.studies.scenarios import SCENARIOS
from pso_mujoco.tune.tuners import TUNERS

ROOT = Path(__file__).resolve().parent.parent
PROG = "study.py"


def _names(text: str) -> tuple[str, ...]:
    return tuple(name.strip() for name in text.split(",") if name.strip())


def _count(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def parser() -> argparse.ArgumentParser:
    from pso_mujoco.studies.suites import SUITES

    p = ExitParser(prog=PROG, description=__doc__.splitlines()[0],
                formatter_class=argparse.RawDescriptionHelpFormatter,
                epilog="\n".join(__doc__.splitlines()[1:]))
    p.add_argument("--suite", help=f"a ready-made study: {', '.join(SUITES)}")
    p.add_argument("--name", default="study", help="the study's name (a grid of your own)")
    p.add_argument("--scenarios", type=_names, default=("nominal",),
                   help=f"comma-separated: {', '.join(SCENARIOS)}, or FILE.toml:NAME (a "
                        "plant file's own object, on that plant)")
    p.add_argument("--tuners", type=_names, default=("pso",),
                   help=f"comma-separated: {', '.join(TUNERS)}")
    p.add_argument("--controllers", type=_names, default=("hybrid",),
                   help=f"comma-separated: {', '.join(CONTROLLERS)}")
    p.add_argument("--seeds", type=_count, default=3, help="seeds 0..N-1 (3)")
    p.add_argument("--first-seed", type=_count, default=0, help="the first seed (0)")
    p.add_argument("--iterations", type=int, default=12, help="tuner iterations (12)")
    p.add_argument("--particles", type=int, default=24, help="candidates per iteration (24)")
    p.add_argument("--plant", default="mujoco",
                   help=f"{', '.join(GRID_PLANTS)}, or a plant file (FILE.toml: the MuJoCo plant "
                        "built from it) (mujoco)")
    p.add_argument("--mode", default="online", help=f"{', '.join(MODES)} (online)")
    p.add_argument("--linear", action="store_true", help="search the box linearly, not log10")
    p.add_argument("--out", type=Path, help="results folder (default studies/NAME)")
    p.add_argument("--backend", default="local", help=f"{', '.join(BACKENDS)} (local)")
    p.add_argument("--workers", type=int, default=2,
                   help="local processes, or CPUs of an embedded Ray instance (2)")
    p.add_argument("--address", help="a Ray cluster's address (default $RAY_ADDRESS; with "
                                     "--backend ray)")
    p.add_argument("--docs", type=Path,
                   help="a suite with a docs page (benchmark, reproduction): where it goes "
                        "(default docs/reports/benchmark.md, docs/)")
    p.add_argument("--report-only", action="store_true",
                   help="rebuild the outputs from the runs in --out, simulating nothing")
    p.add_argument("--no-progress", action="store_true", help="no progress output")
    p.add_argument("--list", action="store_true", help="list every name and exit")
    return p


def study_from(args) -> Study:
    from pso_mujoco.studies.suites import SUITES

    if args.suite is not None:
        if args.suite not in SUITES:
            from pso_mujoco.model.params import _unknown_name_message

            raise StudyError(_unknown_name_message("suite", args.suite, SUITES))
        return SUITES[args.suite]
    seeds = tuple(range(args.first_seed, args.first_seed + args.seeds))
    # a name of GRID_PLANTS, else a plant file (the runner says if it cannot read it)
    plant, plant_file = (args.plant, None) if args.plant in GRID_PLANTS or not (
        args.plant.endswith(".toml") or Path(args.plant).exists()) else ("mujoco", args.plant)
    return Study(name=args.name, grids=(Grid(
        scenarios=args.scenarios, tuners=args.tuners, controllers=args.controllers,
        seeds=seeds, iterations=args.iterations, particles=args.particles, plant=plant,
        mode=args.mode, log_space=not args.linear, plant_file=plant_file),))


def report_only(study, out: Path, command: str, docs: Path | None) -> StudyResult:
    result = stored_result(study, out)
    result.files = study.write_outputs(result, command=command, docs=docs)
    return result


def main(argv: list[str] | None = None) -> StudyResult | None:
    argv = sys.argv[1:] if argv is None else argv
    with stoppable(PROG):
        return _main(argv)


def _main(argv: list[str]) -> StudyResult | None:
    args = parser().parse_args(argv)
    if args.list:
        from pso_mujoco.studies.suites import SUITES

        for title, names in (("scenarios", SCENARIOS), ("tuners", TUNERS),
                             ("controllers", CONTROLLERS), ("suites", SUITES)):
            print(f"{title}: {', '.join(names)}")
        return None
    command = " ".join(["python", "scripts/study.py", *argv])
    out = None
    try:
        study = study_from(args)
        out = args.out or ROOT / "studies" / study.name
        if args.docs is not None and study.docs is None:
            raise StudyError(f"--docs: study {study.name!r} has no docs page (the benchmark "
                             "and reproduction suites have)")
        docs = args.docs or (ROOT / study.docs if study.docs else None)
        if args.report_only:
            result = report_only(study, out, command, docs)
        else:
            result = run_study(study, out=out, backend=args.backend, workers=args.workers,
                               address=args.address, progress=not args.no_progress,
                               command=command, docs=docs)
    except StudyError as error:
        print(f"{PROG}: error: {error}", file=sys.stderr)
        raise SystemExit(2) from None
    except KeyboardInterrupt as interrupt:  # Ctrl-C, or SIGTERM (interrupt.Terminated)
        kept = len(list((Path(out) / "runs").glob("*.json"))) if out is not None else 0
        print(f"{PROG}: interrupted: {kept} finished runs kept in {out}/runs; rerun the same "
              "command to resume", file=sys.stderr)
        raise SystemExit(exit_code(interrupt)) from None
    print(f"{result.ran} runs run, {result.reused} reused, {result.failed} failed, "
          f"{result.wall:.0f} s; " + ", ".join(f"{k}: {v}" for k, v in result.files.items()),
          file=sys.stderr)
    return result


if __name__ == "__main__":
    main()
