"""Ready-made studies (``scripts/study.py --suite NAME``) and the benchmark's report.

* ``smoke``: the toy plant, every tuner and controller, 2 seeds, a tiny budget (seconds).
* ``quick``: the MuJoCo plant on nominal and the paper's change, 2 tuners, 2 seeds, a
  tiny budget (a minute on 2 cores).
* ``benchmark``: ``docs/reports/benchmark.md`` (:func:`write_benchmark`):

  - **tuners**: every tuner with the hybrid controller on every object (soft, nominal,
    hard, sponge), 10 seeds, :data:`BENCH_PARTICLES` × :data:`BENCH_ITERATIONS` online;
  - **controllers**: hybrid, impedance and PI tuned by PSO at the same budget, fixed and
    time-optimal with their given parameters, on every object, 5 seeds;
  - **reference**: the offline optimum per object, differential evolution in batch mode
    (each candidate from the same held start, as ``scripts/reference_optimum.py``),
    24 × 30 = 720 candidates (scripts/reference_optimum.py has 744).

  The budget is cut from the paper's 24 × 12 to 12 × 8 (103 learning cycles), about 40
  minutes on a 2-core machine, and the report says so.
"""

from __future__ import annotations

import datetime
import math
import os
import platform
from pathlib import Path

import numpy as np

from pso_mujoco.atomic import atomic_output
from pso_mujoco.control.types import IMPEDANCE_SPACE, NOMINAL_OPTIMUM
from pso_mujoco.provenance import versions_line
from pso_mujoco.studies.engine import Definition, load_sessions
from pso_mujoco.studies.grid import Grid, Study
from pso_mujoco.studies.reproduction_study import ReproductionStudy, Settings
from pso_mujoco.studies.tables import (
    best_so_far,
    fmt,
    num,
    paired,
    plot_floor,
    plot_learning,
    summary,
)
from pso_mujoco.studies.tables import rows as table_rows
from pso_mujoco.tune.tuners import TUNERS

__all__ = ["BENCH_ITERATIONS", "BENCH_OBJECTS", "BENCH_PARTICLES", "SUITES", "WITHIN",
           "benchmark_markdown", "cycles_to_within", "write_benchmark"]

BENCH_OBJECTS = ("soft", "nominal", "hard", "sponge")
BENCH_PARTICLES = 12  # half the paper's 24, cut to fit the time
BENCH_ITERATIONS = 8  # the paper's 12, cut to fit the time
BENCH_SEEDS = tuple(range(10))
CONTROLLER_SEEDS = tuple(range(5))
REFERENCE = {"particles": 24, "iterations": 30}  # DE in batch mode: the offline optimum
WITHIN = 0.05  # "within 5 % of the offline optimum"
HALF = 50  # the grip cycle the tuners are also compared at (about half the budget)

def cycles_to_within(costs: list[float], reference: float, *, within: float = WITHIN) -> float:
    """1-based grip cycle at which the best cost so far came within ``within`` of
    ``reference``; inf if it never did."""
    if not costs or not math.isfinite(reference):
        return math.inf
    hit = np.flatnonzero(best_so_far(costs, None) <= (1.0 + within) * reference)
    return float(hit[0] + 1) if hit.size else math.inf


# --- the benchmark report ------------------------------------------------------------------
def _select(records: list[dict], **match) -> list[dict]:
    out = []
    for r in records:
        if r["status"] != "ok":
            continue
        c = r["config"]
        fields = {"object": c["scenario"]["name"], "tuner": c["tuner"],
                  "controller": c["controller"]["name"], "mode": c["mode"],
                  "iterations": c["iterations"], "particles": c["particles"]}
        if all(fields[k] == v for k, v in match.items()):
            out.append(r)
    return out


def _metric(records: list[dict], name: str) -> list[float]:
    return [float(r["metrics"][name]) for r in records]


def _cycles_cell(values: list[float], budget: int) -> str:
    s = summary(values)
    if s["n"] == 0:
        return "n/a"
    reached = sum(math.isfinite(v) for v in values)

    def show(x):
        return f"> {budget}" if math.isinf(x) else f"{x:.0f}"
    return (f"{show(s['median'])} ({show(s['q1'])}–{show(s['q3'])}); reached in "
            f"{reached}/{len(values)}")


