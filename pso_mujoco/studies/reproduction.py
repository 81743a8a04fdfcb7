"""The reproduction of the paper's claims, on its own plant (eq. 4–6) and on the MuJoCo plant.

For each seed and each plant (:class:`Task`): PSO learning at nominal (Fig. 4), the
frozen nominal-tuned controller after the environment change 1000 → 200 (Fig. 5), the
adaptive tuner after the same change (Fig. 6), and 1000 → 5000 as an extra row;
learning with and without bang-bang (safety); log against linear search space; on the
paper's plant, the direct form and the MuJoCo supply too. :func:`run_task` measures one
task on any :class:`~pso_mujoco.evaluate.protocol.Evaluator` with
:mod:`pso_mujoco.studies.measure` and :mod:`pso_mujoco.evaluate.metrics`; the study runner
runs every task of :class:`Settings` (:class:`~pso_mujoco.studies.reproduction_study.
ReproductionStudy`, the one module above this one); :func:`write_report`
writes ``reproduction.md`` and its figures. ``scripts/study.py --suite reproduction`` and
``scripts/reproduce_paper.py`` are its command lines.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import math
import os
import platform
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pso_mujoco.control import ControllerConfig, Impedance
from pso_mujoco.control.cycle import GripCycle
from pso_mujoco.evaluate.factory import open_evaluator
from pso_mujoco.evaluate.metrics import FOUND_TOLERANCE, SETTLE_TOLERANCE
from pso_mujoco.evaluate.paper import (
    DEFAULT_FORM,
    paper_controller_config,
    reversal_peak_force,
)
from pso_mujoco.evaluate.protocol import Evaluator
from pso_mujoco.model.paper_plant import (
    OPEN_GAP,
    PAPER_SUPPLY_VOLTAGE,
    PaperPlantConfig,
    denominator,
    paper_equivalent_motor,
)
from pso_mujoco.model.params import DEFAULT_DRIVE, TABLE_I, object_params
from pso_mujoco.provenance import versions_line
from pso_mujoco.studies.measure import adapt, learn, measured_cycle
from pso_mujoco.tune.pso import PSOConfig
from pso_mujoco.tune.tuner import TunerConfig

__all__ = ["CHANGES", "COMPARED", "PAPER_SAYS", "Settings", "Task", "claims", "choices_table",
           "evaluator", "facts", "fmt", "median", "plot", "run_task", "select",
           "stats", "tasks_for", "write_report"]

#: The plants (of evaluate.protocol.PLANTS) the reproduction compares, in report order.
COMPARED = ("paper", "mujoco")
CHANGES = ("soft", "hard")  # 1000 → 200 (the paper's change) and 1000 → 5000 (extra)
#: Supplies tried on the paper's plant to show why it runs at PAPER_SUPPLY_VOLTAGE (V).
SWEEP_VOLTAGES = (24.0, 12.0, 6.0, 4.0, PAPER_SUPPLY_VOLTAGE, 2.0)
PAPER_SAYS = {
    "found": "12th iteration",
    "nominal": "learning curve (Fig. 4); no number",
    "frozen": "\"tracking speed is slow\" (Fig. 5)",
    "adaptive": "\"better ... in terms of fast tracking\" (Fig. 6)",
    "ratio": "< 1 (Fig. 5 vs 6); no number",
    "hard": "not in the paper",
    "peak": "bang-bang \"reduces the damage\" in learning; no number",
    "error": "as above",
    "bb_cost": "not discussed",
    "space": "[0.01, 1000] for m, b, k; space not said",
}


# --- the tasks and their budget ------------------------------------------------------------
@dataclass(frozen=True)
class Settings:
    """How much the reproduction runs, and where its report goes."""

    seeds: int = 10
    iterations: int = 12  # PSO iterations of each learning run (the paper's 12)
    particles: int = 24  # the paper's 24
    # Iterations the adaptive tuner keeps learning after a change: measured, the re-tuned
    # best is within 1 % of its 12-iteration value after 4 to 5 on the paper's plant.
    adapt_iterations: int = 8
    processes: int = 2
    out: Path | None = Path("docs/reports")  # None: write nothing (a --quick run without --out)
    quick: bool = False

    @property
    def pso(self) -> PSOConfig:
        return PSOConfig(particles=self.particles, iterations=self.iterations, log_space=True)


@dataclass(frozen=True)
class Task:
    """One run of the reproduction: a plant, a variant of its settings, a seed."""

    plant: str  # "paper" or "mujoco"
    variant: str  # "main", "direct", "no_bang_bang", "linear", "supply_24"
    seed: int


def tasks_for(settings: Settings) -> list[Task]:
    """Every task, the longest first (so the workers end together)."""
    plan = [("mujoco", "main"), ("mujoco", "no_bang_bang"), ("mujoco", "linear"),
            ("paper", "main"), ("paper", "direct"), ("paper", "no_bang_bang"),
            ("paper", "linear"), ("paper", "supply_24")]
    return [Task(plant=p, variant=v, seed=seed) for p, v in plan
            for seed in range(settings.seeds)]



# --- one plant, one evaluator --------------------------------------------------------------
@contextlib.contextmanager
def evaluator(*, plant: str, rng: np.random.Generator, bang_bang: bool = True,
              form: str | None = None, supply_voltage: float | None = None
              ) -> Iterator[Evaluator]:
    """A running ``plant`` ("paper" or "mujoco") at nominal with the hybrid controller on it.

    ``form``: the impedance's (default: the indirect one on both plants);
    ``supply_voltage``: default, each plant's own (PAPER_SUPPLY_VOLTAGE, the drive's).
    """
    if plant == "paper":
        config = paper_controller_config(bang_bang=bang_bang,
                                         supply_voltage=supply_voltage or PAPER_SUPPLY_VOLTAGE)
        with open_evaluator(kind="paper", object=object_params("nominal"), rng=rng,
                            controller=config, law=Impedance(form=form or DEFAULT_FORM)) as paper:
            yield paper
        return
    config = ControllerConfig(bang_bang=bang_bang,
                              supply_voltage=supply_voltage or DEFAULT_DRIVE.supply_voltage)
    law = Impedance(form=form) if form else Impedance()
    with open_evaluator(object="nominal", rng=rng, controller=config, law=law) as online:
        yield online  # mujoco: imported only when a run runs


# --- the tasks ------------------------------------------------------------------------------
def run_task(task: Task, settings: Settings) -> dict:
    """One (plant, variant, seed): everything the report needs from it, as plain data."""
    start = time.perf_counter()
    rng = np.random.default_rng(task.seed)
    keep = task.seed == 0  # the traces of seed 0 are plotted
    pso = settings.pso
    options: dict = {}
    if task.variant == "direct":
        options["form"] = "direct"
    elif task.variant == "no_bang_bang":
        options["bang_bang"] = False
    elif task.variant == "linear":
        pso = dataclasses.replace(pso, log_space=False)
    elif task.variant == "supply_24":
        options["supply_voltage"] = DEFAULT_DRIVE.supply_voltage
    result: dict = {"task": dataclasses.asdict(task)}
    with evaluator(plant=task.plant, rng=rng, **options) as e:
        tuner, result["learning"] = learn(e, rng=rng, config=TunerConfig(pso=pso),
                                          iterations=settings.iterations)
        if task.variant in ("main", "direct"):
            best = tuner.best
            result["nominal"] = measured_cycle(e, best, keep_trace=keep)
            snapshot = copy.deepcopy(tuner.swarm)  # each change starts from the nominal swarm
            result["changes"] = {}
            # The direct form only feeds the choices table: the paper's change is enough.
            for change in CHANGES if task.variant == "main" else CHANGES[:1]:
                tuner.swarm = copy.deepcopy(snapshot)
                result["changes"][change] = adapt(e, tuner, best, change=object_params(change),
                                                  iterations=settings.adapt_iterations,
                                                  keep_trace=keep)
    result["wall"] = time.perf_counter() - start
    return result


# --- statistics and formatting -------------------------------------------------------------
def stats(values) -> dict:
    v = np.asarray([x for x in values if x is not None and not math.isnan(x)], dtype=float)
    if v.size == 0:
        return {"n": 0}
    # ∞ (a failed cycle, a force that never settled) is a legitimate sample: stand it in by
    # a huge number so that interpolating between two of them stays ∞, not ∞ − ∞ = nan.
    big = 1e300
    q = np.percentile(np.minimum(v, big), [0, 25, 50, 75, 100])
    q = np.where(q >= big / 10, math.inf, q)
    return {"n": int(v.size), "min": q[0], "q1": q[1], "median": q[2], "q3": q[3], "max": q[4]}


def _num(x: float, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    if math.isinf(x):
        return "∞"
    return f"{x:.{digits}g}"


def fmt(values, *, digits: int = 3, unit: str = "") -> str:
    """median (IQR q1–q3, range min–max) over seeds."""
    s = stats(values)
    if s["n"] == 0:
        return "n/a"
    unit = f" {unit}" if unit else ""
    if s["n"] == 1:
        return f"{_num(s['median'], digits)}{unit} (1 seed)"
    return (f"{_num(s['median'], digits)}{unit} (IQR {_num(s['q1'], digits)}–"
            f"{_num(s['q3'], digits)}, range {_num(s['min'], digits)}–{_num(s['max'], digits)})")


def median(values) -> float:
    s = stats(values)
    return s["median"] if s["n"] else math.nan


def select(results: list[dict], plant: str, variant: str) -> list[dict]:
    found = [r for r in results if r["task"]["plant"] == plant and r["task"]["variant"] == variant]
    return sorted(found, key=lambda r: r["task"]["seed"])


# --- the report ---------------------------------------------------------------------------
def claims(results: list[dict]) -> list[dict]:
    """The claim rows: for each plant, the numbers and a verdict by a stated rule."""
    rows = []

    def per_plant(fn) -> dict[str, str]:
        return {plant: fn(plant) for plant in COMPARED}

    def main(plant):
        return select(results, plant, "main")

    def change(plant, name, key, field):
        return [r["changes"][name][key][field] for r in main(plant)]

    def verdict(ok: bool, yes: str = "agrees", no: str = "differs") -> str:
        return f"**{yes if ok else no}**"

    def found_cell(plant):
        found = [r["learning"]["found"] for r in main(plant)]
        return f"{fmt(found, digits=2)}; {verdict(median(found) >= 10)}"

    rows.append(dict(key="found", claim="Fig. 4: iteration at which the best (m, b, k) was "
                     f"found (last > {FOUND_TOLERANCE:.0%} gain)",
                     cells=per_plant(found_cell)))
    rows.append(dict(key="nominal", claim="Fig. 4: best hold ISE at nominal after learning "
                     "(N²·s); first-iteration best in brackets",
                     cells=per_plant(lambda p: (
                         f"{fmt([r['learning']['best_ise'] for r in main(p)])} "
                         f"[{_num(median([r['learning']['curve'][0] for r in main(p)]))}]"))))

    def frozen_cell(plant, name="soft"):
        settle = change(plant, name, "frozen", "settle")
        adaptive = change(plant, name, "adaptive", "settle")
        slow = median(settle) > 1.5 * median(adaptive)
        return (f"ISE {fmt(change(plant, name, 'frozen', 'ise'))}; settle "
                f"{fmt(settle, unit='s')}; at nominal it settled in "
                f"{_num(median([r['nominal']['settle'] for r in main(plant)]))} s; "
                f"{verdict(slow, 'slow: agrees', 'not slow: differs')}")

    def adaptive_cell(plant, name="soft"):
        settle = change(plant, name, "adaptive", "settle")
        return (f"ISE {fmt(change(plant, name, 'adaptive', 'ise'))}; settle "
                f"{fmt(settle, unit='s')}; memories cleared at re-tuning iteration "
                f"{_num(median([r['changes'][name]['forgot_at'] for r in main(plant)]), 2)}")

    def ratio_cell(plant, name="soft"):
        ratio = [r["changes"][name]["ratio"] for r in main(plant)]
        return f"{fmt(ratio, digits=2)}; {verdict(median(ratio) <= 2 / 3)}"

    rows.append(dict(key="frozen", claim="Fig. 5: non-adaptive (tuned at nominal, frozen) after "
                     "K 1000 → 200: hold ISE (N²·s) and settle time", cells=per_plant(frozen_cell)))
    rows.append(dict(key="adaptive", claim="Fig. 6: adaptive after 1000 → 200, re-tuned: hold "
                     "ISE (N²·s) and settle time", cells=per_plant(adaptive_cell)))
    rows.append(dict(key="ratio", claim="Fig. 5/6: ISE adaptive / non-adaptive after 1000 → 200 "
                     "(agrees if ≤ 2/3)", cells=per_plant(ratio_cell)))
    rows.append(dict(key="hard", claim="Extra: 1000 → 5000: non-adaptive ISE, adaptive ISE, "
                     "ratio (N²·s)", cells=per_plant(lambda p: (
                         f"{_num(median(change(p, 'hard', 'frozen', 'ise')))} → "
                         f"{_num(median(change(p, 'hard', 'adaptive', 'ise')))}; ratio "
                         f"{fmt([r['changes']['hard']['ratio'] for r in main(p)], digits=2)}"))))

    def safety_cell(plant, field, unit):
        on = [r["learning"][field] for r in main(plant)]
        off = [r["learning"][field] for r in select(results, plant, "no_bang_bang")]
        trips_on = sum(r["learning"]["trips"] for r in main(plant))
        trips_off = sum(r["learning"]["trips"] for r in select(results, plant, "no_bang_bang"))
        ok = median(on) < median(off)
        return (f"with bang-bang {fmt(on, unit=unit)}, without {fmt(off, unit=unit)}; "
                f"force-limit trips {trips_on} vs {trips_off}; "
                f"{verdict(ok, 'bang-bang safer: agrees', 'differs')}")

    rows.append(dict(key="peak", claim="Learning safety: peak force over all learning cycles",
                     cells=per_plant(lambda p: safety_cell(p, "peak", "N"))))
    rows.append(dict(key="error", claim="Learning safety: max \\|error\\| over all learning cycles",
                     cells=per_plant(lambda p: safety_cell(p, "max_error", "N"))))
    def best_ise(plant, variant):
        return fmt([r["learning"]["best_ise"] for r in select(results, plant, variant)])

    rows.append(dict(key="bb_cost", claim="Learning safety: what the bang-bang costs: best "
                     "ISE after the learning (N²·s)", cells=per_plant(lambda p: (
                         f"with bang-bang {best_ise(p, 'main')}; "
                         f"without {best_ise(p, 'no_bang_bang')}"))))
    rows.append(dict(key="space", claim="Search space: best ISE after the learning, log vs "
                     "linear (N²·s)", cells=per_plant(lambda p: (
                         f"log {best_ise(p, 'main')}; linear {best_ise(p, 'linear')}"))))
    for row in rows:
        row["paper"] = PAPER_SAYS[row["key"]]
    return rows


def choices_table(results: list[dict]) -> list[tuple[str, str, str]]:
    """Paper plant only: controller form and supply voltage, measured."""
    rows = []
    for variant, label in (("main", f"{DEFAULT_FORM} form (default), {PAPER_SUPPLY_VOLTAGE:g} V"),
                           ("direct", f"direct form, {PAPER_SUPPLY_VOLTAGE:g} V")):
        runs = select(results, "paper", variant)
        soft = [r["changes"]["soft"] for r in runs]
        rows.append((label, fmt([r["learning"]["best_ise"] for r in runs]),
                     f"non-adaptive {_num(median([c['frozen']['ise'] for c in soft]))} → "
                     f"adaptive {_num(median([c['adaptive']['ise'] for c in soft]))}, ratio "
                     f"{fmt([c['ratio'] for c in soft], digits=2)}"))
    runs = select(results, "paper", "supply_24")
    rows.append((f"{DEFAULT_FORM} form, {DEFAULT_DRIVE.supply_voltage:g} V (the MuJoCo supply)",
                 f"{fmt([r['learning']['best_ise'] for r in runs])}",
                 f"found at iteration {fmt([r['learning']['found'] for r in runs], digits=2)}; "
                 f"peak force in learning {fmt([r['learning']['peak'] for r in runs], unit='N')}"))
    return rows


def plot(results: list[dict], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = []
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=False)
    for ax, plant in zip(axes, COMPARED, strict=True):
        variants = [("main", "log space, bang-bang (default)"), ("linear", "linear space"),
                    ("no_bang_bang", "no bang-bang")]
        if plant == "paper":
            variants.append(("direct", "direct form"))
        for variant, label in variants:
            curves = np.array([r["learning"]["curve"] for r in select(results, plant, variant)])
            if curves.size == 0:
                continue
            curves = np.where(np.isfinite(curves), curves, np.nan)
            x = np.arange(1, curves.shape[1] + 1)
            q1, med, q3 = np.nanpercentile(curves, [25, 50, 75], axis=0)
            (line,) = ax.plot(x, med, marker="o", ms=3, label=label)
            ax.fill_between(x, q1, q3, color=line.get_color(), alpha=0.2)
        ax.set_yscale("log")
        ax.set_xlabel("PSO iteration")
        ax.set_ylabel("global-best hold ISE (N²·s)")
        ax.set_title({"paper": "paper's plant (eq. 6)", "mujoco": "MuJoCo plant"}[plant])
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Fig. 4 analogue: learning at nominal, median and IQR over seeds")
    fig.tight_layout()
    fig.savefig(out / "reproduction_learning.png", dpi=110)
    plt.close(fig)
    names.append("reproduction_learning.png")

    panels = [("paper", "soft"), ("mujoco", "soft"), ("mujoco", "hard")]
    fig, axes = plt.subplots(1, len(panels), figsize=(15, 4))
    for ax, (plant, change) in zip(axes, panels, strict=True):
        runs = [r for r in select(results, plant, "main") if "trace" in r["nominal"]]
        if not runs:
            continue
        r = runs[0]
        k_change = object_params(change).stiffness
        for label, record, style in (
                ("tuned at 1000, at 1000", r["nominal"], dict(lw=1.2)),
                (f"non-adaptive at {k_change:g} (Fig. 5)", r["changes"][change]["frozen"],
                 dict(lw=2.4, alpha=0.8)),
                (f"adaptive at {k_change:g}, re-tuned (Fig. 6)",
                 r["changes"][change]["adaptive"], dict(lw=1.2, ls="--"))):
            if "trace" in record:
                ax.plot(record["trace"]["t"], record["trace"]["force"], label=label, **style)
        command = GripCycle().force_command
        ax.axhline(command, color="k", ls="--", lw=0.8)
        ax.axhspan(command - 2.0, command + 2.0, color="0.9", zorder=0)
        ax.set_xlim(0, 1.2)
        ax.set_xlabel("time from the force command (s)")
        ax.set_ylabel("contact force (N)")
        ax.set_title(f"{ {'paper': 'paper plant', 'mujoco': 'MuJoCo plant'}[plant]}: "
                     f"1000 → {k_change:g}")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Fig. 5/6 analogue: one grip cycle each, seed 0 (grey: the ±2 N band)")
    fig.tight_layout()
    fig.savefig(out / "reproduction_traces.png", dpi=110)
    plt.close(fig)
    names.append("reproduction_traces.png")
    return names


TEMPLATE = """# Reproduction of the paper's claims

