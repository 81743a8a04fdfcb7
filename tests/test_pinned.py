"""Pinned summaries: a refactor changes no behaviour; a MuJoCo release shows as a check.

``tests/data/pinned/mujoco-<version>.json`` holds, for each MuJoCo version the project
supports, the summaries :func:`pinned` and :func:`reproduction_pins` gave under it: every
number of the job's summary (online, native motor with realistic sensors, batch, a mid-run
change, the sponge, the fixed and pure-impedance baselines with a fault), every
iteration's costs, and the reproduction's learning and adaptation records on both plants.
Wall-clock fields, versions and the settle time are left out (the settle time's two
definitions were made one on purpose: docs/bring-your-own.md, "Settle time").

* Under a pinned MuJoCo version the run must give its pins **bit for bit**.
* Under another version (a newer release, before anyone has pinned it) each scenario is
  compared with the nearest pinned version within that scenario's **cross-version spread**:
  the largest relative difference of any number between the pinned versions, measured
  from the files themselves (the sponge's flexcomp contacts make its spread percent; the
  spring objects' is about 1e-13). Counts and labels must match exactly. A release that
  moves a scenario further fails here, naming the scenario, the number and both versions.

Regenerate only on purpose: ``python tests/test_pinned.py`` writes the pins of the
installed MuJoCo version (for a change meant to change behaviour, under every supported
version: ``requirements/locked.txt`` and ``requirements/oldest.txt``); diff them and say so
in the commit.
"""

from __future__ import annotations

import glob
import json
import math
import os
import sys

import numpy as np
import pytest

from pso_mujoco.control.sensors import SensorModel
from pso_mujoco.evaluate.faults import Fault
from pso_mujoco.job import JobConfig, run_job
from pso_mujoco.outputs import summary
from pso_mujoco.provenance import versions
from pso_mujoco.studies import reproduction as rp

FOLDER = os.path.join(os.path.dirname(__file__), "data", "pinned")

CONFIGS = {
    "online_soft": dict(object="soft", iterations=3, particles=4, seed=3),
    "online_nominal_native_realistic": dict(object="nominal", iterations=2, particles=3, seed=5,
                                            motor="native", sensors="realistic"),
    "batch_nominal": dict(object="nominal", iterations=3, particles=4, seed=1, mode="batch",
                          threads=2),
    "change_nominal_to_soft": dict(object="nominal", iterations=4, particles=3, seed=2,
                                   change_to="soft", change_at=3),
    "sponge": dict(object="sponge", iterations=2, particles=2, seed=0),
    "fixed_hard": dict(object="hard", iterations=1, particles=2, seed=0, controller="fixed"),
    "impedance_nominal_fault": dict(object="nominal", iterations=2, particles=3, seed=4,
                                    controller="impedance",
                                    faults=("spike:load_cell:at=2.0,size=30,duration=0.001",)),
}


def pinned(options: dict) -> dict:
    """The job's summary for ``options`` (plain data), less wall time and settle time."""
    options = dict(options)
    if options.get("sensors") == "realistic":
        options["sensors"] = SensorModel.realistic()
    if "faults" in options:
        options["faults"] = tuple(Fault.parse(spec) for spec in options["faults"])
    result = run_job(JobConfig(final_hold=0.5, **options))
    data = summary(result, video=None, figure="")
    # "tuner" and "contact" are labels the config fixes (tests/test_grip.py and
    # tests/test_contact_band.py check them), added after the pins were first taken: every
    # number of the summary stays pinned.
    for key in ("wall_time_s", "realtime_factor", "video", "figure", "versions", "tuner",
                "contact"):
        data.pop(key, None)
    data["final"].pop("settle_time_s")
    data["reports"] = [[r.best_cost, r.bangbang_fraction, r.peak_force, r.trips, r.failures,
                        r.forgot, r.reevaluated_cost, [float(c) for c in r.costs]]
                       for r in result.reports]
    data["final_trace_force_sum"] = float(np.sum(result.final.force))
    return json.loads(json.dumps(data))


def _strip(value):
    if isinstance(value, dict):
        return {k: _strip(v) for k, v in value.items() if k not in ("wall", "settle")}
    if isinstance(value, list):
        return [_strip(v) for v in value]
    return value


def reproduction_pins() -> dict:
    settings = rp.Settings(seeds=1, iterations=2, particles=3, adapt_iterations=1, processes=1)
    out = {}
    for plant, variant in (("paper", "main"), ("mujoco", "main"), ("paper", "no_bang_bang")):
        result = rp.run_task(rp.Task(plant=plant, variant=variant, seed=0), settings)
        out[f"{plant}_{variant}"] = _strip(json.loads(json.dumps(result, default=float)))
    return out


def pin_path(version: str) -> str:
    return os.path.join(FOLDER, f"mujoco-{version}.json")


