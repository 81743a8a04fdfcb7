#!/usr/bin/env python3
"""Tune the PSO hybrid force controller online on one object, then grip with the result.

The controller runs inside the MuJoCo physics step. Learning evaluates one grip
cycle (open, close, hold) per particle on the same running plant, as on
hardware; then a final grip with the best (m, b, k) is recorded. Outputs, in
--out: <object>.mp4 (the final grip with a live force panel), <object>.png
(force against command with bang-bang shaded, and the PSO convergence),
<object>.json (the summary) and <object>.log (one line per iteration).

Examples:
  python scripts/grip.py --object soft
  python scripts/grip.py --object nominal --change-to soft --change-at 6
  python scripts/grip.py --object hard --controller impedance --no-video
  python scripts/grip.py --object nominal --fault spike:load_cell:at=2.0,size=30
  python scripts/grip.py --object my_foam.xml --fault remove:object:cycle=5,at=0,duration=3

Faults (--fault, repeatable): KIND:TARGET[:key=value,...], keys at (s of simulation
time, or s after the start of grip cycle N with cycle=N), duration (s; default to the end
of the run, a spike: one control sample), size (unit by kind), mode (dropout):
  noise:load_cell      white-noise burst, size = N rms
  spike:load_cell      size = N added
  dropout:load_cell    reading lost, mode = stale (held, default), zero or nan
  drift:load_cell      bias drifting at size = N/s (re-zeroed at the end)
  missed:encoder       size = encoder counts missed (2*pi/1024 rad each with ideal sensors)
  sag:supply           supply voltage falls by size = V (the drive is clamped)
  stiffness:object     spring object's stiffness becomes size = N/m, restored at the end
  remove:object        the object is removed (the jaw closes on nothing), back at the end
e.g. spike:load_cell:at=2.0,size=30,duration=0.001 or dropout:load_cell:cycle=3,at=0.8,
duration=0.05,mode=zero. Each fault's start and end, and each safe recovery of a failed
cycle, are in the log and in the summary's "faults" and "recoveries".

User objects: --object PATH.xml loads your own object MJCF, attached at the gripper's
object_mount like models/objects/spring_pad.xml (origin at the fixed jaw's face, the open
jaw's face at x = 0.110 m, closing along -x); a geom touches the jaw pad when
contype & 2 or conaffinity & 1 (spring_pad.xml: contype 2, conaffinity 1). It is validated
before anything is written; outputs are named after the file's stem.

Your own gripper: --plant FILE.toml reads its motor, drive, simulation step, sensors and
spring objects (README, "Your own gripper: the plant file"; examples/paper.toml is the
default plant); the plant's objects are named like the built-in ones (--object NAME).

Rendering is off-screen: MUJOCO_GL is respected if set; otherwise EGL, then OSMesa.
Usage errors (bad flags, a bad fault, an invalid object file) exit with code 2 and leave
no output. Ctrl-C, SIGINT or SIGTERM stops a run within moments (exit 130, or 143 for
SIGTERM): the log is kept, nothing else written.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import re
import sys

from pso_mujoco.cliargs import Parser, UsageError, choice, nonnegative_int, positive_int

# These modules are pure Python: importing them does not import mujoco, which must not be
# imported before MUJOCO_GL is chosen (tests/test_grip.py checks it).
from pso_mujoco.control import CONTROLLERS
from pso_mujoco.evaluate.faults import Fault
from pso_mujoco.evaluate.protocol import MODES
from pso_mujoco.interrupt import exit_code, stoppable, stopping
from pso_mujoco.model.params import (  # noqa: F401 (LOAD_CELL_RATING_N: grip.py's name)
    LOAD_CELL_RATING_N,
    MOTOR_BACKENDS,
    MOTOR_CODES,
    OBJECTS,
)
from pso_mujoco.tune.tuners import TUNERS

OBJECT_NAMES = tuple(OBJECTS)
CONTROLLER_NAMES = tuple(CONTROLLERS)
MOTOR_NAMES = MOTOR_BACKENDS
MODE_NAMES = MODES
#: --compare without --change-to/--change-at: the spring object swapped in, before the
#: middle iteration (iterations // 2 + 1). Soft -> hard is where adaptation helps most on
#: this plant; to a soft object the jaw's top speed leaves nothing to gain (docs/compare.md).
COMPARE_CHANGE_TO = "hard"


def _object(value: str) -> str:
    """An object's name (a built-in's, or a --plant file's: checked in parse), or the path
    of a user object MJCF (checked in main)."""
    return value


def _controller(value: str) -> str:
    """A preset's name, or a user's law as FILE.py:Class or module:Class (loaded here, to
    reject a bad one at once; the job gets the same text and the loaded class)."""
    from pso_mujoco.control.userlaw import controller_law, is_law_spec

    if not is_law_spec(value):
        return choice("controller", CONTROLLER_NAMES)(value)
    try:
        controller_law(value)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None
    return value


def _fault(value: str) -> Fault:
    try:
        return Fault.parse(value)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def _force(value: str) -> float:
    try:
        number = float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of newtons, got {value!r}") from None
    if not (math.isfinite(number) and number > 0):
        raise argparse.ArgumentTypeError(f"expected a force > 0 N, got {value}")
    return number  # and below the plant's force limit: _load_plant checks it


def _even_size(limit: int):
    def parse(value: str) -> int:
        try:
            number = int(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an even integer, got {value!r}") from None
        if number % 2 or not 64 <= number <= limit:
            raise argparse.ArgumentTypeError(
                f"expected an even number of pixels in 64..{limit}, got {number}")
        return number
    return parse


def build_parser(prog: str = "grip.py") -> Parser:
    """The job's parser; ``prog`` is the name it was invoked by (its usage line and errors)."""
    p = Parser(prog=prog, description=__doc__.split("\n\n")[0],
               epilog="\n\n".join(__doc__.split("\n\n")[1:]),
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--object", type=_object, default="soft",
                   help="object to grip: soft 200 N/m, nominal 1000 N/m, hard 5000 N/m, "
                        "sponge (deformable, stiffening), gel (viscoelastic: 1000 N/m "
                        "relaxing to 500 N/m, tau 0.5 s), or the path of your own object "
                        "MJCF, PATH.xml (default: soft)")
    p.add_argument("--force", type=_force, default=None,
                   help="force command in N (default: the plant file's [rig], else 10)")
    p.add_argument("--iterations", type=positive_int, default=12,
                   help="PSO iterations (default 12, the paper's optimum)")
    p.add_argument("--particles", type=positive_int, default=24,
                   help="PSO particles, one grip cycle each per iteration (default 24)")
    p.add_argument("--seed", type=nonnegative_int, default=0,
                   help="random seed, an integer >= 0 (default 0)")
    p.add_argument("--controller", type=_controller, default="hybrid",
                   help="hybrid: bang-bang + PSO-tuned impedance (the paper); impedance: the same "
                        "without bang-bang; fixed: no tuning, the nominal optimum (m, b, k); "
                        "pi: bang-bang + a PSO-tuned PI force law; time-optimal: the "
                        "switching reference, given, not tuned; or your law, FILE.py:Class or "
                        "module:Class (bang-bang + your law, PSO-tuned) (default: hybrid)")
    p.add_argument("--impedance", type=float, nargs=3, metavar=("M", "B", "K"),
                   help="(m, b, k) of the fixed controller (default: 0.01 15.4 5.4)")
    p.add_argument("--plant", metavar="FILE",
                   help="your gripper's plant file (TOML): motor, drive, step, sensors, "
                        "objects (default: the paper's plant, examples/paper.toml)")
    p.add_argument("--change-to", metavar="OBJECT",
                   help="swap in this spring object mid-run (the paper's 1000 -> 200 N/m change "
                        "is --object nominal --change-to soft)")
    p.add_argument("--change-at", type=int, metavar="ITERATION",
                   help="the iteration, 1..--iterations (1 is the first), before which the "
                        "object changes: 1 swaps it before any tuning")
    p.add_argument("--motor", type=choice("motor", MOTOR_NAMES), default="callback",
                   help="callback: electrical dynamics in mjcb_act_dyn; native: MuJoCo's "
                        "<dcmotor> (default: callback)")
    p.add_argument("--motor-code", type=choice("motor code", MOTOR_CODES), default="auto",
                   help="the callback motor's code: C where it builds (auto), C or fail (c), "
                        "or the Python reference (python); the summary says which ran "
                        "(default: auto)")
    # The same three names as --motor-code (native_control.CONTROL_CODES imports mujoco).
    p.add_argument("--control-code", type=choice("control code", MOTOR_CODES), default="auto",
                   help="the controller and grip cycle inside the physics step: C where it "
                        "covers the run (auto: the impedance law, ideal sensors, no faults), C "
                        "or fail (c), or the Python reference (python); the log and summary "
                        "say which ran (default: auto)")
    p.add_argument("--mode", type=choice("mode", MODE_NAMES), default="online",
                   help="online: every particle on one running plant, as on hardware (the "
                        "paper); batch: one simulation per particle, the swarm stepped together "
                        "with mujoco.batch and the native motor (an offline study; the final "
                        "grip still uses --motor) (default: online)")
    p.add_argument("--threads", type=positive_int, default=1,
                   help="batch mode: threads of the batch; 2 help only when the second core "
                        "is idle (default 1)")
    p.add_argument("--tuner", default="pso", metavar="NAME",
                   help=f"the tuner, on the same budget: {', '.join(TUNERS)} (default: pso, "
                        "the paper's swarm); JobConfig checks it")
    p.add_argument("--linear-search", action="store_true",
                   help="PSO in linear (m, b, k) like the paper, instead of log10")
    p.add_argument("--realistic-sensors", action="store_true",
                   help="load-cell noise and filter, encoder quantisation (README)")
    p.add_argument("--fault", type=_fault, action="append", default=[], metavar="SPEC",
                   help="inject a fault, KIND:TARGET[:key=value,...] (repeatable; see "
                        "'Faults' below), e.g. spike:load_cell:at=2.0,size=30,duration=0.001")
    p.add_argument("--out", default="videos", help="output folder (default: videos/)")
    p.add_argument("--summary", help="summary JSON path (default: <out>/<object>.json)")
    p.add_argument("--no-video", action="store_true", help="skip the video")
    p.add_argument("--compare", action="store_true",
                   help="run the tuned controller through the change twice, adaptive and "
                        "non-adaptive (tuning stopped at the change, gains frozen), with the "
                        "same seed: one figure, one side-by-side video, one summary "
                        "(<object>-to-<object>-compare.*); without --change-to/--change-at "
                        f"the change is to {COMPARE_CHANGE_TO} before the middle iteration")
    p.add_argument("--width", type=_even_size(1280), default=640, help="video width (default 640)")
    p.add_argument("--height", type=_even_size(720), default=360,
                   help="video height (default 360)")
    p.add_argument("--fps", type=positive_int, default=30, help="video frame rate (default 30)")
    p.add_argument("--camera", default="overview", help="scene camera: overview, side or top")
    return p