Generated by `{made_by}` ({mode}) on the study runner; do not edit by hand.
Settings: {seeds} seeds, {particles} particles × {iterations} iterations of learning, then
{adapt} iterations of re-tuning after each change; wall time {wall:.0f} s{sweeps}
({machine}; the tasks' own times sum to {task_sum:.0f} s).
Versions: {versions}.

Every number is the **median (IQR, range) over the seeds**. The cost is the hold-phase ISE
∫e² dt (N²·s) of one grip cycle: the {hold:g} s after the force first enters the ±2 N band
(see `pso_mujoco/control/cycle.py`). *Found at iteration*: the last iteration in which the
global-best ISE improved by more than {found_tol:.0%}. *Settle time*: from the close command
(the force command's step) until |e| ≤ {settle_tol:.0%} of the {command:g} N command to the end
of the cycle (`pso_mujoco/evaluate/metrics.py`; it includes closing the gap, the same for every
controller; ∞: still outside at the end). The non-adaptive controller is the nominal-tuned best
frozen; the adaptive one is the same tuner going on for {adapt} iterations after the change
(it re-runs its best, and clears the swarm's memories when that is more than {degrade:.0%} worse);
both are measured on one fresh cycle on the changed plant. Verdicts, by rule: Fig. 4 agrees
if the median "found at" is 10 or later; Fig. 5 if the non-adaptive settle time is more than
1.5× the adaptive one; Fig. 5/6 if the ISE ratio is at most 2/3; safety if the median is
lower with the bang-bang than without. The settle time used to be counted from the first
entry into the band, within 5 %; since the testbed has one definition it counts from the
close command, within 2 %, so both controllers' times include the same closing phase and
the Fig. 5 ratio shrinks: frozen / adaptive is {settle_ratio_paper}× on the paper's plant
(just under the rule's 1.5×; from band entry it was far above it) and {settle_ratio_mujoco}×
on the MuJoCo plant. The ISE ratio (Fig. 5/6), which the definition does not touch, is the
claim's measure.

| claim | paper | ours on the paper's plant | ours on the MuJoCo plant |
|---|---|---|---|
{claim_rows}

![learning curves](reproduction_learning.png)

![force traces](reproduction_traces.png)

## Choices on the paper's plant, measured

| setting | best ISE at nominal (N²·s) | after 1000 → 200 / learning |
|---|---|---|
{choice_rows}

Full reverse at band entry, from full closing speed at K1 = 1000 (`reversal_peak_force`),
peak force: {sweep}. The band's far edge is {far_edge:g} N: {supply:g} V is the largest
whole volt that stays inside it.

## Where we differ from the paper, and why

* **Found at the 12th iteration.** Ours, in our default log10 search space:
  {found_paper} on the paper's plant and {found_mujoco} on the MuJoCo plant. Searched
  linearly, as the paper's box suggests: {found_paper_linear} and {found_mujoco_linear},
  closer to the paper's 12th, to a worse optimum (search-space row). In log space the swarm
  lands near its optimum within a few iterations and then improves by less than
  {found_tol:.0%} per iteration (Fig. 4 analogue). The paper does not give its iteration
  budget; with ours (12, `PSOConfig`) the 12th is the latest "found at" can be.
* **What the bang-bang costs.** The safety claim holds on both plants (peak-force and
  error rows): without the bang-bang the worst particles of the learning push to several
  times the command. But the full-voltage closing also overshoots the band
  (the paper plant's trace at 1000), and the hold ISE pays for it: the best ISE without
  bang-bang is {bb_gain_paper} of the one with it on the paper's plant, {bb_gain_mujoco} on
  the MuJoCo plant.
* **Units and supply of the paper's plant.** Eq. (5) multiplies the *rotor angle* θ (rad) by
  K1 = 1000 "N/m", so K1 is N/rad: {stiffer:.0f}× stiffer, at the rotor, than the MuJoCo
  plant's 1000 N/m at the jaw (screw gear {gear:.1f} rad/m). The paper gives no supply
  voltage; at the MuJoCo plant's {mujoco_supply:g} V the force on eq. (6) rises
  {rate_24:.1f} N per control tick, the bang-bang jumps the ±2 N band and the learning has
  little to act on (the table above). We run the paper's plant at {supply:g} V and open it
  {gap:.3f} rad before the contact (crossed at that voltage in the MuJoCo plant's
  {gap_ms:.0f} ms gap time). F = K1·max(θ, 0) is our addition: the paper's linear spring
  would pull.
* **The "B R + Kb" denominator.** The paper's {paper_den:g} is kept on its plant
  (`paper_denominator=True`); the dimensionally right B R + Km Kb = {physical_den:g} is
  what the MuJoCo plant has. The paper's value is the exact model of a motor with
  Kb' = Kb/Km = {kb_equivalent:g} V·s/rad.
* **The spring's reaction.** On eq. (6) the force does not act back on the motor, so V → θ
  stays a pure integrator and a K1 change only rescales the loop gain: the controller tuned
  at 1000 is slower at 200 (Fig. 5), and re-tuning restores it (Fig. 6) — the swarm's best
  damping b goes from {b_nominal} to {b_soft} (K1 ratio 5). On the MuJoCo plant the object
  pushes the screw back and the motor stalls at {stall:.0f} N: the integrator is gone. The
  jaw's {jaw_speed:.1f} mm/s no-load speed caps how fast the soft (200 N/m) object's force
  can build, so every good controller is speed-limited there: adaptive / non-adaptive
  {ratio_mujoco_soft}. The hard object (5000 N/m, extra row) gives {ratio_mujoco_hard}: on the
  physical plant the nominal-tuned controller is already near the optimum of both changes.
  On the paper's plant at 5000 a full reverse at band entry peaks at {reversal_hard:.1f} N
  instead of {reversal_nominal:.1f} N at 1000 (`reversal_peak_force`): the bang-bang's
  overshoot dominates the ISE there, and re-tuning (m, b, k) only trims it.
* **Controller form.** Our default on both plants is the indirect form (an admittance on
  the force error feeding a position servo: the paper's Sec. I, force loop outside,
  position loop inside). The direct reading of eq. (2), u = m ë + b ė + k e in volts,
  also runs on the paper's plant (table above); in the paper's box m ≥ 0.01 V·s²/N, and
  m·ë of a sampled force saturates the drive, so its best settings are relays near the
  k = 1000 bound or saturated linear ones, and they differ from seed to seed.
* **"Velocity divisor" = 2.** We read it as the velocity clamp |v| ≤ (upper − lower)/2 per
  dimension (`pso_mujoco/tune/pso.py`). By default the swarm flies in log10(m, b, k): the box
  spans five decades; the linear row measures the paper's box searched linearly.
* **The cost.** The paper's fitness is 1/(w1 ∫e² dt) over an unstated window; ours is the
  ISE of the hold phase of one grip cycle (the close phase is full-voltage bang-bang for
  every particle). Online, each particle is one cycle on one running plant.

## Regenerate

```shell
.venv/bin/python scripts/reproduce_paper.py            # this file and its figures
.venv/bin/python scripts/reproduce_paper.py --quick --out /tmp/reproduction  # smoke run
.venv/bin/python -m pytest tests/test_paper_plant.py tests/test_reproduction.py
```

Flags: `--seeds N` (default 10), `--iterations`, `--particles`, `--adapt-iterations`,
`--processes` (default 2), `--quick`, `--out DIR` (default `docs/reports/`); `--results FILE`
saves the raw results as JSON and `--report-only FILE` rebuilds this page from them.

## Per seed

| plant | seed | found at | best ISE | best (m, b, k) | at 200: frozen → adaptive | at 5000 |
|---|---|---|---|---|---|---|
{seed_rows}
"""


def seed_rows(results: list[dict]) -> str:
    lines = []
    for plant in COMPARED:
        for r in select(results, plant, "main"):
            learning, ch = r["learning"], r["changes"]
            best = ", ".join(_num(x) for x in learning["best"])
            lines.append(
                f"| {plant} | {r['task']['seed']} | {learning['found']} | "
                f"{_num(learning['best_ise'])} | {best} | {_num(ch['soft']['frozen']['ise'])} → "
                f"{_num(ch['soft']['adaptive']['ise'])} | {_num(ch['hard']['frozen']['ise'])} → "
                f"{_num(ch['hard']['adaptive']['ise'])} |")
    return "\n".join(lines)


def facts(results: list[dict]) -> dict:
    """The numbers the prose of the report quotes, from the results and params.py."""
    def found(plant, variant):
        return fmt([r["learning"]["found"] for r in select(results, plant, variant)], digits=2)

    def best_b(key):
        runs = select(results, "paper", "main")
        values = [r["learning"]["best"][1] if key == "nominal"
                  else r["changes"]["soft"]["best"][1] for r in runs
                  if (r["learning"]["best"] if key == "nominal" else r["changes"]["soft"]["best"])]
        return _num(median(values))

    def ratio(plant, change):
        return fmt([r["changes"][change]["ratio"] for r in select(results, plant, "main")],
                   digits=2)

    def bb_gain(plant):
        without = median([r["learning"]["best_ise"] for r in select(results, plant,
                                                                     "no_bang_bang")])
        with_bb = median([r["learning"]["best_ise"] for r in select(results, plant, "main")])
        return f"{without / with_bb:.0%}"

    def settle_ratio(plant):
        runs = select(results, plant, "main")
        frozen = median([r["changes"]["soft"]["frozen"]["settle"] for r in runs])
        adaptive = median([r["changes"]["soft"]["adaptive"]["settle"] for r in runs])
        return f"{frozen / adaptive:.2f}"

    nominal = object_params("nominal").stiffness
    paper_motor = paper_equivalent_motor(TABLE_I)
    return dict(
        settle_ratio_paper=settle_ratio("paper"), settle_ratio_mujoco=settle_ratio("mujoco"),
        found_paper=found("paper", "main"), found_mujoco=found("mujoco", "main"),
        found_paper_linear=found("paper", "linear"),
        found_mujoco_linear=found("mujoco", "linear"),
        stiffer=DEFAULT_DRIVE.gear, gear=DEFAULT_DRIVE.gear,
        mujoco_supply=DEFAULT_DRIVE.supply_voltage,
        rate_24=nominal * paper_motor.no_load_speed(DEFAULT_DRIVE.supply_voltage)
        * ControllerConfig().control_period,
        gap_ms=1e3 * OPEN_GAP / paper_motor.no_load_speed(PAPER_SUPPLY_VOLTAGE),
        paper_den=denominator()[2], physical_den=denominator(paper_denominator=False)[2],
        kb_equivalent=paper_motor.back_emf_constant,
        b_nominal=best_b("nominal"), b_soft=best_b("soft"),
        stall=DEFAULT_DRIVE.stall_force(TABLE_I), jaw_speed=1e3 * DEFAULT_DRIVE.jaw_speed(TABLE_I),
        ratio_mujoco_soft=ratio("mujoco", "soft"), ratio_mujoco_hard=ratio("mujoco", "hard"),
        bb_gain_paper=bb_gain("paper"), bb_gain_mujoco=bb_gain("mujoco"),
        reversal_nominal=reversal_peak_force(voltage=PAPER_SUPPLY_VOLTAGE),
        reversal_hard=reversal_peak_force(voltage=PAPER_SUPPLY_VOLTAGE, config=PaperPlantConfig(
            stiffness=object_params("hard").stiffness)),
    )


CLAIM_HEADER = ("| claim | paper | ours on the paper's plant | ours on the MuJoCo plant |\n"
                "|---|---|---|---|")


def claim_table(results: list[dict]) -> str:
    """The report's claim table (markdown), on its own: what a smoke run prints."""
    return CLAIM_HEADER + "\n" + _claim_rows(results)


def _claim_rows(results: list[dict]) -> str:
    return "\n".join(f"| {r['claim']} | {r['paper']} | {r['cells']['paper']} | "
                     f"{r['cells']['mujoco']} |" for r in claims(results))


def _sweeps(sessions: list[dict]) -> str:
    """Where the wall time was spent: each sweep's backend and workers, runs and reuse."""
    if not sessions:
        return ""
    parts = [f"{s['ran']} run{'s' if s['ran'] != 1 else ''} ({s['reused']} reused) in "
             f"{s['wall_s']:.0f} s on {s['backend']} with {s['workers']} worker"
             f"{'s' if s['workers'] != 1 else ''}"
             + (f" (`{s['command']}`)" if s.get("command") else "") for s in sessions]
    return f" in {len(sessions)} sweep{'s' if len(sessions) != 1 else ''}: " + "; ".join(parts)


def write_report(results: list[dict], settings: Settings, wall: float, *,
                 command: str = "python scripts/reproduce_paper.py",
                 sessions: list[dict] = ()) -> Path:
    """Write reproduction.md and its figures into ``settings.out``; the report's path.
    ``command``, ``sessions`` (the runner's sweeps): what the header says made it."""
    out = settings.out
    if out is None:
        raise ValueError("Settings.out is None: a run that writes nothing has no report "
                         "folder (print claim_table(results) instead)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    plot(results, out)
    claim_rows = _claim_rows(results)
    choice_rows = "\n".join(f"| {a} | {b} | {c} |" for a, b, c in choices_table(results))
    sweep = ", ".join(f"{v:g} V: {reversal_peak_force(voltage=v):.1f} N" for v in SWEEP_VOLTAGES)
    cycle = GripCycle()
    text = TEMPLATE.format(**facts(results),
        mode="--quick" if settings.quick else "full run", seeds=settings.seeds,
        particles=settings.particles, iterations=settings.iterations,
        adapt=settings.adapt_iterations, wall=wall, sweeps=_sweeps(list(sessions)),
        made_by=command.strip() or "python scripts/reproduce_paper.py",
        machine=f"{platform.machine()}, {os.cpu_count()} CPUs", hold=cycle.hold_time,
        versions=versions_line(list(sessions)),
        found_tol=FOUND_TOLERANCE, settle_tol=SETTLE_TOLERANCE, command=cycle.force_command,
        claim_rows=claim_rows, choice_rows=choice_rows, sweep=sweep,
        supply=PAPER_SUPPLY_VOLTAGE, gap=OPEN_GAP, seed_rows=seed_rows(results),
        far_edge=cycle.force_command - ControllerConfig().error_lower,
        task_sum=sum(r["wall"] for r in results), degrade=TunerConfig().degrade_tolerance)
    path = out / "reproduction.md"
    path.write_text(text)
    return path

