"""What a published number came from: the versions of Python, numpy and MuJoCo.

Every summary, run record and generated page names them (issue 19): MuJoCo's contact
solver moves last bits from one release to the next, and the sponge's flexcomp contacts
amplify those into percent (docs/testing.md, "Tests"). Read from the installed distributions'
metadata, so this module imports neither numpy nor mujoco.
"""

from __future__ import annotations

import importlib.metadata
import platform

__all__ = ["DISTRIBUTIONS", "describe", "versions", "versions_line"]

#: The distributions whose versions a result depends on, by the key a record uses.
DISTRIBUTIONS = {"numpy": "numpy", "mujoco": "mujoco"}


def versions() -> dict[str, str]:
    """``{"python": ..., "numpy": ..., "mujoco": ...}`` of this interpreter."""
    found = {"python": platform.python_version()}
    for key, dist in DISTRIBUTIONS.items():
        try:
            found[key] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            found[key] = "not installed"
    return found


def describe(found: dict[str, str] | None = None) -> str:
    """One line for a page: ``Python 3.11.7, numpy 2.4.6, MuJoCo 4.2.0``."""
    found = versions() if found is None else found
    return (f"Python {found.get('python', '?')}, numpy {found.get('numpy', '?')}, "
            f"MuJoCo {found.get('mujoco', '?')}")


def versions_line(sessions: list[dict]) -> str:
    """The versions the sweeps ran under (Python, numpy, MuJoCo; a page's header quotes
    it): each distinct set once; where no sweep is recorded, this interpreter's."""
    seen = []
    for session in sessions:
        line = (describe(session["versions"]) if "versions" in session
                else "versions not recorded (a sweep from before they were)")
        if line not in seen:
            seen.append(line)
    return "; ".join(seen) if seen else describe()
