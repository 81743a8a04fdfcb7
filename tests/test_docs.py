"""The documentation: the site builds strictly, and every code block and example runs.

Issue 22, item 5. The rules per block language are in tests/docs_blocks.py and on the
testing page (docs/testing.md, "The documentation's code"). The summary contract's field
list (docs/job.md) is held to the keys a real small job writes.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import headless_env as _env
from docs_blocks import LANGUAGES, ROOT, blocks, commands, documents, rendered_code_blocks


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    """A folder with the repository's examples/, models/ and scripts/: documented relative
    paths work in it, and what the commands write stays in it."""
    folder = tmp_path_factory.mktemp("docs")
    for name in ("examples", "models", "scripts"):
        (folder / name).symlink_to(ROOT / name)
    (folder / "videos").mkdir()
    return folder


ALL = [block for path in documents() for block in blocks(path)]
PAGES = documents()


def test_the_documents_have_blocks_of_every_kind():
    """The collector is not blind: it finds the README's and the guide's blocks."""
    kinds = {block.lang for block in ALL}
    assert {"python", "bash", "shell", "text", "c"} <= kinds, kinds
    assert any(b.path.name == "README.md" and b.lang == "python" for b in ALL)


@pytest.mark.parametrize("path", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_every_code_block_is_fenced_with_a_known_language(path):
    found = blocks(path)
    unknown = [f"{b.where} ```{b.lang}" for b in found if b.lang not in LANGUAGES]
    assert not unknown, f"fences need one of {LANGUAGES}: {unknown}"
    assert rendered_code_blocks(path) == len(found), (
        f"{path.relative_to(ROOT)}: an indented code block (not fenced): fence it with a "
        f"language, ```text for output")


PYTHON = [b for b in ALL if b.lang == "python"]


def test_python_blocks_run_as_written(scratch):
    """Every python block, each in a fresh namespace, in one interpreter (a block that
    appears twice, the README's and the home page's, runs once), in the scratch folder."""
    unique: dict[str, list[str]] = {}
    for block in PYTHON:
        unique.setdefault(block.text, []).append(block.where)
    code = [(" = ".join(wheres), text) for text, wheres in unique.items()]
    runner = ("import json, sys\n"
              "for where, text in json.load(open(sys.argv[1])):\n"
              "    print('-- block', where, flush=True)\n"
              "    exec(compile(text, where, 'exec'), {'__name__': '__main__'})\n"
              "print('-- all ran', flush=True)\n")
    listing = scratch / "python-blocks.json"
    listing.write_text(json.dumps(code))
    run = subprocess.run([sys.executable, "-c", runner, str(listing)], cwd=scratch,
                         env=_env(), capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, f"{run.stdout[-3000:]}\n{run.stderr[-3000:]}"
    assert run.stdout.count("-- block ") == len(code) and "-- all ran" in run.stdout


BASH = [b for b in ALL if b.lang == "bash"]


@pytest.mark.parametrize("block", BASH, ids=[b.where for b in BASH])
def test_bash_blocks_run_as_written(block, scratch):
    assert commands(block.text), f"{block.where}: an empty block"
    run = subprocess.run(["bash", "-e", "-o", "pipefail", "-c", block.text], cwd=scratch,
                         env=_env(), capture_output=True, text=True, timeout=180)
    assert run.returncode == 0, f"{block.where}\n{run.stdout[-2000:]}\n{run.stderr[-2000:]}"


SHELL = [(b.where, command) for b in ALL if b.lang == "shell" for command in commands(b.text)]


def test_shell_commands_are_accepted_by_their_real_parsers(tmp_path):
    """The documented commands that take minutes, each validated by its program's parser
    in one interpreter (tests/docs_parse.py)."""
    assert len(SHELL) > 20
    listing = tmp_path / "commands.json"
    listing.write_text(json.dumps([command for _, command in SHELL]))
    run = subprocess.run([sys.executable, str(ROOT / "tests" / "docs_parse.py"), str(listing)],
                         cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    results = [json.loads(line) for line in run.stdout.splitlines() if line.startswith("{")]
    assert [r["command"] for r in results] == [command for _, command in SHELL]
    failed = [f"{where}: {r['command']}: {r['why']}" for (where, _), r in zip(SHELL, results,
                                                                            strict=True)
              if not r["ok"]]
    assert not failed, "\n".join(failed)


def test_a_bad_documented_command_fails_its_parse(tmp_path):
    """The parse rule can fail: a mistyped option, an unknown program, a missing extra."""
    bad = ["python scripts/grip.py --objekt soft", "pso-mujoco grip --iterations zero",
           "frobnicate --now", "pip install -e '.[nope]'", "make no-such-target",
           "python scripts/study.py --tuners pso --seeds"]
    listing = tmp_path / "bad.json"
    listing.write_text(json.dumps(bad))
    run = subprocess.run([sys.executable, str(ROOT / "tests" / "docs_parse.py"), str(listing)],
                         cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=120)
    results = [json.loads(line) for line in run.stdout.splitlines() if line.startswith("{")]
    assert [r["ok"] for r in results] == [False] * len(bad), results


def _declared_names() -> set[str]:
    headers = (ROOT / "pso_mujoco" / "firmware").glob("*.h")
    return set(re.findall(r"\b(?:pso|PSO)_\w+", "".join(h.read_text() for h in headers)))


C = [b for b in ALL if b.lang == "c"]


@pytest.mark.parametrize("block", C, ids=[b.where for b in C])
def test_c_outlines_name_only_the_firmwares_declared_api(block):
    named = set(re.findall(r"\b(?:pso|PSO)_\w+", block.text))
    assert named, f"{block.where}: names none of the firmware's API"
    assert named <= _declared_names(), sorted(named - _declared_names())


EXAMPLES = sorted((ROOT / "examples").glob("*.py"))


@pytest.mark.parametrize("example", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_every_example_runs_headless(example, example_run):
    assert len(EXAMPLES) >= 1
    run = example_run(example.name)
    assert run.returncode == 0, f"{example.name}\n{run.stdout[-2000:]}\n{run.stderr[-2000:]}"


def test_the_site_builds_strictly_offline(tmp_path):
    """mkdocs build --strict: every page, link, anchor and API entry resolves. Needs the
    docs extra (make test installs it): without it this fails, it does not skip."""
    try:
        import mkdocs  # noqa: F401
        import mkdocstrings  # noqa: F401
    except ImportError as error:
        pytest.fail(f"{error}: install the docs extra, pip install -e '.[test,docs]'")
    run = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet",
                          "--site-dir", str(tmp_path / "site")], cwd=ROOT, env=_env(),
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-4000:]
    assert (tmp_path / "site" / "api" / "index.html").is_file()
    api = (tmp_path / "site" / "api" / "index.html").read_text()
    import importlib.util

    import pso_mujoco

    spec = importlib.util.spec_from_file_location("mkdocs_hooks", ROOT / "mkdocs_hooks.py")
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    entries = hooks.top_level_entries()
    assert len(entries) == len(pso_mujoco.__all__) - 1  # every name but __version__
    for entry in entries:
        assert f'id="{entry}"' in api, f"the API reference has no entry for {entry}"


def _flat_keys(value, prefix: str = "") -> set[str]:
    """Every field of a JSON value as the contract names it: ``a.b``, ``a[].b``."""
    keys = set()
    if isinstance(value, dict):
        for key, item in value.items():
            name = f"{prefix}.{key}" if prefix else key
            keys |= {name} | _flat_keys(item, name)
    elif isinstance(value, list):
        for item in value:
            keys |= _flat_keys(item, f"{prefix}[]")
    return keys


def _contract_fields() -> set[str]:
    page = (ROOT / "docs" / "job.md").read_text()
    section = page.split("## The summary contract", 1)[1].split("\n## ", 1)[0]
    return set(re.findall(r"^\| `([^`]+)` \|", section, re.M))


def test_the_summary_contract_lists_exactly_the_fields_a_job_writes(tmp_path):
    """A real small job, with every optional part of the summary present: a plant file with
    a current limit, heating and screw friction, a change of object, and a fault whose
    cycles fail and are recovered. Its written JSON's fields are the page's table's."""
    from pso_mujoco.evaluate.faults import Fault
    from pso_mujoco.job import JobConfig, run_job
    from pso_mujoco.model.plantfile import load_plant
    from pso_mujoco.outputs import write_outputs

    text = (ROOT / "examples" / "realism" / "heating.toml").read_text()
    text = text.replace("[drive]\n", '[drive]\ncurrent_limit = "20 A"\n', 1)
    screw = (ROOT / "examples" / "realism" / "screw_friction.toml").read_text()
    text += "\n" + screw[screw.index("[screw]"):].split("\n[", 1)[0] + "\n"
    (tmp_path / "plant.toml").write_text(text)
    config = JobConfig(object="nominal", change_to="soft", change_at=2, iterations=2,
                       particles=2, plant=load_plant(tmp_path / "plant.toml"),
                       faults=(Fault.parse("remove:object:cycle=1"),))
    with pytest.warns(RuntimeWarning, match="motor heating"):
        result = run_job(config)
    write_outputs(result, out_dir=str(tmp_path), video=False)
    written = json.loads(next(tmp_path.glob("*.json")).read_text())
    assert written["faults"] and written["recoveries"] and written["plant"]["screw"]
    documented, actual = _contract_fields(), _flat_keys(written)
    assert documented == actual, (f"on the page, not written: {sorted(documented - actual)}; "
                                  f"written, not on the page: {sorted(actual - documented)}")