def load_pins() -> dict[str, dict]:
    """``{mujoco version: file contents}`` of every pinned version."""
    pins = {}
    for path in sorted(glob.glob(os.path.join(FOLDER, "mujoco-*.json"))):
        with open(path) as handle:
            data = json.load(handle)
        pins[data["versions"]["mujoco"]] = data
    return pins


def _numbers(a, b, path=""):
    """Yield ``(path, a, b)`` for every pair of numbers at the same place in ``a`` and ``b``;
    raise ``ValueError`` naming the place where their structure, a count or a label differs."""
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            raise ValueError(f"{path or 'top'}: keys {sorted(a.keys() ^ b.keys())} differ")
        for key in a:
            yield from _numbers(a[key], b[key], f"{path}.{key}" if path else key)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            raise ValueError(f"{path}: {len(a)} entries against {len(b)}")
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            yield from _numbers(x, y, f"{path}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        yield path, a, b
    elif a != b:  # ints (counts, iterations), strings, booleans, None
        raise ValueError(f"{path}: {a!r} against {b!r}")


def _relative(x, y) -> float:
    if x is None or y is None or not (math.isfinite(x) and math.isfinite(y)):
        return 0.0 if x == y or (x != x and y != y) else math.inf
    scale = max(abs(x), abs(y))
    return abs(x - y) / scale if scale else 0.0


def relative_difference(a, b) -> tuple[float, str]:
    """The largest relative difference between two summaries' numbers, and where."""
    worst, where = 0.0, ""
    for path, x, y in _numbers(a, b):
        diff = _relative(x, y)
        if diff > worst:
            worst, where = diff, path
    return worst, where


def spread(pins: dict[str, dict], name: str) -> tuple[dict[str, float], float]:
    """Scenario ``name``'s cross-version spread: for each number, the most it moved between
    two pinned versions (absolute), and the scenario's typical move, the median relative
    change of the numbers that moved at all (0 where none did)."""
    found = [data["summaries"][name] for data in pins.values()]
    moved, relative = {}, []
    for i, a in enumerate(found):
        for b in found[i + 1:]:
            for path, x, y in _numbers(a, b):
                if x != y:
                    moved[path] = max(moved.get(path, 0.0), abs(x - y))
                    relative.append(_relative(x, y))
    return moved, float(sorted(relative)[len(relative) // 2]) if relative else 0.0


def beyond_spread(got, near, moved: dict[str, float], typical: float) -> list[str]:
    """The numbers of ``got`` that differ from ``near`` by more than the spread allows:
    each may move as far as it moved between the pinned versions, or as far as the
    scenario's typical relative move, whichever is larger."""
    out = []
    for path, x, y in _numbers(got, near):
        if x == y:
            continue
        if x is None or y is None or not (math.isfinite(x) and math.isfinite(y)):
            out.append(f"{path}: {x} against {y}")
            continue
        allowed = max(moved.get(path, 0.0), typical * max(abs(x), abs(y)))
        if abs(x - y) > allowed:
            out.append(f"{path}: {x!r} against {y!r} (moved {abs(x - y):.3g}, "
                       f"allowed {allowed:.3g})")
    return out


def _key(version: str) -> tuple:
    return tuple(int(part) if part.isdigit() else 0 for part in version.split("."))


def check(name: str, got) -> None:
    """Assert ``got`` against the pins of scenario ``name`` as the module docstring says."""
    pins = load_pins()
    here = versions()
    if here["mujoco"] in pins:
        data = pins[here["mujoco"]]
        pinned_under = data["versions"]
        if got != data["summaries"][name]:
            worst, where = relative_difference(got, data["summaries"][name])
            pytest.fail(f"{name} differs from its pins under MuJoCo {here['mujoco']} "
                        f"(largest relative difference {worst:.3g} at {where}); pinned with "
                        f"{pinned_under}, running {here}")
        return
    nearest = min(pins, key=lambda v: tuple(abs(x - y) for x, y in
                                            zip(_key(v), _key(here["mujoco"]), strict=False)))
    moved, typical = spread(pins, name)
    try:
        beyond = beyond_spread(got, pins[nearest]["summaries"][name], moved, typical)
    except ValueError as error:
        pytest.fail(f"MuJoCo {here['mujoco']} is not pinned (pinned: {', '.join(pins)}); "
                    f"{name} differs from MuJoCo {nearest}'s pins in kind: {error}")
    assert not beyond, (
        f"MuJoCo {here['mujoco']} is not pinned (pinned: {', '.join(pins)}): {name} moves "
        f"beyond the spread measured between the pinned versions, from MuJoCo {nearest}'s "
        f"pins: {'; '.join(beyond[:5])}. Check the release, then pin it: "
        "python tests/test_pinned.py")


@pytest.mark.parametrize("name", list(CONFIGS))
def test_job_summary_is_pinned(name):
    check(name, pinned(CONFIGS[name]))


def test_reproduction_records_are_pinned():
    check("reproduction", reproduction_pins())


def test_the_pins_cover_every_scenario_under_every_version():
    pins = load_pins()
    assert len(pins) >= 2, "pins of at least two MuJoCo versions give the spread"
    for version, data in pins.items():
        assert set(data["summaries"]) == set(CONFIGS) | {"reproduction"}, version
        assert data["versions"]["mujoco"] == version


def test_the_cross_version_comparison_can_fail():
    pins = load_pins()
    name = "online_soft"
    near = next(iter(pins.values()))["summaries"][name]
    moved, typical = spread(pins, name)
    assert 0 < typical < 1e-9, "the spring objects move only in their last bits"
    assert beyond_spread(near, near, moved, typical) == []
    shifted = json.loads(json.dumps(near))
    shifted["final"]["ise"] *= 1 + 1e-6
    assert [line.split(":")[0] for line in beyond_spread(shifted, near, moved, typical)] == [
        "final.ise"]
    shifted["iterations"] += 1
    with pytest.raises(ValueError, match="iterations"):
        beyond_spread(shifted, near, moved, typical)


def test_the_sponge_moves_by_percent_between_versions():
    """docs/testing.md, "Tests": the sponge's flexcomp contacts amplify last-bit differences."""
    moved, typical = spread(load_pins(), "sponge")
    assert typical > 1e-4
    # the first iteration's best ISE, as the page quotes it (the final ISE moved 8e-4 in the
    # pins of issue 23's interface, 2.4e-2 before: which number lands far is luck)
    assert moved["best_ise_per_iteration[0]"] > 1e-2


def _strip_versions(value):
    if isinstance(value, dict):
        return {k: _strip_versions(v) for k, v in value.items() if k != "versions"}
    return value


def against(ref: str, names: list[str]) -> int:
    """A refactor against the code before it, in one run: the scenarios ``names`` computed
    by this tree and by git revision ``ref`` (a temporary worktree, in a subprocess, its own
    C built from its own sources), compared bit for bit. 0 when every one is the same."""
    import subprocess
    import tempfile

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with tempfile.TemporaryDirectory(prefix="pinned-against-") as tmp:
        tree = os.path.join(tmp, "tree")
        subprocess.run(["git", "-C", root, "worktree", "add", "--detach", "-q", tree, ref],
                       check=True)
        try:  # the wheel's layout: pso_mujoco.models is models/
            os.symlink(os.path.join(tree, "models"), os.path.join(tree, "pso_mujoco", "models"))
            code = ("import json, sys; sys.path[:0] = ['.', 'tests']; import test_pinned as t; "
                    f"c = json.loads({json.dumps({n: CONFIGS.get(n) for n in names})!r}); "
                    "print(json.dumps({n: t.reproduction_pins() if o is None else t.pinned(o) "
                    "for n, o in c.items()}))")
            done = subprocess.run([sys.executable, "-c", code], cwd=tree, check=True,
                                  env=dict(os.environ, PYTHONPATH=tree),
                                  capture_output=True, text=True)
            before = json.loads(done.stdout.strip().splitlines()[-1])
        finally:
            subprocess.run(["git", "-C", root, "worktree", "remove", "--force", tree],
                           check=False)
    status = 0
    for name in names:
        now = _strip_versions(reproduction_pins() if name == "reproduction"
                              else pinned(CONFIGS[name]))
        old = _strip_versions(before[name])
        if now == old:
            print(f"{name}: identical to {ref}")
        else:
            status = 1
            try:
                worst, where = relative_difference(now, old)
                print(f"{name}: DIFFERS from {ref}: {worst:.3g} (relative) at {where}")
            except ValueError as error:
                print(f"{name}: DIFFERS from {ref}: {error}")
    return status


if __name__ == "__main__" and len(sys.argv) > 2 and sys.argv[1] == "--against":
    # python tests/test_pinned.py --against REF [SCENARIO ...]
    raise SystemExit(against(sys.argv[2], sys.argv[3:] or [*CONFIGS, "reproduction"]))

if __name__ == "__main__":  # pin the installed MuJoCo version (on purpose only)
    pins = {name: pinned(options) for name, options in CONFIGS.items()}
    pins["reproduction"] = reproduction_pins()
    here = versions()
    os.makedirs(FOLDER, exist_ok=True)
    with open(pin_path(here["mujoco"]), "w") as handle:
        json.dump({"versions": here, "command": "python tests/test_pinned.py",
                   "summaries": pins}, handle, indent=1)
        handle.write("\n")
    print(f"pinned MuJoCo {here['mujoco']} to {pin_path(here['mujoco'])}")