def _check_writable(folder: str, what: str) -> None:
    from pso_mujoco.atomic import check_writable  # the check pso_mujoco.grip makes of out

    try:
        check_writable(folder, what)
    except ValueError as error:
        raise UsageError(f"argument {error}") from None


def _load_plant(args: argparse.Namespace) -> None:
    """args.plant_spec: the --plant file, read once here (the job gets the spec), or None
    for the paper's plant; its plausibility warnings are printed. Everything else about it
    (servo, sensors, force limit, objects) is JobConfig's to check."""
    from pso_mujoco.model.plantfile import load_plant

    args.plant_spec = None
    if args.plant is None:
        return
    try:
        spec = load_plant(args.plant)
    except ValueError as error:
        raise UsageError(f"argument --plant: {error}") from None
    for warning in spec.warnings():  # plausible? (README, "Plausibility warnings")
        print(f"warning: plant file {args.plant}: {warning}", file=sys.stderr)
    args.plant_spec = spec


def parse(argv: list[str], *, prog: str = "grip.py") -> argparse.Namespace:
    """The command line, checked without mujoco and without writing anything: the flags
    only the command line has. The job's own rules are JobConfig's (:func:`_job_config`)."""
    args = build_parser(prog).parse_args(argv)
    _load_plant(args)
    if args.compare and args.change_to is None and args.change_at is None:
        if args.object == COMPARE_CHANGE_TO:
            raise UsageError(f"argument --compare: the default change is to "
                             f"{COMPARE_CHANGE_TO}, which --object already is: give "
                             "--change-to and --change-at")
        args.change_to, args.change_at = COMPARE_CHANGE_TO, args.iterations // 2 + 1
    if args.impedance is not None and args.controller != "fixed":
        raise UsageError(f"argument --impedance: only with --controller fixed (the "
                         f"{args.controller} controller tunes its own (m, b, k))")
    if args.impedance is not None:
        _check_impedance(args.impedance)
    preset = CONTROLLERS.get(args.controller)  # None: a user's law, tuned
    if args.compare and preset is not None and not preset.tuned:
        raise UsageError("argument --compare: compares a tuned controller with and without "
                         f"adaptation: not with --controller {args.controller}")
    if args.compare and args.summary:
        raise UsageError("argument --summary: not with --compare (it writes "
                         "<object>-to-<object>-compare.json)")
    if args.camera not in ("overview", "side", "top"):
        raise UsageError(f"argument --camera: unknown camera {args.camera!r}: expected one of "
                         "overview, side, top")
    return args


