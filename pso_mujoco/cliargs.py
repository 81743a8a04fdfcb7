"""argparse value types and parsers shared by the command-line tools in scripts/.

Pure Python, no mujoco import: scripts/grip.py parses its arguments before it
chooses MUJOCO_GL, which must happen before mujoco is imported.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from pso_mujoco.model.params import _unknown_name_message

__all__ = ["ExitParser", "Parser", "UsageError", "choice", "nonnegative_int", "positive_int"]


class UsageError(Exception):
    """A bad command line: one line on stderr, exit code 2."""


class Parser(argparse.ArgumentParser):
    """argparse that raises :class:`UsageError` on bad input (no usage dump): the tool's
    main prints it in one line and exits 2, as it does its own checks' errors."""

    def error(self, message: str) -> None:
        raise UsageError(message)


class ExitParser(argparse.ArgumentParser):
    """argparse that prints one line, ``PROG: error: MESSAGE``, and exits 2 on bad input."""

    def error(self, message: str):
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _int_at_least(value: str, low: int) -> int:
    try:
        number = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {value!r}") from None
    if number < low:
        raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {number}")
    return number


def positive_int(value: str) -> int:
    """An integer >= 1."""
    return _int_at_least(value, 1)


def nonnegative_int(value: str) -> int:
    """An integer >= 0 (a seed: numpy's SeedSequence takes no negative entropy)."""
    return _int_at_least(value, 0)


def choice(kind: str, names: Sequence[str]) -> Callable[[str], str]:
    """One of ``names``, with "did you mean" on a typo."""
    def parse(value: str) -> str:
        if value in names:
            return value
        raise argparse.ArgumentTypeError(_unknown_name_message(kind, value, names))
    return parse
