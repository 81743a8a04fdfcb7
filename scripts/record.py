#!/usr/bin/env python3
"""Record a log from the testbed for identification: voltage, current, encoder, load cell.

The plant (--plant FILE, default the paper's) grips the object under a rich profile: its own
position servo tracks steps and a 1-15 Hz chirp of the jaw's travel, first in free motion,
then pressed into the object (pso_mujoco.evaluate.recording). The log has the columns
scripts/identify.py reads (time_s, voltage_V, current_A, angle_rad, force_N;
docs/identification.md, "The log"), one row per sample, with comment lines that say what
was recorded.

Examples:
  python scripts/record.py videos/nominal.csv --noise
  python scripts/record.py videos/gear.csv --plant examples/gearmotor.toml --object foam --noise
  python scripts/record.py videos/free.csv --no-contact    # the load cell sees nothing

Usage errors (a bad plant file, an unknown object, an output that cannot be written) exit
with code 2 and one line.
"""

from __future__ import annotations

import argparse
import os
import sys

from pso_mujoco.cliargs import Parser, UsageError, nonnegative_int


def build_parser() -> Parser:
    p = Parser(prog="record.py", description=__doc__.split("\n\n")[0],
               epilog="\n\n".join(__doc__.split("\n\n")[1:]),
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out", metavar="LOG.csv", help="the log to write")
    p.add_argument("--plant", metavar="FILE", help="plant file (default: the paper's plant)")
    p.add_argument("--object", default="nominal",
                   help="object: soft, nominal, hard or one of the plant file's (default nominal)")
    p.add_argument("--noise", action="store_true",
                   help="sensor noise: 1024-count encoder, 0.03 N rms load cell, 5 mA rms current")
    p.add_argument("--seed", type=nonnegative_int, default=0, help="noise seed (default 0)")
    p.add_argument("--no-contact", action="store_true",
                   help="free motion only: stop before the object (the load cell sees nothing)")
    return p


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
        from pso_mujoco.model.params import OBJECTS
        from pso_mujoco.model.plantfile import PlantSpec, load_plant

        try:
            spec = load_plant(args.plant) if args.plant else PlantSpec()
        except ValueError as error:
            raise UsageError(f"argument --plant: {error}") from None
        if spec.sensors:
            raise UsageError(f"argument --plant: {args.plant} sets [sensors]; the log's noise "
                             "is --noise's (remove the section here)")
        names = [n for n, o in OBJECTS.items() if o.kind == "spring"] + [
            n for n in spec.object_names if spec.object(n).kind == "spring"]
        if args.object not in names:
            from pso_mujoco.model.params import _unknown_name_message

            raise UsageError(f"argument --object: "
                             f"{_unknown_name_message('spring object', args.object, names)}")
        folder = os.path.dirname(os.path.abspath(args.out))
        if not os.path.isdir(folder) or not os.access(folder, os.W_OK):
            raise UsageError(f"argument LOG.csv: cannot write to {folder!r}")
    except UsageError as error:
        print(f"record.py: error: {error}", file=sys.stderr)
        return 2

    import numpy as np

    from pso_mujoco.evaluate.recording import record_log
    from pso_mujoco.model.identify import Rig, write_log
    from pso_mujoco.model.params import IDEAL_SCREW

    try:
        log = record_log(plant=spec, object=args.object, contact=not args.no_contact,
                         noise=args.noise, rng=np.random.default_rng(args.seed))
    except ValueError as error:  # the plant's servo cannot be placed
        print(f"record.py: error: argument --plant: {error}", file=sys.stderr)
        return 2
    rig = Rig(lead=spec.drive.lead)
    realism = [name for name, on in (("screw friction or backlash", spec.screw != IDEAL_SCREW),
                                     ("a current limit", spec.current_limit is not None),
                                     ("motor heating", spec.thermal is not None)) if on]
    if realism:  # recorded as asked; identify.py's linear model has none of them
        print(f"record.py: note: the plant has {', '.join(realism)}: recorded as it is; "
              "identify.py fits an ideal screw and drive (docs/identification.md)",
              file=sys.stderr)
    write_log(args.out, log, comments=(
        f"recorded by scripts/record.py from the testbed: plant "
        f"{args.plant or 'the paper (default)'}, object {args.object}, "
        f"{'with' if args.noise else 'without'} sensor noise (seed {args.seed}), "
        f"{'free motion only' if args.no_contact else 'free motion, then pressed into the object'}"
        + (f"; the plant has {', '.join(realism)}" if realism else ""),
        f"rig: lead {rig.lead!r} m, moving mass {rig.moving_mass!r} kg, pad mass "
        f"{rig.pad_mass!r} kg (identify.py --plant gives the drive)",
    ))
    print(f"{args.out}: {log.n} samples at {log.period * 1e3:g} ms, {log.t[-1]:.2f} s; peak "
          f"force {log.force.max():.2f} N")
    return 0


if __name__ == "__main__":
    sys.exit(main())