def _check_impedance(values: list[float]) -> None:
    from pso_mujoco.control.types import ImpedanceParams  # pure: no mujoco

    try:
        ImpedanceParams(*values)
    except ValueError as error:
        raise UsageError(f"argument --impedance: {error}") from None


def check_object(args: argparse.Namespace) -> None:
    """Load and validate a user object file (imports mujoco: after the GL choice); a name
    (a built-in's or the plant file's) is left to JobConfig."""
    from pso_mujoco.model.scene import _looks_like_path, load_user_object

    if args.plant_spec is not None and args.plant_spec.object(args.object) is not None:
        return
    if args.object in OBJECTS or not _looks_like_path(args.object):
        return
    try:
        args.object = load_user_object(args.object)  # resolved once: the job takes it as is
    except ValueError as error:
        raise UsageError(f"argument --object: {error}") from None


def check_outputs(args: argparse.Namespace) -> None:
    """The output folders can be written (creates --out): the last check before running."""
    _check_writable(args.out, "--out")
    if args.summary:
        _check_writable(os.path.dirname(os.path.abspath(args.summary)), "--summary")


class Progress:
    """A tqdm bar over the whole job (each iteration, the final grip, the video), on a
    terminal only; also counts the iterations done, for an interrupted run's message."""

    def __init__(self, *, iterations: int, runs: int, stream=sys.stderr) -> None:
        from tqdm import tqdm

        self.iterations = iterations * runs
        self.done = 0
        # Per run its iterations and the final grip; then the outputs (figure, video).
        self.bar = tqdm(total=(iterations + 1) * runs + 1, unit="step", file=stream,
                        disable=not stream.isatty(), dynamic_ncols=True,
                        bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}<{remaining}]"
                                   "{postfix}")

    def __call__(self, event: str, report) -> None:
        if event == "iteration":
            self.done += 1
            self.bar.set_description(f"iteration {report.iteration + 1}")
            if report.best is not None:
                b = report.best
                values = " ".join(f"{f.name}={v:.3g}" for f, v in
                                  zip(dataclasses.fields(b), b.as_tuple(), strict=True))
                self.bar.set_postfix_str(
                    f"best ISE {report.best_cost:.4g} N²s (f={report.best_fitness:.3g}) "
                    f"{values}, bang-bang "
                    f"{100 * report.bangbang_fraction:.0f} %", refresh=False)
        else:
            self.bar.set_description(event)
        self.bar.update(1)

    def stage(self, name: str) -> None:
        self.bar.set_description(name)
        self.bar.update(1)

    def close(self) -> None:
        self.bar.close()