def benchmark_markdown(result, *, command: str) -> str:
    records = result.records
    learn = dict(iterations=BENCH_ITERATIONS, particles=BENCH_PARTICLES, mode="online")
    cycles_budget = BENCH_PARTICLES * BENCH_ITERATIONS + BENCH_ITERATIONS - 1
    refs, ref_rows, walls = {}, [], {}
    for obj in BENCH_OBJECTS:
        found = _select(records, object=obj, mode="batch", tuner="de")
        best = min(found, key=lambda r: r["metrics"]["best_ise"]) if found else None
        refs[obj] = best["metrics"]["best_ise"] if best else math.nan
        floor = best["metrics"]["floor"] if best else math.nan
        at = best["metrics"]["best"].replace(";", ", ") if best else ""
        if best:
            low = [item.split("=")[0] for item in best["metrics"]["best"].split(";")
                   if float(item.split("=")[1]) < 2 * IMPEDANCE_SPACE.lower[0]]
            walls[obj] = low
        ref_rows.append(f"| {obj} | {num(refs[obj], 4)} | {at} | {num(floor, 3)} | "
                        f"{num(refs[obj] / floor, 3)} |")
    lines = [
        "# Benchmark: tuners and controllers on every object",
        "",
        "Generated by `scripts/study.py --suite benchmark`; do not edit by hand.",
        "",
        f"- Date: {datetime.datetime.now(datetime.UTC).isoformat(timespec='seconds')}",
        f"- Page built by: `{command}`",
        f"- Machine: {platform.machine()}, {os.cpu_count()} CPUs, {platform.platform()}",
        f"- Versions: {versions_line(load_sessions(result.out))}",
        f"- Runs: {len(records)}, {result.failed} failed. " + _sessions(result),
        f"- **Budget (reduced)**: every tuned run is {BENCH_PARTICLES} candidates × "
        f"{BENCH_ITERATIONS} iterations online (one running plant), plus the re-run of the "
        f"best from the second iteration: {cycles_budget} learning grip cycles, against the "
        f"paper's 24 × 12 = 288 + 11, cut to fit the time on 2 cores; \"> {cycles_budget}\" "
        "below means \"not within this budget\", not \"never\".",
        f"- Tuners: {len(BENCH_SEEDS)} seeds each; controllers: {len(CONTROLLER_SEEDS)} seeds "
        "(the same seed is the same plant: paired). Ideal sensors, no faults, the hybrid "
        "controller unless said.",
        "",
        "## The offline optimum per object",
        "",
        f"Differential evolution over the paper's box in log10 space, "
        f"{REFERENCE['particles']} × {REFERENCE['iterations']} = "
        f"{REFERENCE['particles'] * REFERENCE['iterations']} candidates in batch mode: every "
        "candidate's cycle starts from the same held grip (one warm-up cycle with the nominal "
        "optimum), as `scripts/reference_optimum.py` scores them. The nominal value compares "
        "with that script's 0.0615 N²·s (744 candidates).",
        "",
        "| object | offline optimum ISE (N²·s) | at (m, b, k) | speed-limited floor (N²·s) | "
        "optimum / floor |",
        "|---|---|---|---|---|",
        *ref_rows,
        "",
        f"## Tuners, hybrid controller (median (IQR) over {len(BENCH_SEEDS)} seeds)",
        "",
        f"*Cycles to {WITHIN:.0%}*: the first learning grip cycle (re-runs of the best "
        f"included) at which the best hold ISE so far was within {WITHIN:.0%} of the offline "
        "optimum. *Final ISE*: one recorded cycle with the tuner's best at the end. *Peak "
        "force*: the highest load-cell reading over all learning cycles (the command is "
        "10 N).",
        "",
        f"| object | tuner | cycles to {WITHIN:.0%} | best so far at cycle {HALF} / optimum | "
        "final ISE (N²·s) | final / optimum | peak force in learning (N) | trips |",
        "|---|---|---|---|---|---|---|---|",
    ]
    wins, peaks, halves = [], {}, {}
    cycles_by: dict[tuple[str, str], dict[int, float]] = {}
    final_by: dict[tuple[str, str], dict[int, float]] = {}
    for obj in BENCH_OBJECTS:
        scores = []
        for tuner in TUNERS:
            found = _select(records, object=obj, tuner=tuner, controller="hybrid", **learn)
            seeds = [int(r["config"]["seed"]) for r in found]
            cycles = [cycles_to_within(r["costs"], refs[obj]) for r in found]
            final = _metric(found, "final_ise")
            cycles_by[(obj, tuner)] = dict(zip(seeds, cycles, strict=True))
            final_by[(obj, tuner)] = dict(zip(seeds, final, strict=True))
            half = [best_so_far(r["costs"], None)[HALF - 1] / refs[obj] for r in found]
            halves[(obj, tuner)] = summary(half)["median"]
            lines.append(
                f"| {obj} | {tuner} | {_cycles_cell(cycles, cycles_budget)} | {fmt(half)} | "
                f"{fmt(final)} | "
                f"{fmt([f / refs[obj] for f in final])} | "
                f"{fmt(_metric(found, 'learning_peak_N'))} | "
                f"{sum(int(r['metrics']['trips']) for r in found)} |")
            s_cycles, s_final = summary(cycles), summary(final)
            scores.append((s_cycles["median"], s_final["median"], tuner))
            peaks.setdefault(tuner, []).extend(_metric(found, "learning_peak_N"))
        scores.sort()
        wins.append((obj, scores))
    lines += ["", "## Which tuner wins where", ""]
    trips = sum(int(r["metrics"]["trips"]) for r in _select(records, controller="hybrid",
                                                             **learn))
    fixed = _metric(_select(records, object="nominal", tuner="none", controller="fixed",
                            mode="online"), "final_ise")
    online_optimum = summary(fixed)["median"] / refs["nominal"] if fixed else math.nan
    lines += _verdicts(wins, cycles_by, final_by, refs, cycles_budget, peaks, walls, halves,
                       trips, online_optimum)
    lines += ["", "## Controllers: hold ISE against the speed-limited floor", "",
              f"Final hold ISE / e0³/(3 K v_max), median (IQR) over {len(CONTROLLER_SEEDS)} "
              f"seeds; the tuned ones by PSO at the budget above, fixed with the nominal "
              "optimum (m, b, k) = (0.01, 15.4, 5.4), time-optimal with its given settings "
              "(`pso_mujoco.control.baselines`).", "",
              "| object | floor (N²·s) | " + " | ".join(_CONTROLLERS) + " |",
              "|---|---|" + "---|" * len(_CONTROLLERS)]
    ratios: dict[str, list[float]] = {name: [] for name in _CONTROLLERS}
    for obj in BENCH_OBJECTS:
        cells = []
        floor = math.nan
        for name in _CONTROLLERS:
            tuner = "none" if name in ("fixed", "time-optimal") else "pso"
            found = [r for r in _select(records, object=obj, tuner=tuner, controller=name,
                                        **learn) if int(r["config"]["seed"]) in CONTROLLER_SEEDS]
            if found:
                floor = found[0]["metrics"]["floor"]
            values = _metric(found, "final_ise_over_floor")
            ratios[name].append(summary(values)["median"])
            cells.append(fmt(values))
        lines.append(f"| {obj} | {num(floor)} | " + " | ".join(cells) + " |")
    span = {name: (min(v), max(v)) for name, v in ratios.items() if v}
    order = sorted(span, key=lambda name: span[name][1])
    lines += ["", "Worst object first, the medians span: " + "; ".join(
        f"{name} {num(span[name][0])}–{num(span[name][1])}" for name in order)
        + f". The time-optimal reference (given settings, no tuning) stays within "
        f"{num(span['time-optimal'][1] - 1.0, 2)} of the floor on every object: the floor "
        "is reachable, and what a controller loses against it is its own. "
        + _controller_verdict(span),
        "", *_CONTROLLER_NOTES, "", "## Figures", "",
              "![learning curves per tuner, in grip cycles](benchmark_learning.png)", "",
              "![ISE against the floor per controller and object](benchmark_floor.png)", "",
              "## Regenerate", "",
              "```shell",
              ".venv/bin/python scripts/study.py --suite benchmark --out studies/benchmark "
              "--docs docs/reports/benchmark.md", "```", "",
              "A rerun reuses every finished run in `--out` (`studies/benchmark/runs/`); "
              "`--report-only` rebuilds this page from them without simulating. The table of "
              "every run is `studies/benchmark/results.csv`."]
    return "\n".join(lines) + "\n"


