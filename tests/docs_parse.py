"""Validate documented commands by their programs' real parsers, without running them.

``python tests/docs_parse.py FILE.json``: FILE holds a list of commands (strings); prints
one JSON line per command, ``{"command": ..., "ok": bool, "why": ...}``. A command of the
repository's scripts or console entry points runs its program's own ``main`` until its
argparse parser has accepted the arguments, then stops (its outermost
``ArgumentParser.parse_args`` or ``parse_known_args`` call raises :class:`Parsed` after a
successful parse); a rejected argument exits 2 with the
parser's message. The rules for each program: tests/docs_blocks.py.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import runpy
import shlex
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


class Parsed(BaseException):  # noqa: N818 (not an error: the parse succeeded)
    """Raised right after a parser accepted its arguments: the command stops there."""


_parse_args = argparse.ArgumentParser.parse_args
_parse_known_args = argparse.ArgumentParser.parse_known_args
_depth = 0  # > 0 inside a program's own parse call: argparse's inner calls pass through


def _stop_after(parse):
    def patched(self, *args, **kwargs):
        global _depth
        if _depth:
            return parse(self, *args, **kwargs)
        _depth += 1
        try:
            namespace = parse(self, *args, **kwargs)
        finally:
            _depth -= 1
        raise Parsed(namespace)

    return patched


def _console_scripts() -> dict[str, str]:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]


def _extras() -> set[str]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    return set(project.get("optional-dependencies", {}))


def _call(target, argv: list[str]) -> tuple[bool, str]:
    """Run ``target()`` with ``sys.argv = argv`` until its parser accepts (or rejects)."""
    err = io.StringIO()
    old_argv = sys.argv
    sys.argv = argv
    argparse.ArgumentParser.parse_args = _stop_after(_parse_args)
    argparse.ArgumentParser.parse_known_args = _stop_after(_parse_known_args)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()) as out:
            target()
    except Parsed:
        return True, "parsed"
    except SystemExit as stop:
        if stop.code in (0, None) and ("-h" in argv or "--help" in argv or "--version" in argv):
            return True, "help"
        return False, f"exit {stop.code}: {err.getvalue().strip() or out.getvalue().strip()}"
    except Exception as error:  # noqa: BLE001 (reported, the test fails on it)
        return False, f"{type(error).__name__}: {error}"
    finally:
        argparse.ArgumentParser.parse_args = _parse_args
        argparse.ArgumentParser.parse_known_args = _parse_known_args
        sys.argv = old_argv
    return False, "the program returned without parsing its arguments"


def check(command: str) -> tuple[bool, str]:
    words = shlex.split(command)
    while words and "=" in words[0] and not words[0].startswith("-"):
        words = words[1:]  # VAR=value before the command
    if not words:
        return False, "empty command"
    program, args = words[0], words[1:]
    scripts = _console_scripts()
    if program in scripts:
        module, _, function = scripts[program].partition(":")
        import importlib

        entry = getattr(importlib.import_module(module), function)
        return _call(entry, [program, *args])
    if program == "make":
        targets = [a for a in args if not a.startswith("-")]
        run = subprocess.run(["make", "-n", *targets], cwd=ROOT, capture_output=True,
                             text=True)
        return run.returncode == 0, f"make -n: {run.stderr.strip() or 'a target'}"
    if program in ("pip", "pip3"):
        program, args = "python", ["-m", "pip", *args]
    if Path(program).name in ("python", "python3"):
        if args[:2] == ["-m", "pip"]:
            if args[2:3] != ["install"]:
                return False, "no rule for pip other than install"
            for spec in args[3:]:
                if spec.startswith("-"):
                    continue
                if not spec.startswith(".["):
                    return False, f"pip install {spec}: not this package's extras"
                wanted = set(spec[2:-1].split(","))
                if not wanted <= _extras():
                    return False, f"pip install {spec}: no extra {sorted(wanted - _extras())}"
            return True, "extras declared"
        if args[:2] == ["-m", "pytest"]:
            paths = [a.split("::")[0] for a in args[2:] if not a.startswith("-")]
            missing = [p for p in paths if not (ROOT / p).exists()]
            return not missing and bool(paths), f"pytest paths {paths}, missing {missing}"
        if args[:1] == ["-m"]:
            module = args[1]
            return _call(lambda: runpy.run_module(module, run_name="__main__",
                                                  alter_sys=True), [module, *args[2:]])
        if args and args[0].startswith("scripts/") and args[0].endswith(".py"):
            script = ROOT / args[0]
            if not script.is_file():
                return False, f"no script {args[0]}"
            return _call(lambda: runpy.run_path(str(script), run_name="__main__"),
                         [str(script), *args[1:]])
        if args and args[0].startswith("examples/") and args[0].endswith(".py"):
            return (ROOT / args[0]).is_file(), "an example (tests/test_docs.py runs them all)"
    return False, f"no rule for the program {program!r} (tests/docs_blocks.py)"


def main() -> None:
    os.chdir(ROOT)
    sys.path.insert(0, str(ROOT / "scripts"))
    for command in json.loads(Path(sys.argv[1]).read_text()):
        ok, why = check(command)
        print(json.dumps({"command": command, "ok": ok, "why": why}), flush=True)


if __name__ == "__main__":
    main()