def _print_table(data: dict, units: tuple[str, ...]) -> None:
    """The summary on the console; ``units``: of the law's parameters (data["best"])."""
    final, learning = data["final"], data["learning"]
    best = data["best"]
    names = ", ".join(best)
    settle = final["settle_time_s"]
    stiffness = data["stiffness_N_per_m"]
    change = data["change"]
    tuned = data["iterations"] > 0
    rows = [
        ("object", f"{data['object']} ("
                   + ("stiffness not declared" if stiffness is None else f"{stiffness:g} N/m")
                   + ")"),
        *([("change", f"to {change['to']} ({change['stiffness_N_per_m']:g} N/m) before "
                      f"iteration {change['at_iteration']}")] if change else []),
        ("controller / motor", f"{data['controller']} / {data['motor']}"),
        (f"best {names}" if tuned else f"{names} (not tuned)",
         ", ".join(f"{value:.4g} {unit}" for value, unit in
                   zip(best.values(), units, strict=True))),
        ("best found at iteration", str(data["best_iteration"]) if tuned else "no tuning"),
        (f"final grip on {final['object']}: ISE", f"{final['ise']:.4g} N²·s"),
        ("settle time (±2 % from close)", "not settled" if settle is None else f"{settle:.3f} s"),
        ("overshoot", f"{final['overshoot_N']:.3f} N"),
        ("steady-state error", f"{final['steady_state_error_N']:.4f} N"),
        ("peak force, final / learning",
         f"{final['peak_force_N']:.2f} N / "
         + ("no learning" if learning["peak_force_N"] is None
            else f"{learning['peak_force_N']:.2f} N")),
        *([("bang-bang share in learning", f"{100 * learning['bangbang_fraction']:.1f} %")]
          if tuned else []),
        ("simulated / wall", f"{data['sim_time_s']:.0f} s / {data['wall_time_s']:.1f} s "
                             f"({data['realtime_factor']:.1f}x real time)"),
        ("video", str(data["video"])),
        ("figure / trace", f"{data['figure']} / {data['trace']}"),
    ]
    if data["faults"] or data["recoveries"]:
        started = sum(f["started_s"] is not None for f in data["faults"])
        rows.insert(-2, ("faults started / recoveries",
                         f"{started} of {len(data['faults'])} / {len(data['recoveries'])}"))
        if data["true_peak_force_N"] is not None:
            rows.insert(-2, ("true peak force (faults)", f"{data['true_peak_force_N']:.2f} N"))
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")


