"""Shared fixtures: each examples/*.py runs once per session, headless, whichever tests
read its output (tests/test_docs.py runs every example; tests/test_user_law.py reads
p_law.py's lines)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def headless_env() -> dict[str, str]:
    """No display (MUJOCO_GL=egl), the venv's programs first on PATH, no MkDocs 2 banner."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(MUJOCO_GL="egl", PYTHONPATH=str(ROOT), NO_MKDOCS_2_WARNING="1",
               PATH=f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}",
               PYTHONUNBUFFERED="1")
    return env


@pytest.fixture(scope="session")
def example_run():
    """``example_run("p_law.py")``: the CompletedProcess of ``python examples/p_law.py``
    from the repository's root, run once per session."""
    done: dict[str, subprocess.CompletedProcess] = {}

    def run(name: str) -> subprocess.CompletedProcess:
        if name not in done:
            done[name] = subprocess.run([sys.executable, str(Path("examples") / name)],
                                        cwd=ROOT, env=headless_env(), capture_output=True,
                                        text=True, timeout=300)
        return done[name]

    return run
