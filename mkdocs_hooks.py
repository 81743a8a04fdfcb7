"""mkdocs hooks: the API reference's entries, written where docs/api.md asks for them.

``<!-- api: top level -->`` becomes one mkdocstrings entry per name of
``pso_mujoco.__all__``, at the module ``pso_mujoco._WHERE`` says it lives in, so the
reference follows the package; ``<!-- api: modules ... -->`` lists the public modules, one
a line, each rendered whole. Read statically: nothing of the package is imported but its
``__init__`` (which loads no numpy or mujoco).
"""

from __future__ import annotations

import re

_MODULES = re.compile(r"<!-- api: modules\n(.*?)-->", re.S)
_TOP = "<!-- api: top level -->"


def top_level_entries() -> list[str]:
    """``module.name`` for each public name of the top level (but ``__version__``)."""
    import pso_mujoco

    return [f"{pso_mujoco._WHERE[name]}.{name}" for name in pso_mujoco.__all__
            if name != "__version__"]


def _entry(path: str, *, heading: int, members: bool) -> str:
    options = [f"heading_level: {heading}"]
    if not members:
        options.append("members: false")
    return f"::: {path}\n    options:\n" + "".join(f"      {o}\n" for o in options)


def on_page_markdown(markdown: str, page, config, files) -> str:
    if page.file.src_uri != "api.md":
        return markdown
    top = "\n".join(_entry(path, heading=3, members=False) for path in top_level_entries())
    markdown = markdown.replace(_TOP, top)

    def modules(match: re.Match) -> str:
        names = match.group(1).split()
        return "\n".join(_entry(name, heading=3, members=True) for name in names)

    return _MODULES.sub(modules, markdown)