#: The GL backends mujoco knows (MUJOCO_GL); any other value makes ``import mujoco`` fail.
KNOWN_GL = ("egl", "osmesa", "glfw")


def _check_gl(video: bool) -> None:
    """MUJOCO_GL is one mujoco can load (checked before mujoco is imported), and with a
    video a backend renders here."""
    chosen = os.environ.get("MUJOCO_GL")
    if chosen and chosen.lower() not in KNOWN_GL:
        raise UsageError(f"environment MUJOCO_GL: unknown backend {chosen!r}: expected one of "
                         f"{', '.join(KNOWN_GL)}, or leave it unset")
    if video:
        from pso_mujoco.render import NoGLBackendError, choose_gl_backend

        try:
            choose_gl_backend()
        except NoGLBackendError as error:
            raise UsageError(f"argument --no-video: {error}") from None


def _job_config(args: argparse.Namespace):
    from pso_mujoco.control.sensors import SensorModel
    from pso_mujoco.control.types import ImpedanceParams
    from pso_mujoco.job import JobConfig

    try:  # the job's own checks: the one validation pso_mujoco.grip shares
        return JobConfig(
            object=args.object, force=args.force, iterations=args.iterations,
            particles=args.particles, seed=args.seed, controller=args.controller,
            change_to=args.change_to, change_at=args.change_at, motor=args.motor,
            motor_code=args.motor_code, control_code=args.control_code,
            log_space=not args.linear_search, tuner=args.tuner,
            sensors=SensorModel.realistic() if args.realistic_sensors else SensorModel(),
            faults=tuple(args.fault), mode=args.mode, threads=args.threads,
            plant=args.plant_spec,
            **({"fixed": ImpedanceParams(*args.impedance)} if args.impedance else {}),
        )
    except ValueError as error:
        raise UsageError(_flag_error(str(error))) from None


