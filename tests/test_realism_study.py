"""The realism study (pso_mujoco.studies.realism, scripts/realism.py) on a tiny budget: its
runs, keys, bad input, and the page it writes."""

from __future__ import annotations

import importlib.util
import io
import math
import shutil
import sys
from pathlib import Path

import pytest

from pso_mujoco.studies import realism
from pso_mujoco.studies.engine import Definition, Run, StudyError, run_study
from pso_mujoco.studies.realism import VARIANTS, RealismStudy, Variant
from pso_mujoco.studies.tables import fmt, summary

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "scripts" / "realism.py"


def _study(tmp_path: Path) -> RealismStudy:
    plant = tmp_path / "limit.toml"
    if not plant.exists():
        shutil.copy(ROOT / "examples" / "realism" / "current_limit.toml", plant)
    return RealismStudy(variants=(Variant(name="limit", plant=str(plant), objects=("nominal",),
                                          description="5 A"),),
                        seeds=(0,), iterations=2, particles=3)


def test_every_default_variant_reads_and_is_a_definition():
    study = RealismStudy(root=str(ROOT))
    assert isinstance(study, Definition)
    runs = study.runs()
    assert all(isinstance(r, Run) for r in runs)
    assert len({r.key for r in runs}) == len(runs)
    # the paper's plant runs on every object a variant is paired with, once per seed
    paper = [r for r in runs if not r.plant_text and r.scenario.name != "gel"]
    assert {r.scenario.name for r in paper} == {o for v in VARIANTS for o in v.baseline}
    assert len(runs) == len(study.seeds) * (len({r.scenario.name for r in paper})
                                            + sum(len(v.objects) for v in VARIANTS))


def test_a_run_key_follows_the_plant_files_text(tmp_path):
    study = _study(tmp_path)
    before = {bool(r.plant_text): r.key for r in study.runs()}
    plant = tmp_path / "limit.toml"
    plant.write_text(plant.read_text().replace('current_limit = "5 A"', 'current_limit = "4 A"'))
    after = {bool(r.plant_text): r.key for r in study.runs()}
    assert before[False] == after[False]  # the paper's plant
    assert before[True] != after[True]  # the limited one


def test_bad_input_is_one_line_before_any_run(tmp_path):
    plant = tmp_path / "limit.toml"
    good = (ROOT / "examples" / "realism" / "current_limit.toml").read_text()
    plant.write_text(good.replace("current_limit =", "current_limt ="))
    with pytest.raises(StudyError, match="did you mean 'drive.current_limit'") as caught:
        _study(tmp_path).runs()
    assert "\n" not in str(caught.value)
    missing = RealismStudy(variants=(Variant(name="x", plant=str(tmp_path / "none.toml"),
                                             objects=("soft",), description=""),))
    with pytest.raises(StudyError, match="cannot read the plant file"):
        missing.runs()
    typo = RealismStudy(variants=(Variant(name="x", plant="", objects=("nomnal",),
                                          description=""),))
    with pytest.raises(StudyError, match="did you mean 'nominal'"):
        typo.runs()
    with pytest.raises(StudyError, match="2 objects but 1 baseline"):
        Variant(name="x", plant="", objects=("soft", "gel"), baseline=("soft",),
                description="")


def test_a_tiny_study_measures_each_variant_against_the_paper(tmp_path):
    study = _study(tmp_path)
    result = run_study(study, out=tmp_path / "out", workers=1, progress=False,
                       stream=io.StringIO(), docs=tmp_path / "realism.md")
    assert result.failed == 0 and result.ran == 2
    by = {"limit" if "plant_file" in r["config"] else "paper": r["metrics"]
          for r in result.records}
    assert set(by) == {"paper", "limit"}
    for metrics in by.values():
        assert set(realism.METRICS) <= set(metrics)
        assert 0 < metrics["final_ise"] < math.inf and metrics["sim_s"] > 0
        assert math.isnan(metrics["winding_C"])  # no heating in either
    assert by["limit"]["final_ise"] != by["paper"]["final_ise"]  # the limit changes the run
    page = (tmp_path / "realism.md").read_text()
    ratio = by["limit"]["final_ise"] / by["paper"]["final_ise"]
    (row,) = [line for line in page.splitlines() if line.startswith("| limit | nominal |")]
    assert f"| {ratio:.3g} |" in row  # one seed: the median alone (tables.fmt)
    assert "| paper | nominal |" in page and "1 (the pair)" in page


def test_medians_keep_a_force_that_never_settled():
    """The page's medians (pso_mujoco.studies.tables, the runner's one summary): ∞ (never
    settled) is a sample, nan (no heating) is none."""
    s = summary([1.0, math.inf, math.inf])
    assert (s["median"], s["q1"], s["q3"]) == (math.inf, math.inf, math.inf)
    s = summary([1.0, 2.0, math.inf, math.nan])
    assert s["median"] == 2.0 and s["q1"] == 1.5
    assert fmt([math.nan]) == "n/a"


@pytest.fixture(scope="module")
def script():
    spec = importlib.util.spec_from_file_location("realism_script", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop(spec.name, None)


@pytest.mark.parametrize("args, message", [
    (["--seeds", "0"], "--seeds"),
    (["--backend", "rya"], "did you mean 'ray'"),
])
def test_the_script_rejects_bad_input_in_one_line(script, capsys, args, message):
    with pytest.raises(SystemExit) as exit_:
        script.main([*args, "--quick"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
