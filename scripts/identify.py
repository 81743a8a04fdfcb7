#!/usr/bin/env python3
"""Identify your gripper's plant from a log: motor (R, L, Km, Kb, B, J) and object (K, c).

The log is a CSV with a header row and the columns (docs/identification.md, "The log"):
  time_s     s    sample time: strictly increasing, uniform period
  voltage_V  V    motor terminal voltage, held to the next sample; > 0 closes the jaw
  current_A  A    armature current; > 0 drives the jaw closed
  angle_rad  rad  rotor angle as the screw sees it (after a gearhead); > 0 closing, 0 at
                  the travel's zero (fully open), so angle / (2 pi / lead) is the travel
  force_N    N    load cell; > 0 squeezing the object, about 0 without contact
Start it at rest. scripts/record.py writes one from the testbed.

The drive the log was taken with (lead, supply) comes from --plant (default: the paper's
50 mm lead at 24 V); the moving mass (carriage, nut, jaw) and the object's pad mass are
given, not fitted. The fit (scipy least squares on the simulated response) prints each
parameter with a 95 % interval, or says that the log cannot determine it: without contact
Km, B and J move together (only J/Km and B/Km are determined; --km-equals-kb ties Km to Kb)
and the object is not seen. It draws measured against fitted (--figure) and writes a plant
file that grip.py --plant reads (--out), with the object as [objects.identified].

Examples:
  python scripts/record.py videos/nominal.csv --noise
  python scripts/identify.py videos/nominal.csv        # videos/nominal.toml, .png
  python scripts/grip.py --plant videos/nominal.toml --object identified

Exit codes: 0 plant file written; 1 the log is fine but does not determine the motor, or
the fit failed (no plant file); 2 a bad log or command line (one line: missing columns,
time not increasing, NaN, too few samples...); 130 / 143 interrupted by Ctrl-C / SIGTERM
(one line, no file half-written).
"""

from __future__ import annotations

import argparse
import math
import os
import sys

from pso_mujoco.cliargs import Parser, UsageError
from pso_mujoco.interrupt import stoppable


def _positive(what: str):
    def parse(value: str) -> float:
        try:
            number = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected a number of {what}, got {value!r}") from None
        if not (math.isfinite(number) and number > 0):
            raise argparse.ArgumentTypeError(f"expected a number of {what} > 0, got {value}")
        return number
    return parse