#: JobConfig's fields whose flag is not the field's name with "-" for "_".
_FLAGS = {"faults": "--fault", "fault": "--fault", "sensors": "--realistic-sensors",
          "fixed": "--impedance", "log_space": "--linear-search", "PlantSpec": "--plant",
          "change_to and change_at": "--change-to/--change-at"}


def _flag_error(message: str) -> str:
    """A JobConfig error as a usage line: named after the flag of the field it opens with
    ("change_at: ..." -> "argument --change-at: ..."; a leading "field:" is dropped; a
    message naming no field, as a user law's, is the controller's)."""
    from pso_mujoco.job import JobConfig  # after the GL choice, as every caller is

    fields = {f.name for f in dataclasses.fields(JobConfig) if f.init}
    match = re.match(r"([A-Za-z_]+(?: and [a-z_]+)?)(:\s*)?", message)
    field = match.group(1) if match else ""
    unknown = re.match(r"unknown ([a-z_]+) '", message)  # _unknown_name_message's lines
    if unknown and unknown.group(1) in fields:
        return f"argument --{unknown.group(1).replace('_', '-')}: {message}"
    if field == "plant":  # "plant file FILE: ..."
        return f"argument --plant: {message}"
    flag = _FLAGS.get(field) or ("--" + field.replace("_", "-") if field in fields
                                 else "--controller")
    if match and match.group(2) and field in (*fields, *_FLAGS):
        message = message[match.end():]
    return f"argument {flag}: {message}"


def _outputs(args: argparse.Namespace, stem: str) -> list[str]:
    """The files a run writes (all but the log), to remove if it is interrupted."""
    paths = [os.path.join(args.out, f"{stem}.{ext}") for ext in ("png", "csv", "json", "mp4")]
    if args.summary:
        paths.append(args.summary)
    if args.compare:
        paths.append(os.path.join(args.out, f"{stem}-frames.csv"))  # the video's clock
    return paths


def main(argv: list[str] | None = None, *, prog: str = "grip.py") -> int:
    """The command: 0 done, 1 rendering failed, 2 bad input, 130 / 143 interrupted by
    SIGINT / SIGTERM (the log kept, nothing else written). ``prog`` names it in --help's
    usage and in error lines (grip.py, pso-grip, python -m pso_mujoco, pso-mujoco grip)."""
    with stoppable(prog):
        return _main(argv, prog=prog)


