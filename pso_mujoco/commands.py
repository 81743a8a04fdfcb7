"""``pso-mujoco``: the command lines of the testbed as subcommands of one.

  pso-mujoco grip --object soft              # the main job (= scripts/grip.py, pso-grip)
  pso-mujoco rig --virtual tune              # through the rig protocol (= pso-rig)
  pso-mujoco study --list                    # = python scripts/study.py --list
  pso-mujoco grip --help                     # each subcommand's own options

Each subcommand is the existing tool, called with the rest of the command line: no
option is parsed or checked here. ``grip`` and ``rig`` are the package's own
(:mod:`pso_mujoco.cli`, :mod:`pso_mujoco.rigcli`) and run from an installed wheel. The
others are the repository's scripts/*.py (they read and write its docs/, studies/ and
tests/data/), run by their ``main(argv)`` from a clone or an editable install (``pip
install -e .``); from a wheel they say that they need the repository. Bad input: one line,
exit 2 ("did you mean" for a mistyped subcommand).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from dataclasses import dataclass
from pathlib import Path

from pso_mujoco.cliargs import ExitParser
from pso_mujoco.model.params import _unknown_name_message

__all__ = ["COMMANDS", "Command", "main", "repository"]


@dataclass(frozen=True)
class Command:
    """One subcommand: its one-line help and what runs it."""

    summary: str
    module: str | None = None  # the package's module whose main(argv, prog=) runs it
    script: str | None = None  # else the repository's scripts/<script>, by its main(argv)


COMMANDS = {
    "grip": Command("tune the hybrid controller online on one object, then grip",
                    module="pso_mujoco.cli"),
    "study": Command("a study: scenario × tuner × controller × seed, local or Ray",
                     script="study.py"),
    "identify": Command("identify a plant file (motor, object) from a log",
                        script="identify.py"),
    "record": Command("record an identification log from the testbed", script="record.py"),
    "realism": Command("what each hardware-realism feature does (docs/reports/realism.md)",
                       script="realism.py"),
    "reproduce": Command("reproduce the paper's claims, on its plant and on MuJoCo",
                         script="reproduce_paper.py"),
    "bench": Command("benchmark every simulation path against the physics limit",
                     script="bench.py"),
    "rig": Command("tune and grip through the rig protocol (serial or virtual)",
                   module="pso_mujoco.rigcli"),
    "plant": Command("what a plant file implies: derived numbers, linear model",
                     script="plant.py"),
    "firmware": Command("the firmware core on emulated Cortex-M boards (QEMU)",
                        script="firmware.py"),
}


def repository() -> Path | None:
    """The checkout this package runs from (scripts/ beside it), or None (a wheel)."""
    root = Path(__file__).resolve().parent.parent
    if (root / "pyproject.toml").is_file() and (root / "scripts").is_dir():
        return root
    return None


def _parser(prog: str) -> ExitParser:
    """The help: every subcommand on one line, then where each runs."""
    import pso_mujoco  # its __version__ (the package, not a layer)

    width = max(map(len, COMMANDS))
    listing = "\n".join(f"  {name:<{width}}  {command.summary}"
                         for name, command in COMMANDS.items())
    notes = (f"{prog} COMMAND --help gives a command's own options: the rest of the\n"
             "line goes to it unchanged. grip and rig are the package's own (pso-grip,\n"
             "pso-rig) and run from an installed wheel; the others run the repository's\n"
             "scripts/*.py and need a clone (pip install -e .).")
    p = ExitParser(prog=prog, usage=f"{prog} [-h] [--version] COMMAND [ARGS ...]",
                   description="The PSO force-control testbed's command lines, one "
                               "subcommand each.",
                   epilog=f"commands:\n{listing}\n\n{notes}",
                   formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"%(prog)s {pso_mujoco.__version__}")
    return p


def _run_script(name: str, command: Command, argv: list[str], prog: str) -> int:
    root = repository()
    path = None if root is None else root / "scripts" / command.script
    if path is None or not path.is_file():
        where = Path(__file__).resolve().parent.parent
        print(f"{prog}: error: {name!r} runs the repository's scripts/{command.script}, which "
              f"this installation ({where}) does not have: run it from a clone (pip install "
              f"-e .); grip and rig need no repository", file=sys.stderr)
        return 2
    # A module of its own name: the script's `if __name__ == "__main__"` stays unrun.
    spec = importlib.util.spec_from_file_location(f"pso_mujoco_script_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    result = module.main(argv)
    # The scripts' own exit codes: an int (sys.exit(main())), else 0 (main() returns a
    # result, and bad input exits 2 from its parser).
    return result if type(result) is int else 0


def main(argv: list[str] | None = None, *, prog: str = "pso-mujoco") -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0].startswith("-"):
        if argv and argv[0] not in ("-h", "--help", "--version"):
            print(f"{prog}: error: unrecognized argument {argv[0]}: give a command first "
                  f"({', '.join(COMMANDS)}); {prog} --help lists them", file=sys.stderr)
            return 2
        if not argv:
            print(f"{prog}: error: give a command: one of {', '.join(COMMANDS)} ({prog} "
                  "--help lists them)", file=sys.stderr)
            return 2
        _parser(prog).parse_args(argv[:1])  # prints the help or the version, exits 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"{prog}: error: {_unknown_name_message('command', name, COMMANDS)}",
              file=sys.stderr)
        return 2
    command = COMMANDS[name]
    if command.module is not None:
        run = importlib.import_module(command.module).main
        return run(rest, prog=f"{prog} {name}")
    return _run_script(name, command, rest, prog)


if __name__ == "__main__":
    sys.exit(main())