def _controller_verdict(span: dict) -> str:
    """What the worst-object medians say about the tuned laws (PI, the hybrid's impedance,
    the impedance without bang-bang), read from them."""
    worst = {name: span[name][1] for name in ("pi", "hybrid", "impedance") if name in span}
    if len(worst) < 3:
        return ""
    closer, other = ("pi", "hybrid") if worst["pi"] < worst["hybrid"] else ("hybrid", "pi")
    names = {"pi": "the PI law (two gains)", "hybrid": "the hybrid's impedance (three "
             "parameters)"}
    text = (f"At this budget {names[closer]} comes closer to the floor on its worst object "
            f"({num(worst[closer])}× against {num(worst[other])}×) than {names[other]} under "
            "the same PSO")
    furthest = max(worst, key=worst.get)
    if furthest == "impedance":
        text += ("; without the bang-bang envelope the tuned impedance is furthest from it "
                 "(it closes the jaw itself, not at full voltage)")
    return text + "."


def _sessions(result) -> str:
    """The sweeps that ran these runs (OUT/sessions.json), with their wall times. A sweep is
    credited with the runs of this study whose record it wrote (the record file's time
    within the sweep's), so a sweep of another budget in the same folder is not."""
    import datetime as _dt

    def window(session: dict) -> tuple[float, float]:
        end = _dt.datetime.fromisoformat(session["date"]).timestamp()
        return end - session["wall_s"] - 1.0, end + 1.0

    stamps = []
    for record in result.records:
        path = Path(result.out) / "runs" / f"{record['key']}.json"
        stamps.append(path.stat().st_mtime if path.exists() else math.nan)
    ran = []
    for session in load_sessions(result.out):
        if not session.get("ran"):
            continue
        low, high = window(session)
        count = sum(low <= t <= high for t in stamps)
        if count:
            ran.append((session, count))
    if not ran:
        return f"This session ran {result.ran} and took {result.wall / 60:.1f} min."
    parts = []
    for s, count in ran:
        load = (f", 1-min load average {s['load_before']:.1f} before and {s['load_after']:.1f} "
                "after" if "load_before" in s else "")
        whole = "" if count == s["ran"] else f" of the {s['ran']} it ran"
        parts.append(f"{s['date']}, `{s['command']}`: {count} of these runs{whole} "
                     f"({s['wall_s'] / 60:.1f} min wall on {s['backend']} with "
                     f"{s['workers']} workers{load})")
    return (f"Simulated in {len(ran)} sweep{'s' if len(ran) > 1 else ''} ({'; '.join(parts)}), "
            "on a 2-core machine shared with other work.")


