"""The code blocks of the README and the docs, and the rules that check each (tests/test_docs.py).

A block is a fenced block (```` ```LANG ````); its language decides how it is checked:

* ``python``: run as written, in a fresh namespace, in a scratch folder that has the
  repository's ``examples/``, ``models/`` and ``scripts/`` (so relative paths work and
  outputs land there), headless (``MUJOCO_GL=egl``, no ``DISPLAY``).
* ``bash``: every command runs as written in that scratch folder (``bash -e``, the venv's
  ``python`` and console scripts first on ``PATH``) and must exit 0.
* ``shell``: commands that take minutes (a full tuning, a 40-minute suite, a real rig's
  port). Each is validated by its program's real parser, not run: the repository's
  ``scripts/*.py``, ``python -m pso_mujoco`` and the console scripts (``pso-mujoco``,
  ``pso-grip``, ``pso-rig``) parse their arguments with their own argparse parser and stop
  right after it accepted them (:mod:`tests.docs_parse`); ``make TARGET`` must be a target
  (``make -n``); ``pip install -e '.[EXTRA]'`` must name extras pyproject.toml declares;
  ``python -m pytest PATH...`` must name test files that exist. A command of any other
  program fails the test: there is no rule for it.
* ``c``: an outline of the firmware's C API. Every ``pso_*`` / ``PSO_*`` name in it must be
  declared in the firmware's headers (``pso_mujoco/firmware/*.h``).
* ``text``: output, equations or diagrams: not code.

Any other language, a fence without one, or an indented (unfenced) code block fails.
"""

from __future__ import annotations

import re
import shlex
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: The pages whose blocks are checked: the README, the site's pages (docs/firmware.md
#: includes the firmware's README, checked as itself).
def documents() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md")),
            ROOT / "pso_mujoco" / "firmware" / "README.md"]


LANGUAGES = ("python", "bash", "shell", "c", "text")
_FENCE = re.compile(r"^(?P<indent>\s*)```(?P<lang>[^\s`]*)\s*$")


@dataclass(frozen=True)
class Block:
    path: Path
    line: int  # 1-based, the opening fence
    lang: str
    text: str

    @property
    def where(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"


def blocks(path: Path) -> list[Block]:
    """The fenced blocks of one Markdown file, each dedented by its fence's indent."""
    out, lines = [], path.read_text().split("\n")
    i = 0
    while i < len(lines):
        match = _FENCE.match(lines[i])
        if not match:
            i += 1
            continue
        indent, start, body = len(match["indent"]), i, []
        i += 1
        while i < len(lines) and lines[i].strip() != "```":
            body.append(lines[i][indent:] if lines[i][:indent].strip() == "" else lines[i])
            i += 1
        if i == len(lines):
            raise ValueError(f"{path}:{start + 1}: a fence that never closes")
        out.append(Block(path, start + 1, match["lang"], "\n".join(body) + "\n"))
        i += 1
    return out


def rendered_code_blocks(path: Path) -> int:
    """How many <pre> blocks Python-Markdown renders from the file, as the site does
    (superfences: fences inside lists too); more than the fences means an indented block."""
    import markdown

    html = markdown.markdown(path.read_text(),
                             extensions=["tables", "attr_list", "pymdownx.superfences"])
    return html.count("<pre")


def commands(text: str) -> list[str]:
    """The commands of a shell block: continuation lines joined, comments and blank lines
    dropped."""
    joined = text.replace("\\\n", " ")
    out = []
    for line in joined.split("\n"):
        words = shlex.split(line, comments=True)
        if words:
            out.append(shlex.join(words))
    return out
