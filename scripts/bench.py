"""Benchmark every simulation path against the physics limit, on this machine.

One run measures:

* physics µs per step, both motor backends (plain ``mj_step`` loop, spring scene);
* the realtime factor of online mode (controller inside the step);
* the aggregate realtime factor of batch mode at 1 and 2 threads;
* the open-loop ``mujoco.rollout`` limit on the same scene, in µs per simulation-step;
* wall seconds of a tuning of the paper's size (24 particles × 12 iterations),
  online and batch;
* peak memory;

and writes them as JSON and as a markdown table with the targets (PASS/MISS)::

    python scripts/bench.py                  # writes docs/reports/performance.json and .md
    python scripts/bench.py --quick          # smoke run: prints the table, writes nothing
    python scripts/bench.py --out /tmp/b.json  # also writes /tmp/b.md
    python scripts/bench.py --only rig       # one measurement (here: 24 x 12 through the
                                             # virtual rig against in process): JSON, no file

The measurements and the speed targets live in ``pso_mujoco/benchmark.py``,
not in the tests (developers' guide).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from pso_mujoco.benchmark import FULL, MEASUREMENTS, QUICK, markdown, run, workload, write
from pso_mujoco.cliargs import ExitParser

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUT = ROOT / "docs" / "reports" / "performance.json"


def main(argv: list[str] | None = None) -> None:
    parser = ExitParser(prog="bench.py", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="a fast smoke run (small swarm, 2 iterations); writes nothing "
                             "unless --out is given")
    parser.add_argument("--out", type=Path, default=None,
                        help=f"JSON file to write; the markdown goes next to it as .md "
                             f"(default {DEFAULT_OUT.relative_to(ROOT)}, not with --quick)")
    parser.add_argument("--only", action="append", default=[], metavar="NAME",
                        choices=[name for name, _ in MEASUREMENTS],
                        help="run only this measurement (repeatable) and print its JSON; "
                             "writes nothing")
    args = parser.parse_args(argv)
    if args.only:
        size = QUICK if args.quick else FULL
        measures = dict(MEASUREMENTS)
        work = workload()
        print(json.dumps({name: measures[name](size, work) for name in args.only}, indent=2))
        return
    out = args.out if args.out is not None else (None if args.quick else DEFAULT_OUT)

    def progress(name: str, wall: float, load: float) -> None:
        print(f"{name}: {wall:.1f} s, load {load:.2f}", file=sys.stderr)

    report = run(QUICK if args.quick else FULL, quick=args.quick, on_measured=progress,
                 command=" ".join(["python", "scripts/bench.py", *sys.argv[1:]]))
    if out is None:
        print(markdown(report))
        return
    md = write(report, out)
    print(f"wrote {out} and {md}", file=sys.stderr)


if __name__ == "__main__":
    main()