_CONTROLLERS = ("hybrid", "impedance", "pi", "fixed", "time-optimal")
_CONTROLLER_NOTES = [
    "The floor assumes the hold starts exactly 2 N short of the command, with the jaw at "
    "its 46.6 mm/s no-load speed. The sampled hold starts at the first control tick inside "
    "the band, up to one tick's force rise (K v h: 0.01, 0.05 and 0.23 N on soft, nominal "
    "and hard) short of that edge, so a ratio a little below 1 is possible on the hard "
    "object. The soft spring pushes the screw back and slows the jaw by 7 % at 10 N, which "
    "the floor does not count. The sponge's floor uses its small-strain stiffness "
    "(596 N/m); it stiffens past it, so its ratio is an estimate.",
]


def _verdicts(wins, cycles_by, final_by, refs, budget: int, peaks, walls, halves,
              trips: int, online_optimum: float) -> list[str]:
    """Who won where, by how much and whether the pairs say it is real; then why, with the
    numbers that point to it."""
    out, significant = [], []
    for obj, scores in wins:
        _, best_final, winner = scores[0]
        runner_up = scores[1][2]
        test = paired(final_by[(obj, runner_up)], final_by[(obj, winner)])
        significant.append(test["p"] < 0.05)
        reached = sum(math.isfinite(v) for v in cycles_by[(obj, winner)].values())
        ranking = ", ".join(f"{t} {num(f / refs[obj])}" for _, f, t in scores)
        early = min(TUNERS, key=lambda t: halves[(obj, t)])
        real = "significant at 5 %" if test["p"] < 0.05 else "not significant at 5 %"
        out.append(
            f"- **{obj}**: **{winner}** (median final ISE / optimum, best first: {ranking}; "
            f"{winner} within {WITHIN:.0%} of the optimum in {reached}/"
            f"{len(cycles_by[(obj, winner)])} seeds). Paired against the runner-up "
            f"{runner_up} over seeds: lower in {test['b_lower']}/{test['pairs']}, Wilcoxon "
            f"p = {num(test['p'], 2)} ({real}). Ahead at cycle {HALF}: {early} "
            f"({num(halves[(obj, early)])}× the optimum).")
    ranks = {t: [next(i for i, (_, _, name) in enumerate(sc) if name == t) for _, sc in wins]
             for t in TUNERS}
    won = {t: sum(r == 0 for r in ranks[t]) for t in TUNERS}
    last = {t: sum(r >= len(TUNERS) - 2 for r in ranks[t]) for t in TUNERS}
    order = sorted(TUNERS, key=lambda t: sum(ranks[t]))
    medians = {t: summary(values)["median"] for t, values in peaks.items()}
    spread = max(medians.values()) - min(medians.values())
    wall_text = "; ".join(f"{obj}: {', '.join(names) or 'none'}" for obj, names in walls.items())
    everywhere = all(r <= 1 for r in ranks["tpe"])
    out += ["", "Why, from the numbers (every tuner searches the same log10 box with the same "
            "budget, `pso_mujoco.tune.tuners`):", ""]
    out.append(
        f"- **The optima lie against the box's lower wall** (the parameters within 2× of "
        f"the 0.01 bound at each offline optimum: {wall_text}). PSO ({won['pso']} of {len(wins)} "
        "objects won) flies every particle toward the global best at up to half the box per "
        "iteration and clips it onto the wall it overshoots, so the swarm collects against "
        f"the walls. TPE ({won['tpe']} won) spends its first 10 trials at random "
        f"(`n_startup_trials`, {10 / BENCH_PARTICLES:.2g} of the {BENCH_ITERATIONS} "
        "iterations here) and then "
        "samples where its good trials are dense, which also collects against the walls"
        + (": it is the winner or the runner-up on every object." if everywhere else "."))
    out.append(
        f"- **Random search is the floor** every tuner must beat: in the last two on "
        f"{last['random']} of {len(wins)} objects. **DE** (last two on {last['de']}) "
        f"builds its trials from differences of a population of {BENCH_PARTICLES} points "
        f"that start at random, over {BENCH_ITERATIONS} generations; **CMA-ES** (last two on "
        f"{last['cma']}) starts in the middle half of the box with step 0.25 of it, "
        f"{BENCH_PARTICLES} samples per generation ("
        + ("below" if BENCH_PARTICLES < 7 else "at least") + " its default 7 in 3-D), and "
        "adapts its step and covariance toward the walls from there.")
    cells = [(obj, t) for obj, _ in wins for t in TUNERS]
    finite = [c for c in cells if summary(list(cycles_by[c].values()))["median"] < math.inf]
    reached_all = sum(math.isfinite(v) for c in cells for v in cycles_by[c].values())
    runs_all = sum(len(cycles_by[c]) for c in cells)
    if len(finite) * 2 < len(cells):
        head = (f"- **Few runs get within {WITHIN:.0%}** in {budget} cycles ({reached_all} of "
                f"{runs_all}; a finite median in {len(finite)} of {len(cells)} object × tuner "
                "cells), so the ranking is by final ISE.")
    else:
        head = (f"- **Within {WITHIN:.0%} in {budget} cycles**: {reached_all} of {runs_all} "
                f"runs; a finite median in {len(finite)} of {len(cells)} object × tuner cells. "
                "The ranking is by final ISE.")
    told = ("are not told apart" if sum(significant) * 2 < len(wins)
            else "are told apart on most objects")
    out.append(
        head + " Summed over the objects the ranks (0 = best) are "
        + ", ".join(f"{t} {sum(ranks[t])}" for t in order)
        + f"; the winner's lead over the runner-up is significant at 5 % on "
        f"{sum(significant)} of {len(wins)} objects over {len(BENCH_SEEDS)} paired seeds, so "
        f"at this budget {order[0]} and {order[1]} {told}.")
    if math.isfinite(online_optimum):
        out.append(
            f"- **Online is not offline**: the fixed controller at the nominal optimum "
            f"{NOMINAL_OPTIMUM.as_tuple()} scores {num(online_optimum)}× nominal's offline "
            "optimum in its measured online cycle, which starts from the previous cycle's "
            "open jaw, not from the reference's held grip: on nominal, online, \"within "
            f"{WITHIN:.0%}\" of the offline optimum asks for "
            + (f"about what the optimum itself gives (it is {online_optimum - 1.0:.1%} "
               "above it online)." if online_optimum > 1.0 + 0.5 * WITHIN else
               "little more than the optimum itself gives."))
    out.append(
        f"- **Peak force in learning is the bang-bang envelope's, not the tuner's**: the "
        f"tuners' median peaks differ by {spread:.1f} N at most (all near 12 N: the "
        "full-voltage closing overshoots the 2 N band before any law acts), with "
        + ("no force-limit trip." if trips == 0 else f"{trips} force-limit trips in all."))
    return out


