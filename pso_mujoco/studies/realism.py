"""What each hardware-realism feature does to the paper's controller: a study on the runner.

Every *variant* is a plant file (:mod:`pso_mujoco.model.plantfile`; the ones of
``docs/reports/realism.md`` are in ``examples/realism/``) or the paper's plant, gripping one or
more objects. Each run is the study runner's own (:class:`~pso_mujoco.studies.grid.RunConfig`
with the plant file's text, run by :func:`~pso_mujoco.studies.run.execute`): the hybrid
controller tuned online by PSO on that plant and object, then one recorded cycle with the
best: the tuned ISE, the settle time, the learning's peak force and trips, and the
winding's temperature where the plant heats. Each key hashes the plant file's text, so an
edited file is new runs.

:class:`RealismStudy` is a :class:`~pso_mujoco.studies.engine.Definition`: local or Ray,
resumable, like every study; its page is ``docs/reports/realism.md``
(``python scripts/realism.py``), each variant against the paper's plant on the same
object and seeds (paired).

Pure: imports no mujoco until a run runs.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pso_mujoco.model.params import DEFAULT_DRIVE, INSULATION_CLASS_F, TABLE_I
from pso_mujoco.provenance import versions_line
from pso_mujoco.studies.engine import StudyError, load_sessions
from pso_mujoco.studies.grid import RunConfig
from pso_mujoco.studies.run import execute
from pso_mujoco.studies.scenarios import SCENARIOS
from pso_mujoco.studies.tables import fmt, num, summary

__all__ = ["METRICS", "VARIANTS", "RealismStudy", "Variant", "markdown", "write_page"]

#: The runner's metrics the page reads (pso_mujoco.studies.tables.METRICS has their units).
METRICS = ("final_ise", "final_settle_s", "learning_peak_N", "trips", "winding_C")


@dataclass(frozen=True)
class Variant:
    """A plant (a plant file, or "" for the paper's) and the objects it grips."""

    name: str
    plant: str  # a plant file's path ("" : the paper's plant, PlantSpec())
    objects: tuple[str, ...]
    description: str
    baseline: tuple[str, ...] = ()  # per object, the paper-plant object it is paired with
    # (default: the same object; the viscoelastic gel is paired with nominal)

    def __post_init__(self) -> None:
        object.__setattr__(self, "objects", tuple(self.objects))
        object.__setattr__(self, "baseline", tuple(self.baseline) or self.objects)
        if len(self.baseline) != len(self.objects):
            raise StudyError(f"variant {self.name!r}: {len(self.objects)} objects but "
                             f"{len(self.baseline)} baseline objects")

    def text(self, root: str = "") -> str:
        """The plant file's text ("" for the paper's plant): what a run's key hashes.
        ``root``: the folder a relative ``plant`` is read from (default: the current one)."""
        if not self.plant:
            return ""
        try:
            return (Path(root) / self.plant).read_text()
        except OSError as error:
            raise StudyError(f"variant {self.name!r}: cannot read the plant file "
                             f"{self.plant!r}: {error.strerror or error}") from None


#: The variants of docs/reports/realism.md: each a plant file of examples/realism/ (relative to the
#: repository) with the one feature on, or the paper's plant on another object.
VARIANTS = (
    Variant(name="current limit", plant="examples/realism/current_limit.toml",
            objects=("soft", "nominal"),
            description="a 5 A driver current limit: the jaw's top speed 19.9 mm/s (of 46.6), "
                        "the stall force 62.8 N (of 151)"),
    Variant(name="heating", plant="examples/realism/heating.toml", objects=("soft", "nominal"),
            description="motor heating, one thermal node (6.6 K/W, 22 J/K, copper's "
                        "0.393 %/K): the winding's resistance rises with its temperature"),
    Variant(name="screw friction", plant="examples/realism/screw_friction.toml",
            objects=("soft", "nominal"),
            description="a sliding nut on the paper's steep screw (μ 0.15, 30° flanks, 12 mm: "
                        "η_f 72 %, η_b 74 %, back-drivable) with a 2 N breakaway"),
    Variant(name="self-locking screw", plant="examples/realism/self_locking.toml",
            objects=("soft", "nominal"),
            description="a Tr12x3 screw (3 mm lead, μ 0.15: η_f 36 %, η_b −70 %): it holds "
                        "with the drive cut, but Table I's motor drives the jaw through it at "
                        "2.8 mm/s (of 46.6)"),
    Variant(name="backlash", plant="examples/realism/backlash.toml",
            objects=("soft", "nominal"),
            description="0.2 mm of backlash between nut and carriage"),
    Variant(name="viscoelastic", plant="", objects=("gel",), baseline=("nominal",),
            description="the gel (standard linear solid: 1000 N/m at first touch, like "
                        "nominal, relaxing to 500 N/m with τ 0.5 s) on the paper's plant, "
                        "paired with nominal"),
)


@dataclass(frozen=True)
class RealismStudy:
    """The variants, each on its objects, over ``seeds`` (a runner Definition); the
    paper's plant on every baseline object is added and every variant is paired with it."""

    variants: tuple[Variant, ...] = VARIANTS
    seeds: tuple[int, ...] = tuple(range(5))
    iterations: int = 6  # PSO iterations online
    particles: int = 12  # candidates per iteration
    name: str = "realism"
    description: str = ("Each hardware-realism feature against the paper's plant, the "
                        "hybrid controller tuned online by PSO (docs/reports/realism.md).")
    docs: str | None = "docs/reports/realism.md"
    root: str = ""  # where relative plant paths are read from (not part of any key)

    def __post_init__(self) -> None:
        object.__setattr__(self, "variants", tuple(self.variants))
        object.__setattr__(self, "seeds", tuple(self.seeds))

    @property
    def paper(self) -> Variant:
        """The paper's plant on every object a variant is paired with."""
        objects = tuple(dict.fromkeys(o for v in self.variants for o in v.baseline))
        return Variant(name="paper", plant="", objects=objects,
                       description="the paper's plant (Table I, ideal 50 mm screw, 24 V)")

    def runs(self) -> list[RunConfig]:
        if not self.variants:
            raise StudyError(f"empty grid: study {self.name!r} has no variants")
        if not self.seeds:
            raise StudyError(f"empty grid: study {self.name!r} has no seeds")
        for name in ("iterations", "particles"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise StudyError(f"{name} must be an int >= 1, got {value!r}")
        from pso_mujoco.model.params import _unknown_name_message
        from pso_mujoco.model.plantfile import parse_plant

        runs = []
        for variant in (self.paper, *self.variants):
            text = variant.text(self.root)
            if text:
                try:  # a bad file is one line before any run starts
                    parse_plant(text, source=variant.plant)
                except ValueError as error:
                    raise StudyError(str(error)) from None
            for obj in variant.objects:
                if obj not in SCENARIOS:
                    raise StudyError(_unknown_name_message(
                        f"object of variant {variant.name!r}", obj, SCENARIOS))
                for seed in self.seeds:
                    runs.append(RunConfig(scenario=SCENARIOS[obj], tuner="pso",
                                          controller="hybrid", seed=seed,
                                          iterations=self.iterations,
                                          particles=self.particles,
                                          plant_file=variant.plant if text else "",
                                          plant_text=text))
        return runs

    @property
    def run_function(self) -> Callable[[RunConfig], dict]:
        return execute

    def write_outputs(self, result, *, command: str, docs: Path | None) -> dict[str, Path]:
        if docs is None:
            return {}
        return {"page": write_page(self, result.records, path=Path(docs), command=command,
                                   sessions=load_sessions(result.out))}


# --- the page ------------------------------------------------------------------------------
def markdown(study: RealismStudy, records: list[dict], *, command: str,
             sessions: list[dict] = ()) -> str:
    """The realism page: per variant and object, medians (IQR) over seeds, and the paired
    ratio of the tuned ISE to the paper's plant on the baseline object; ``sessions``: the
    runner's sweeps that ran them (their versions go in the header)."""
    import datetime

    failed = [r for r in records if r["status"] != "ok"]
    if failed:
        raise StudyError(f"{len(failed)} of {len(records)} realism runs failed (first: "
                         f"{failed[0]['label']}: {failed[0]['error']}); rerun the same "
                         "command to retry them")
    names = {(v.plant, o): v.name for v in (study.paper, *study.variants) for o in v.objects}
    by = {}
    for r in records:
        c = r["config"]
        variant = names[(c.get("plant_file", ""), c["scenario"]["name"])]
        by.setdefault((variant, c["scenario"]["name"]), {})[c["seed"]] = r["metrics"]
    lines = [
        "# Hardware realism: what each feature does to the paper's controller", "",
        f"Generated by `{command}`; do not edit by hand.", "",
        f"- Date: {datetime.datetime.now(datetime.UTC).isoformat(timespec='seconds')}",
        f"- Versions: {versions_line(list(sessions))}",
        f"- Each row: the hybrid controller tuned online by PSO ({study.particles} "
        f"candidates × {study.iterations} iterations, with the re-runs of the best), then "
        f"one recorded cycle with the best; median (IQR) over {len(study.seeds)} "
        f"seed{'s' if len(study.seeds) != 1 else ''}. "
        "The same seed on the paper's plant is the pair: *ISE / paper* is the median of the "
        "per-seed ratios.",
        "- Settle time: from the close command until the force stays within 2 % of the "
        "10 N command (the testbed's one definition). Peak force: the highest load-cell "
        "reading over all learning cycles.", "",
        "| variant | object | tuned ISE (N²·s) | ISE / paper | settle (s) | learning peak "
        "(N) | trips | winding (°C) |",
        "|---|---|---|---|---|---|---|---|"]
    for variant in (study.paper, *study.variants):
        for obj, base in zip(variant.objects, variant.baseline, strict=True):
            runs = by.get((variant.name, obj), {})
            paper = by.get(("paper", base), {})
            seeds = sorted(runs)
            m = [runs[s] for s in seeds]
            ratios = [runs[s]["final_ise"] / paper[s]["final_ise"] for s in seeds
                      if s in paper]
            ratio = "1 (the pair)" if variant.name == "paper" else fmt(ratios)
            shown = obj if obj == base else f"{obj} (paired with {base})"
            lines.append(
                f"| {variant.name} | {shown} | {fmt([x['final_ise'] for x in m])} | "
                f"{ratio} | {fmt([x['final_settle_s'] for x in m])} | "
                f"{fmt([x['learning_peak_N'] for x in m])} | "
                f"{sum(x['trips'] for x in m)} | {fmt([x['winding_C'] for x in m])} |")
    lines += ["", "## What each does, from the numbers", ""]
    for variant in study.variants:
        parts = []
        for obj, base in zip(variant.objects, variant.baseline, strict=True):
            runs, paper = by.get((variant.name, obj), {}), by.get(("paper", base), {})
            pairs = [s for s in sorted(runs) if s in paper]
            if not pairs:
                continue

            def median(key: str, table: dict, seeds=pairs) -> float:
                return summary([table[s][key] for s in seeds])["median"]

            ratio = summary([runs[s]["final_ise"] / paper[s]["final_ise"] for s in pairs])["median"]
            where = obj if obj == base else f"{obj} (against {base})"
            text = (f"on {where} the tuned ISE is ×{num(ratio)} the paper plant's, settle "
                    f"{num(median('final_settle_s', runs))} s against "
                    f"{num(median('final_settle_s', paper))} s, learning peak "
                    f"{num(median('learning_peak_N', runs))} N against "
                    f"{num(median('learning_peak_N', paper))} N")
            trips = sum(runs[s]["trips"] for s in pairs)
            if trips:
                text += f", {trips} force-limit trips in learning"
            winding = median("winding_C", runs)
            if not math.isnan(winding):
                text += f", the winding at {num(winding)} °C after the measured cycle"
                if winding > INSULATION_CLASS_F:
                    text += (f" (past the {INSULATION_CLASS_F:g} °C of class-F insulation: "
                             "this motor would burn out)")
            parts.append(text)
        lines.append(f"- **{variant.name}**: " + "; ".join(parts) + ".")
    free = TABLE_I.no_load_current(DEFAULT_DRIVE.supply_voltage)
    lines += ["", f"Why the motor runs hot: Table I's motor draws {free:.1f} A even running "
              f"free at {DEFAULT_DRIVE.supply_voltage:g} V (its B·R = "
              f"{TABLE_I.viscous_friction * TABLE_I.resistance:g} dominates the speed "
              f"damping B·R + Km·Kb), so i²R is about "
              f"{free ** 2 * TABLE_I.resistance:.0f} W whenever the jaw moves under "
              "bang-bang, and the paper's plant has no thermal limit.",
              "", "## The variants", ""]
    for variant in (study.paper, *study.variants):
        where = f"`{variant.plant}`" if variant.plant else "no plant file"
        lines.append(f"- **{variant.name}** ({where}): {variant.description}")
    return "\n".join(lines) + "\n"


def write_page(study: RealismStudy, records: list[dict], *, path: Path, command: str,
               sessions: list[dict] = ()) -> Path:
    """The page (:func:`markdown`) written atomically at ``path``."""
    from pso_mujoco.atomic import atomic_output

    # raises before anything is written
    text = markdown(study, records, command=command, sessions=sessions)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_output(str(path)) as tmp:
        Path(tmp).write_text(text)
    return path
