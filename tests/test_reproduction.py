"""The reproduction (pso_mujoco.studies.reproduction and its script) runs end to end at tiny
settings and fills every claim row."""

from __future__ import annotations

import copy
import importlib.util
import json
import math
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from pso_mujoco.control.cycle import GripCycle
from pso_mujoco.evaluate.metrics import SETTLE_TOLERANCE, last_gain_iteration, settle_time
from pso_mujoco.studies import reproduction

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "reproduce_paper.py"


@pytest.fixture(scope="module")
def script():
    spec = importlib.util.spec_from_file_location("reproduce_paper", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses resolve annotations through sys.modules
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop(spec.name, None)


@pytest.fixture(scope="module")
def report(script, tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduction")
    return script.main(["--quick", "--out", str(out), "--processes", "1",
                        "--results", str(out / "results.json")])


def _claim_rows(text: str) -> list[list[str]]:
    """The cells of the claim table (the first table of the report)."""
    lines = text.splitlines()
    start = lines.index("| claim | paper | ours on the paper's plant | ours on the MuJoCo plant |")
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
        rows.append(cells)
    return rows


def test_every_claim_row_gets_a_number_on_both_plants(report):
    rows = _claim_rows(report.read_text())
    expected = {"Fig. 4", "Fig. 5", "Fig. 6", "Fig. 5/6", "Extra", "Learning safety",
                "Search space"}
    assert {row[0].split(":")[0] for row in rows} == expected
    assert len(rows) == len(reproduction.PAPER_SAYS)
    number = re.compile(r"\d")
    for claim, paper, ours_paper, ours_mujoco in rows:
        assert paper, claim
        for cell in (ours_paper, ours_mujoco):
            assert number.search(cell), (claim, cell)
            assert "n/a" not in cell, (claim, cell)
    # And they are the right numbers, with the verdicts their rules give.
    saved = json.loads((report.parent / "results.json").read_text())
    _check_claim_table(rows, saved["results"])


def test_the_report_has_its_figures_and_the_commands(report):
    text = report.read_text()
    for name in ("reproduction_learning.png", "reproduction_traces.png"):
        assert f"({name})" in text
        figure = report.parent / name
        assert figure.stat().st_size > 10_000, f"{name} looks empty"
    assert "scripts/reproduce_paper.py --quick" in text
    assert "(--quick)" in text, "a smoke run says it is one"


def test_last_gain_iteration_is_the_last_gain_above_the_tolerance():
    assert last_gain_iteration([1.0, 0.5, 0.499, 0.3, 0.2999]) == 4
    assert last_gain_iteration([1.0, 1.0, 1.0]) == 1
    assert last_gain_iteration([math.inf, 2.0, 1.0]) == 3


def _ticks(force: np.ndarray, *, before: int, command: float, h: float):
    """(t, force, command) per tick: ``before`` ticks of zero command, then the step."""
    n = len(force)
    return np.arange(n) * h, force, np.r_[np.zeros(before), np.full(n - before, command)]


def test_settle_time_counts_from_the_close_command_to_the_last_excursion():
    cycle = GripCycle()
    h, command = 1e-3, cycle.force_command
    tol = SETTLE_TOLERANCE * command
    # 5 ticks before the close command, 10 ticks far off (closing), then just outside the
    # tolerance for 200 ticks, then just inside it to the end.
    force = np.r_[np.zeros(5), np.zeros(10), np.full(200, command - 1.5 * tol),
                  np.full(2000, command + 0.9 * tol)]
    assert settle_time(*_ticks(force, before=5, command=command, h=h)) == pytest.approx(210 * h)
    never = np.r_[np.zeros(5), np.zeros(10), np.full(2000, command - 1.0)]
    assert settle_time(*_ticks(never, before=5, command=command, h=h)) == math.inf
    late = np.r_[np.zeros(5), np.full(2000, command), [command - 1.0]]
    assert settle_time(*_ticks(late, before=5, command=command, h=h)) == math.inf
    at_once = np.r_[np.zeros(5), np.full(100, command)]
    assert settle_time(*_ticks(at_once, before=5, command=command, h=h)) == 0.0
    no_step = np.full(100, command)
    assert math.isnan(settle_time(np.arange(100) * h, no_step, np.zeros(100)))


def test_statistics_keep_infinite_samples():
    s = reproduction.stats([1.0, 2.0, math.inf, math.inf])
    assert s["median"] == math.inf and s["q1"] == pytest.approx(1.75) and s["min"] == 1.0
    assert reproduction.fmt([1.0, 2.0, 3.0]) == "2 (IQR 1.5–2.5, range 1–3)"


def test_flags_are_validated(script):
    with pytest.raises(SystemExit):
        script.parse(["--seeds", "0"])
    with pytest.raises(SystemExit):
        script.parse(["--backend", "slurm"])
    settings, _ = script.parse(["--quick", "--seeds", "3"])
    assert (settings.seeds, settings.particles, settings.quick) == (3, 3, True)
    assert script.parse([])[0].seeds == 10


def test_a_quick_run_writes_nothing_without_out(report, tmp_path, monkeypatch, capsys):
    """--quick without --out prints its claim table and writes nothing, not even into the
    default folder: here a copy of the script, whose default docs/ is under tmp_path, so
    the real docs/ is never at risk."""
    copy_dir = tmp_path / "scripts"
    copy_dir.mkdir()
    (copy_dir / SCRIPT.name).write_text(SCRIPT.read_text())
    spec = importlib.util.spec_from_file_location("reproduce_paper_copy",
                                                  copy_dir / SCRIPT.name)
    module = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, module)
    spec.loader.exec_module(module)
    saved = json.loads((report.parent / "results.json").read_text())["results"]
    calls = []

    class Result:  # what the runner returns, without simulating
        wall, files = 1.0, {}

    def simulate(settings, args, command):  # the quick run's results, without simulating
        calls.append(settings)
        return Result(), copy.deepcopy(saved), []

    monkeypatch.setattr(module, "simulate", simulate)
    before = sorted(p.name for p in tmp_path.rglob("*"))
    assert module.main(["--quick", "--processes", "1"]) is None
    assert calls and calls[0].quick and calls[0].out is None
    assert sorted(p.name for p in tmp_path.rglob("*")) == before, "nothing written"
    assert not (tmp_path / "docs").exists()
    printed = capsys.readouterr().out
    assert "| claim | paper | ours on the paper's plant | ours on the MuJoCo plant |" in printed
    assert "nothing written" in printed
    # Without --quick the default folder is still docs/reports/ (of the copy here).
    settings, _ = module.parse([])
    assert settings.out == tmp_path / "docs" / "reports"


def test_the_report_can_be_rebuilt_from_saved_results(script, report, tmp_path):
    again = script.main(["--report-only", str(report.parent / "results.json"),
                         "--out", str(tmp_path)])
    assert again.read_text() == report.read_text()


# --- the claim table's numbers, recomputed from the results it was built from -------------
def _seed_median(values) -> float:
    """The median over seeds, computed here: no-sample (None, nan) dropped, ∞ kept."""
    kept = [float(v) for v in values if v is not None and not math.isnan(v)]
    return float(np.median(kept)) if kept else math.nan


def _shown(x: float, digits: int = 3) -> str:
    """A number as the report writes it: ``digits`` significant figures, ∞ for infinity."""
    return "∞" if math.isinf(x) else f"{x:.{digits}g}"


def _check_claim_table(rows: list[list[str]], results: list[dict]) -> None:
    """Each cell's medians are those of ``results``, and each verdict follows its rule as
    the report states it: Fig. 4 agrees if the median "found at" is 10 or later; Fig. 5 is
    slow if the non-adaptive settle time is more than 1.5× the adaptive one; Fig. 5/6
    agrees if the ISE ratio is at most 2/3; safety if the median is lower with the
    bang-bang than without."""

    def row(needle: str) -> list[str]:
        (found,) = [r for r in rows if r[0].startswith(needle)]
        return found

    for column, plant in ((2, "paper"), (3, "mujoco")):
        def runs(variant: str, plant=plant) -> list[dict]:
            return [r for r in results
                    if r["task"]["plant"] == plant and r["task"]["variant"] == variant]

        main, without = runs("main"), runs("no_bang_bang")
        assert main and without, plant
        soft = [r["changes"]["soft"] for r in main]

        cell = row("Fig. 4: iteration")[column]
        found = _seed_median([r["learning"]["found"] for r in main])
        assert cell.startswith(f"{_shown(found, 2)} ("), (plant, cell, found)
        assert cell.endswith("; **agrees**" if found >= 10 else "; **differs**"), (plant, cell)

        cell = row("Fig. 4: best hold ISE")[column]
        best = _seed_median([r["learning"]["best_ise"] for r in main])
        first = _seed_median([r["learning"]["curve"][0] for r in main])
        assert cell.startswith(f"{_shown(best)} ("), (plant, cell, best)
        assert cell.endswith(f" [{_shown(first)}]"), (plant, cell, first)

        cell = row("Fig. 5:")[column]
        frozen_ise = _seed_median([c["frozen"]["ise"] for c in soft])
        frozen = _seed_median([c["frozen"]["settle"] for c in soft])
        adaptive = _seed_median([c["adaptive"]["settle"] for c in soft])
        assert cell.startswith(f"ISE {_shown(frozen_ise)} ("), (plant, cell, frozen_ise)
        assert f"; settle {_shown(frozen)} s (" in cell, (plant, cell, frozen)
        slow = frozen > 1.5 * adaptive
        assert cell.endswith("; **slow: agrees**" if slow else "; **not slow: differs**"), (
            plant, cell, frozen, adaptive)

        cell = row("Fig. 6:")[column]
        adaptive_ise = _seed_median([c["adaptive"]["ise"] for c in soft])
        assert cell.startswith(f"ISE {_shown(adaptive_ise)} ("), (plant, cell, adaptive_ise)
        assert f"; settle {_shown(adaptive)} s (" in cell, (plant, cell, adaptive)

        cell = row("Fig. 5/6:")[column]
        ratio = _seed_median([c["ratio"] for c in soft])
        assert cell.startswith(f"{_shown(ratio, 2)} ("), (plant, cell, ratio)
        assert cell.endswith("; **agrees**" if ratio <= 2 / 3 else "; **differs**"), (
            plant, cell, ratio)

        for needle, field in (("Learning safety: peak", "peak"),
                              ("Learning safety: max", "max_error")):
            cell = row(needle)[column]
            on = _seed_median([r["learning"][field] for r in main])
            off = _seed_median([r["learning"][field] for r in without])
            trips = (sum(r["learning"]["trips"] for r in main),
                     sum(r["learning"]["trips"] for r in without))
            assert cell.startswith(f"with bang-bang {_shown(on)} N ("), (plant, cell, on)
            assert f", without {_shown(off)} N (" in cell, (plant, cell, off)
            assert f"; force-limit trips {trips[0]} vs {trips[1]}; " in cell, (plant, cell)
            assert cell.endswith("; **bang-bang safer: agrees**" if on < off
                                 else "; **differs**"), (plant, cell, on, off)


#: Five seeds per task, with numbers chosen so that every median differs from the mean and
#: each verdict sits on its rule's edge on the paper's plant (≥ 10 and ≤ 2/3 agree; 1.5× and
#: equal medians do not) and just past it on the MuJoCo plant. One frozen ISE median is ∞.
SPREAD = {
    "paper": {"found": [3, 12, 10, 11, 2], "ratio": [0.1, 2 / 3, 0.9, 0.5, 5.0],
              "frozen_settle": [0.75, 9.0, 0.1, 0.75, 0.8],
              "adaptive_settle": [0.5, 0.5, 0.1, 7.0, 0.6],
              "frozen_ise": [math.inf, 0.2, 0.3, math.inf, math.inf],
              "on": [10.0, 50.0, 30.0, 20.0, 40.0], "off": [30.0, 1.0, 2.0, 100.0, 200.0]},
    "mujoco": {"found": [9, 12, 9, 1, 30], "ratio": [0.7, 0.1, 0.7, 0.2, 0.8],
               "frozen_settle": [0.76, 0.1, 0.76, 1.0, 0.2],
               "adaptive_settle": [0.5, 3.0, 0.5, 0.1, 0.2],
               "frozen_ise": [0.3, 0.1, 0.5, 0.2, 0.4],
               "on": [29.0, 100.0, 29.0, 1.0, 200.0], "off": [30.0, 30.0, 1.0, 2.0, 30.0]},
}
#: The verdicts SPREAD was built to give: Fig. 4, Fig. 5, Fig. 5/6, the two safety rows.
SPREAD_VERDICTS = {
    "paper": ("agrees", "not slow: differs", "agrees", "differs", "differs"),
    "mujoco": ("differs", "slow: agrees", "differs", "bang-bang safer: agrees",
               "bang-bang safer: agrees"),
}


def _spread(saved: dict) -> dict:
    """The quick run's results as five seeds, with SPREAD's numbers in them."""
    results = []
    for seed in range(5):
        for result in saved["results"]:
            result = copy.deepcopy(result)
            result["task"]["seed"] = seed
            values = SPREAD[result["task"]["plant"]]
            learning = result["learning"]
            if result["task"]["variant"] == "main":
                learning["found"] = values["found"][seed]
                learning["peak"] = learning["max_error"] = values["on"][seed]
                soft = result["changes"]["soft"]
                soft["ratio"] = values["ratio"][seed]
                soft["frozen"]["settle"] = values["frozen_settle"][seed]
                soft["adaptive"]["settle"] = values["adaptive_settle"][seed]
                soft["frozen"]["ise"] = values["frozen_ise"][seed]
            elif result["task"]["variant"] == "no_bang_bang":
                learning["peak"] = learning["max_error"] = values["off"][seed]
            results.append(result)
    return {**saved, "settings": {**saved["settings"], "seeds": 5}, "results": results}


def test_claim_table_over_several_seeds_shows_medians_and_rule_verdicts(script, report,
                                                                         tmp_path):
    saved = json.loads((report.parent / "results.json").read_text())
    spread = _spread(saved)
    path = tmp_path / "spread.json"
    path.write_text(json.dumps(spread))
    rows = _claim_rows(script.main(["--report-only", str(path), "--out", str(tmp_path)])
                       .read_text())
    _check_claim_table(rows, json.loads(path.read_text())["results"])
    needles = ("Fig. 4: iteration", "Fig. 5:", "Fig. 5/6:", "Learning safety: peak",
               "Learning safety: max")
    for column, plant in ((2, "paper"), (3, "mujoco")):
        cells = [next(r for r in rows if r[0].startswith(n))[column] for n in needles]
        assert [c.rsplit("**", 2)[1] for c in cells] == list(SPREAD_VERDICTS[plant]), cells