def write_benchmark(result, path: Path, *, command: str) -> Path:
    """docs/reports/benchmark.md and its two figures beside it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tuners = [r for r in result.records if r["status"] == "ok"
              and r["config"]["controller"]["name"] == "hybrid"
              and r["config"]["mode"] == "online"]
    plot_learning(tuners, path.parent / "benchmark_learning.png")
    controllers = [row for row in table_rows(result.records)
                   if row["tuner"] in ("pso", "none") and int(row["seed"]) in CONTROLLER_SEEDS
                   and row["mode"] == "online"]
    plot_floor(controllers, path.parent / "benchmark_floor.png")
    with atomic_output(str(path)) as tmp:
        Path(tmp).write_text(benchmark_markdown(result, command=command))
    return path


#: The ready-made studies of ``scripts/study.py --suite``; "reproduction" is the paper's
#: (:class:`~pso_mujoco.studies.reproduction.ReproductionStudy`, also
#: ``scripts/reproduce_paper.py``).
SUITES: dict[str, Definition] = {
    "smoke": Study(name="smoke", description="The toy plant (pso_mujoco.studies.toy): every "
                   "tuner and controller, 2 seeds, a tiny budget.",
                   grids=(Grid(scenarios=("nominal", "nominal-to-soft"), tuners=TUNERS,
                               controllers=("hybrid", "pi", "fixed", "time-optimal"),
                               seeds=(0, 1), iterations=3, particles=4, plant="toy"),)),
    "quick": Study(name="quick", description="The MuJoCo plant: nominal and the paper's change "
                   "1000 → 200, PSO and random search, 2 seeds, a tiny budget.",
                   grids=(Grid(scenarios=("nominal", "nominal-to-soft"),
                               tuners=("pso", "random"),
                               controllers=("hybrid", "time-optimal"), seeds=(0, 1),
                               iterations=3, particles=4),)),
    "benchmark": Study(
        name="benchmark", page=write_benchmark, docs="docs/reports/benchmark.md",
        description="Every tuner on every object; every controller against the speed-limited "
                    "floor; the offline optimum per object (docs/reports/benchmark.md).",
        grids=(
            Grid(scenarios=BENCH_OBJECTS, tuners=TUNERS, controllers=("hybrid",),
                 seeds=BENCH_SEEDS, iterations=BENCH_ITERATIONS, particles=BENCH_PARTICLES),
            Grid(scenarios=BENCH_OBJECTS, tuners=("pso",),
                 controllers=("hybrid", "impedance", "pi", "fixed", "time-optimal"),
                 seeds=CONTROLLER_SEEDS, iterations=BENCH_ITERATIONS,
                 particles=BENCH_PARTICLES),
            Grid(scenarios=BENCH_OBJECTS, tuners=("de",), controllers=("hybrid",), seeds=(0,),
                 mode="batch", reevaluate_best=False, **REFERENCE),
        )),
    "reproduction": ReproductionStudy(settings=Settings()),
}
