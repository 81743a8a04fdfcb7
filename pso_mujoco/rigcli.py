"""Tune and grip through the rig protocol: a real rig on a serial port, or the virtual rig.

  pso-rig --virtual tune --object soft          # tune online through the wire: summary,
                                                # figure, CSV and log in --out (no video)
  pso-rig --virtual grip --impedance 0.01 15.4 5.4
  pso-rig --virtual grip --from videos/soft.json # the tuned (m, b, k) of a summary
  pso-rig --virtual record log.csv              # the identification log, for identify.py
  pso-rig --port /dev/ttyACM0 flash-info        # what the firmware reports

--virtual starts the virtual rig (pso_mujoco.rig.virtual: the MuJoCo plant with the C
controller in its step, ticking by simulated time) on a pty and opens it through pyserial
like a real port; --port opens a real rig's port (docs/rig.md). The protocol:
docs/rig-protocol.md. The virtual rig's tune gives the in-process job's summary
(scripts/grip.py --object soft --no-video, the same seed) bit for bit except the wall-clock
fields. Bad input or a missing port: one line, exit 2; a link that goes down: one line,
exit 1.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys

from pso_mujoco.cli import OBJECT_NAMES, Progress, _force, _mtime, _print_table
from pso_mujoco.cliargs import Parser, UsageError, choice, nonnegative_int, positive_int

__all__ = ["build_parser", "console_main", "main"]

TUNED = ("hybrid", "impedance")


def _connection(parser: argparse.ArgumentParser, *, top: bool) -> None:
    """The rig options, on the main parser and each subcommand (either place works)."""
    default = (lambda value: value) if top else (lambda _value: argparse.SUPPRESS)
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--port", default=default(None),
                       help="a real rig's serial port, e.g. /dev/ttyACM0")
    where.add_argument("--virtual", action="store_true", default=default(False),
                       help="start the virtual rig on a pty")
    parser.add_argument("--object", type=choice("object", OBJECT_NAMES),
                        default=default("soft"),
                        help="the object in the jaw (the virtual rig's plant; a real rig's "
                             "for the summary and the plausibility bound) (default: soft)")
    parser.add_argument("--baud", type=positive_int, default=default(115200),
                        help="serial baud rate (default 115200; USB CDC ignores it)")
    parser.add_argument("--realtime", action="store_true", default=default(False),
                        help="virtual rig: soft real-time pacing at 1 kHz (reports its jitter)")
    parser.add_argument("--link-fault", action="append", default=default([]),
                        metavar="SPEC", help="virtual rig: a link fault, corrupt:SHARE, "
                                             "drop:CYCLE:SECONDS, stall:CYCLE:SECONDS")


def build_parser(prog: str = "rig.py") -> Parser:
    p = Parser(prog=prog, description=__doc__.split("\n\n")[0],
               epilog="\n\n".join(__doc__.split("\n\n")[1:]),
               formatter_class=argparse.RawDescriptionHelpFormatter)
    _connection(p, top=True)
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    sub.required = True

    tune = sub.add_parser("tune", help="tune online through the rig (the job's outputs)")
    _connection(tune, top=False)
    tune.add_argument("--force", type=_force, default=10.0, help="force command, N (10)")
    tune.add_argument("--iterations", type=positive_int, default=12)
    tune.add_argument("--particles", type=positive_int, default=24)
    tune.add_argument("--seed", type=nonnegative_int, default=0)
    tune.add_argument("--controller", type=choice("controller", TUNED), default="hybrid")
    tune.add_argument("--out", default="videos", help="output folder (default: videos/)")
    tune.add_argument("--summary", help="summary JSON path (default: <out>/<object>.json)")

    grip = sub.add_parser("grip", help="one grip cycle with given or tuned (m, b, k)")
    _connection(grip, top=False)
    given = grip.add_mutually_exclusive_group(required=True)
    given.add_argument("--impedance", type=float, nargs=3, metavar=("M", "B", "K"))
    given.add_argument("--from", dest="from_summary", metavar="SUMMARY.json",
                       help="the best (m, b, k) of a tune's summary")
    grip.add_argument("--force", type=_force, default=10.0)
    grip.add_argument("--hold", type=float, default=2.0, help="s of hold (default 2)")
    grip.add_argument("--csv", help="write the grip's trace (one row per tick) here")

    record = sub.add_parser("record", help="the identification log through the rig")
    _connection(record, top=False)
    record.add_argument("out", metavar="LOG.csv")
    record.add_argument("--no-contact", action="store_true",
                        help="stop short of the object (free motion only)")
    record.add_argument("--sample-period", type=float, default=5e-4, help="s (default 5e-4)")

    info = sub.add_parser("flash-info", help="what the firmware reports")
    _connection(info, top=False)
    return p


def _writable(path: str, what: str) -> None:
    from pso_mujoco.cli import _check_writable

    _check_writable(path, what)


def parse(argv: list[str], *, prog: str = "rig.py") -> argparse.Namespace:
    args = build_parser(prog).parse_args(argv)
    if not args.virtual and args.port is None:
        raise UsageError("give the rig: --port PORT (e.g. /dev/ttyACM0) or --virtual")
    if args.link_fault and not args.virtual:
        raise UsageError("argument --link-fault: the virtual rig's only (--virtual)")
    if args.realtime and not args.virtual:
        raise UsageError("argument --realtime: the virtual rig's only (--virtual)")
    if args.link_fault:
        from pso_mujoco.rig.virtual import LinkFaults  # imports mujoco: only when asked

        try:
            LinkFaults.parse(args.link_fault)
        except ValueError as error:
            raise UsageError(str(error)) from None
    if args.command == "tune":
        _writable(args.out, "--out")
        if args.summary:
            _writable(os.path.dirname(os.path.abspath(args.summary)), "--summary")
    elif args.command == "grip":
        if not (math.isfinite(args.hold) and args.hold > 0):
            raise UsageError(f"argument --hold: expected a time > 0 s, got {args.hold!r}")
        if args.impedance is not None:
            if not all(math.isfinite(v) and v > 0 for v in args.impedance):
                raise UsageError(f"argument --impedance: m, b and k must be finite and > 0, "
                                 f"got {' '.join(map(repr, args.impedance))}")
            args.params = tuple(args.impedance)
        else:
            args.params = _summary_params(args.from_summary)
        if args.csv:
            _writable(os.path.dirname(os.path.abspath(args.csv)), "--csv")
    elif args.command == "record":
        if not (math.isfinite(args.sample_period) and 0 < args.sample_period <= 0.01):
            raise UsageError(f"argument --sample-period: expected 0 < s <= 0.01, got "
                             f"{args.sample_period!r}")
        _writable(os.path.dirname(os.path.abspath(args.out)), "LOG.csv")
    return args


def _summary_params(path: str) -> tuple[float, float, float]:
    try:
        with open(path) as handle:
            best = json.load(handle)["best"]
        params = (float(best["m"]), float(best["b"]), float(best["k"]))
    except OSError as error:
        raise UsageError(f"argument --from: cannot read {path!r}: "
                         f"{error.strerror or error}") from None
    except (ValueError, KeyError, TypeError):
        raise UsageError(f"argument --from: {path!r} is not a summary with best m, b, k") from None
    if not all(math.isfinite(v) and v > 0 for v in params):
        raise UsageError(f"argument --from: {path!r}: best m, b, k must be finite and > 0")
    return params


@contextlib.contextmanager
def _link(args: argparse.Namespace, log):
    from pso_mujoco.rig.host import RigLink

    if args.virtual:
        from pso_mujoco.rig.virtual import spawn

        with spawn(object=args.object, realtime=args.realtime,
                   link_faults=tuple(args.link_fault)) as port, \
                RigLink(port=port, log=log) as link:
            yield link
    else:
        with RigLink(port=args.port, baudrate=args.baud, log=log,
                     connect_timeout=3.0) as link:
            yield link


def main(argv: list[str] | None = None, *, prog: str = "rig.py") -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:
        args = parse(argv, prog=prog)
        if args.command == "tune":
            from pso_mujoco.job import JobConfig

            try:
                config = JobConfig(object=args.object, force=args.force,
                                   iterations=args.iterations, particles=args.particles,
                                   seed=args.seed, controller=args.controller)
            except ValueError as error:
                raise UsageError(str(error)) from None
    except UsageError as error:
        print(f"{prog}: error: {error}", file=sys.stderr)
        return 2
    from pso_mujoco.rig.host import RigError, RigPortError

    try:
        if args.command == "tune":
            return _tune(args, config, argv, prog)
        with _link(args, lambda line: print(line, file=sys.stderr)) as link:
            if args.command == "flash-info":
                _flash_info(link)
            elif args.command == "grip":
                _grip(args, link)
            else:
                _record(args, link)
        return 0
    except RigPortError as error:  # a missing or busy port: bad input
        print(f"{prog}: error: argument --port: {error}", file=sys.stderr)
        return 2
    except RigError as error:  # a dead link, a refusal: the rig's, not the arguments
        print(f"{prog}: error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130


def _flash_info(link) -> None:
    info, status = link.info, link.get_status()
    version = info.firmware_version
    caps = [name for bit, name in enumerate(("simulated time", "SET_OBJECT", "telemetry",
                                             "identification profile", "real-time pacing"))
            if info.capabilities >> bit & 1]
    rows = [("firmware", f"{info.firmware} {version >> 16}.{version >> 8 & 255}."
                         f"{version & 255}"),
            ("protocol", f"version {info.version}, payload up to {info.max_payload} bytes"),
            ("plant", info.plant),
            ("control period", f"{info.control_period * 1e3:g} ms"),
            ("gear / supply", f"{info.gear:.6g} rad/m / {info.supply_voltage:g} V"),
            ("controller / motor code", f"{info.control_code or '-'} / {info.motor_code or '-'}"),
            ("heartbeat timeout", f"{info.heartbeat_timeout_ticks} ticks"),
            ("status every", f"{info.status_every_ticks} ticks"),
            ("trace capacity", f"{info.trace_capacity_rows} rows"),
            ("capabilities", ", ".join(caps) or "none"),
            ("clock", f"tick {status.tick}, {status.time:.3f} s"),
            ("link errors", f"{status.rx_errors} frames dropped, {status.seq_errors} "
                            f"out of sequence, {status.watchdog_trips} watchdog trips")]
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")


def _grip(args, link) -> None:
    from pso_mujoco.control.types import ImpedanceParams, Trace
    from pso_mujoco.model.plantfile import PlantSpec
    from pso_mujoco.rig.host import RigEvaluator

    evaluator = RigEvaluator(link=link, force_command=args.force, hold_time=args.hold,
                             check_every=max(PlantSpec().sim.timestep, 5e-4))
    trace = evaluator.record(Trace.capacity_for(evaluator.cycle,
                                                evaluator.controller_config.control_period))
    (result,) = evaluator.run_cycles([ImpedanceParams(*args.params)])
    m, b, k = args.params
    print(f"grip with m={m:.4g} b={b:.4g} k={k:.4g}: ISE {result.ise:.5g} N²·s, peak "
          f"{result.peak_force:.2f} N, bang-bang {100 * result.bangbang_fraction:.0f} %"
          + (f"; failed: {result.failed} (recovery: {result.recovery})" if result.failed else ""))
    if args.csv:
        from pso_mujoco.atomic import atomic_output

        names = ("t", "force", "command", "voltage", "angle", "current", "travel", "phase")
        with atomic_output(args.csv) as tmp, open(tmp, "w") as handle:
            handle.write("time_s,force_N,command_N,voltage_V,angle_rad,current_A,travel_m,"
                         "phase\n")
            columns = [trace.column(name) for name in names]
            for row in zip(*columns, strict=True):
                handle.write(",".join(repr(float(v)) for v in row[:-1]) + f",{int(row[-1])}\n")
        print(f"trace: {args.csv} ({trace.size} ticks)")


def _record(args, link) -> None:
    import numpy as np

    from pso_mujoco.model.identify import Log, write_log

    rows = np.array(link.run_profile(contact=not args.no_contact,
                                     sample_period=args.sample_period))
    write_log(args.out, Log(*rows.T, source="rig"))
    print(f"log: {args.out} ({len(rows)} samples at {args.sample_period:g} s)")


def _tune(args, config, argv, prog) -> int:
    from pso_mujoco.job import run_rig_job
    from pso_mujoco.outputs import write_outputs

    stem = config.name
    outputs = [os.path.join(args.out, f"{stem}.{ext}") for ext in ("png", "csv", "json")]
    outputs += [args.summary] if args.summary else []
    before = {path: _mtime(path) for path in outputs}
    log_path = os.path.join(args.out, f"{stem}.log")
    progress = Progress(iterations=args.iterations, runs=1)
    cycles = args.iterations * (args.particles + 1)
    where = "the virtual rig" if args.virtual else args.port
    print(f"{args.controller} on {config.label} through {where}: {args.iterations} iterations"
          f" x {args.particles} particles = {cycles} grip cycles, then a final grip",
          file=sys.stderr)
    with open(log_path, "w", buffering=1) as log_file:
        def log(line: str) -> None:
            log_file.write(line + "\n")

        log(f"{prog} {' '.join(argv)}")
        try:
            with _link(args, log) as link:
                result = run_rig_job(config, link=link, progress=progress, log=log)
            progress.stage("outputs")
            data = write_outputs(result, out_dir=args.out, summary_path=args.summary,
                                 video=False)
        except BaseException as error:
            progress.close()
            for path in outputs:  # nothing half-written: what this run wrote goes
                if _mtime(path) != before[path]:
                    os.remove(path)
            if isinstance(error, KeyboardInterrupt):
                message = (f"interrupted after {progress.done} of {progress.iterations} "
                           "iterations; the log is kept, no other output written")
                log(message)
                print(f"{prog}: {message}: {log_path}", file=sys.stderr)
                return 130
            log(f"stopped: {error}")
            raise
        progress.close()
        log(f"done: {data['sim_time_s']:.1f} s simulated in {data['wall_time_s']:.1f} s")
    _print_table(data, config.resolved_controller.law.parameters.units)
    return 0


def console_main() -> int:
    """The ``pso-rig`` console script."""
    return main(prog="pso-rig")


if __name__ == "__main__":
    sys.exit(main())