def _main(argv: list[str] | None, *, prog: str) -> int:
    try:
        args = parse(sys.argv[1:] if argv is None else argv, prog=prog)
        _check_gl(not args.no_video)
        check_object(args)
        config = _job_config(args)  # before --out is made: a rejection writes nothing
        check_outputs(args)
    except UsageError as error:
        print(f"{prog}: error: {error}", file=sys.stderr)
        return 2

    from pso_mujoco.job import run_compare, run_job
    from pso_mujoco.outputs import write_compare_outputs, write_outputs

    runs = 2 if args.compare else 1
    stem = f"{config.name}-compare" if args.compare else config.name
    outputs = _outputs(args, stem)
    before = {path: _mtime(path) for path in outputs}
    log_path = os.path.join(args.out, f"{stem}.log")
    tuned = config.resolved_controller.tuned
    progress = Progress(iterations=args.iterations if tuned else 0, runs=runs)
    with open(log_path, "w", buffering=1) as log_file:  # line-buffered: survives a crash
        def log(line: str) -> None:
            log_file.write(line + "\n")

        log(f"{prog} {' '.join(sys.argv[1:] if argv is None else argv)}")
        if not tuned:
            plan = "no tuning (fixed gains), one grip"
        else:
            cycles = args.iterations * (args.particles + 1)
            plan = (f"{args.iterations} iterations x {args.particles} particles = {cycles} grip "
                    "cycles, then a final grip")
        print(f"{args.controller} on {config.label}: {plan}"
              + (" (twice: adaptive, then non-adaptive)" if args.compare else ""),
              file=sys.stderr)
        for fault in args.fault:
            log(f"fault scheduled: {fault.spec}")
        try:
            if args.compare:
                result = run_compare(config, progress=progress, log=log, fps=args.fps)
            else:
                result = run_job(config, progress=progress, log=log, fps=args.fps)
            progress.stage("video" if not args.no_video else "outputs")
            try:
                if args.compare:
                    data = write_compare_outputs(result, out_dir=args.out,
                                                 video=not args.no_video, width=args.width,
                                                 height=args.height, fps=args.fps,
                                                 camera=args.camera)
                else:
                    data = write_outputs(result, out_dir=args.out, summary_path=args.summary,
                                         video=not args.no_video, width=args.width,
                                         height=args.height, fps=args.fps, camera=args.camera)
            except KeyboardInterrupt:
                raise
            except Exception as error:  # the summary and figure are already written
                if stopping():  # a Ctrl-C stopped ffmpeg too: its error is the interrupt's
                    raise KeyboardInterrupt from None
                log(f"rendering failed: {error!r}")
                print(f"{prog}: rendering failed ({error}); the summary and figure are in "
                      f"{args.out}", file=sys.stderr)
                return 1
        except KeyboardInterrupt as interrupt:  # Ctrl-C, or SIGTERM (interrupt.Terminated)
            progress.close()
            for path in outputs:  # nothing half-written: what this run wrote goes
                if _mtime(path) != before[path]:
                    os.remove(path)
            message = (f"interrupted after {progress.done} of {progress.iterations} "
                       "iterations; the log is kept, no other output written")
            log(message)
            print(f"{prog}: {message}: {log_path}", file=sys.stderr)
            return exit_code(interrupt)
        progress.close()
        if args.compare:
            log("done")
        else:
            log(f"done: {data['sim_time_s']:.1f} s simulated in {data['wall_time_s']:.1f} s")
    if args.compare:
        _print_compare(data)
    else:
        _print_table(data, config.resolved_controller.law.parameters.units)
    return 0


def _mtime(path: str) -> int | None:
    try:
        return os.stat(path).st_mtime_ns
    except OSError:
        return None


def _print_compare(data: dict) -> None:
    floor = data["speed_limited_floor_N2s"]
    change = data["change"]
    print(f"{data['object']} -> {change['to']} before iteration {change['at_iteration']}, "
          f"seed {data['seed']}; speed-limited floor {floor:.4g} N²·s")
    for key, label in (("adaptive", "adaptive"), ("non_adaptive", "non-adaptive (frozen)")):
        run = data[key]
        final = run["final"]
        settle = final["settle_time_s"]
        print(f"  {label:<22} final ISE {final['ise']:.4g} N²·s ({final['ise'] / floor:.2f}× "
              f"the floor), settle "
              + ("not settled" if settle is None else f"{settle:.3f} s"))
    print(f"figure {data['figure']}, video {data['video']}")


def console_main() -> int:
    """The ``pso-grip`` console script."""
    return main(prog="pso-grip")


if __name__ == "__main__":
    sys.exit(main())