def build_parser() -> Parser:
    p = Parser(prog="identify.py", description=__doc__.split("\n\n")[0],
               epilog="\n\n".join(__doc__.split("\n\n")[1:]),
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log", metavar="LOG.csv", help="the log (columns above)")
    p.add_argument("--plant", metavar="FILE",
                   help="the plant file whose drive (lead, supply) the log was taken with; its "
                        "motor is the fit's fallback first guess (default: the paper's)")
    p.add_argument("--out", metavar="PLANT.toml",
                   help="the plant file to write (default: the log's name, .toml)")
    p.add_argument("--figure", metavar="PNG",
                   help="measured against fitted (default: the log's name, .png)")
    p.add_argument("--no-figure", action="store_true", help="draw no figure")
    p.add_argument("--km-equals-kb", action="store_true",
                   help="tie Km to Kb (equal in SI units for an ideal PMDC motor): fixes Km, B "
                        "and J from a log without contact")
    p.add_argument("--fix", action="append", default=[], metavar="KEY=VALUE",
                   help='a motor parameter known otherwise, not fitted (repeatable), e.g. '
                        '--fix "rotor_inertia=2e-5 kg*m^2" from the datasheet')
    p.add_argument("--moving-mass", type=_positive("kg"), default=None,
                   help="kg of carriage, nut and moving jaw (default: the --plant file's "
                        "[rig] moving_mass, 0.1: the testbed's)")
    p.add_argument("--pad-mass", type=_positive("kg"), default=0.02,
                   help="kg of the object's pad that moves with the jaw (default 0.02)")
    p.add_argument("--object-name", default="identified",
                   help="the object's name in the plant file (default: identified)")
    p.add_argument("--max-compression", type=_positive("m"), default=0.060,
                   help="m: the object's squeeze limit to write (not identified; default 0.06)")
    return p


def _table(result) -> list[str]:
    lines = [f"{'parameter':<18} {'value':>13} {'95 % interval':>29}  unit       status"]
    for name, e in result.estimates.items():
        if e.value is None:
            value, interval = "-", ""
        else:
            value = f"{e.value:.6g}"
            interval = f"{e.low:.6g} .. {e.high:.6g}" if e.low is not None else ""
        note = f" ({e.note})" if e.note else ""
        lines.append(f"{name:<18} {value:>13} {interval:>29}  {e.unit:<10} {e.status}{note}")
    return lines


def draw(path: str, result) -> None:
    """Measured against fitted: current, travel and force against time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from pso_mujoco.atomic import atomic_output

    log, (current, angle, force) = result.log, result.fitted
    gear = result.rig.gear
    figure, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for ax, measured, fitted, label in (
            (axes[0], log.current, current, "current (A)"),
            (axes[1], 1e3 * log.angle / gear, 1e3 * angle / gear, "travel (mm)"),
            (axes[2], log.force, force, "force (N)")):
        ax.plot(log.t, measured, color="0.6", lw=1.0, label="measured")
        ax.plot(log.t, fitted, color="C3", lw=0.8, label="fitted")
        ax.set_ylabel(label)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[0].set_title(f"{os.path.basename(log.source)}: measured against fitted", fontsize=10)
    axes[-1].set_xlabel("time (s)")
    figure.tight_layout()
    with atomic_output(path) as tmp:
        figure.savefig(tmp, dpi=110)
    plt.close(figure)


def main(argv: list[str] | None = None) -> int:
    with stoppable("identify.py"):  # Ctrl-C or SIGTERM: one line, exit 130 / 143
        return _main(argv)


def _main(argv: list[str] | None) -> int:
    stem = None
    try:
        args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
        from pso_mujoco.model.identify import Rig, read_log
        from pso_mujoco.model.plantfile import PlantSpec, load_plant, motor_value

        try:
            base = load_plant(args.plant) if args.plant else PlantSpec()
        except ValueError as error:
            raise UsageError(f"argument --plant: {error}") from None
        try:
            log = read_log(args.log)
        except ValueError as error:
            raise UsageError(str(error)) from None
        fixed = {}
        for item in args.fix:
            key, _, text = item.partition("=")
            try:
                fixed[key.strip()] = motor_value(key.strip(), text, where="argument --fix")
            except ValueError as error:
                raise UsageError(str(error)) from None
        if args.km_equals_kb and "torque_constant" in fixed:
            raise UsageError("argument --fix: torque_constant with --km-equals-kb: give one")
        stem = os.path.splitext(args.log)[0]
        out = args.out or f"{stem}.toml"
        figure = None if args.no_figure else (args.figure or f"{stem}.png")
        for path, what in ((out, "--out"), (figure, "--figure")):
            folder = os.path.dirname(os.path.abspath(path)) if path else None
            if folder and not (os.path.isdir(folder) and os.access(folder, os.W_OK)):
                raise UsageError(f"argument {what}: cannot write to {folder!r}")
    except UsageError as error:
        print(f"identify.py: error: {error}", file=sys.stderr)
        return 2

    import numpy as np

    from pso_mujoco.atomic import atomic_output
    from pso_mujoco.control import ControllerConfig
    from pso_mujoco.model.identify import fit

    moving = base.rig.moving_mass if args.moving_mass is None else args.moving_mass
    rig = Rig(lead=base.drive.lead, moving_mass=moving, pad_mass=args.pad_mass)
    print(f"fitting {log.source} ...", flush=True)  # seconds to a minute
    try:
        result = fit(log, rig, initial=base.motor, tie_km_to_kb=args.km_equals_kb,
                     fixed=fixed)
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as error:
        # A fit that diverges or overflows (no log or start point is known to, but the
        # contract is one line and a non-zero exit, never a traceback).
        print(f"identify.py: the fit of {log.source} failed: {type(error).__name__}: {error}",
              file=sys.stderr)
        return 1
    print(f"{log.source}: {log.n} samples at {log.period * 1e3:.4g} ms; lead "
          f"{rig.lead * 1e3:g} mm; contact {'seen' if result.contact else 'not seen'}")
    print("\n".join(_table(result)))
    print("residual rms: " + ", ".join(f"{k} {v:.3g}" for k, v in result.rms.items()))
    for note in result.notes:
        print(f"note: {note}")
    if figure:
        draw(figure, result)
        print(f"figure: {figure}")
    try:
        text = result.plant_toml(drive=base.drive, object_name=args.object_name,
                                 max_compression=args.max_compression)
    except ValueError as error:
        hint = ("; record a profile that squeezes the object, or give --km-equals-kb"
                if not result.contact else "; --fix what you know of them (a datasheet's)")
        print(f"identify.py: {error}{hint}", file=sys.stderr)
        return 1
    with atomic_output(out) as tmp, open(tmp, "w", encoding="utf-8") as handle:
        handle.write(text)
    print(f"plant file: {out}")
    try:
        spec = load_plant(out)
        ControllerConfig.for_spec(spec)
    except ValueError as error:
        print(f"note: grip.py --plant will refuse it: {error}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
