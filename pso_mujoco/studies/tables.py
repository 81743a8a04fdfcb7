"""A study's outputs: the tidy table, the markdown report and the figures.

* ``results.csv``: one row per run, in grid order: every configuration field
  (:meth:`~pso_mujoco.studies.grid.RunConfig.columns`), ``status`` and ``error``, every
  metric (:data:`METRICS`) and ``wall_s``. Floats are written exactly (Python's repr), so
  the same runs give the same bytes on every backend but for ``wall_s``.
* ``report.md``: per scenario, controller and tuner, the median and interquartile range
  over seeds; paired comparisons over seeds (the same seed is the same plant noise) by
  the Wilcoxon signed-rank test (:func:`scipy.stats.wilcoxon`, two-sided); the failed
  runs with their messages.
* ``learning.png``: the best cost so far against grip cycles, median over seeds with the
  IQR shaded, per tuner (and controller), one panel per scenario; after a change the best
  so far starts again. ``floor.png``: final ISE / speed-limited floor per controller on
  each object, median and IQR over seeds.

Every file is written atomically.
"""

from __future__ import annotations

import csv
import io
import math
import warnings
from collections import defaultdict
from pathlib import Path

import numpy as np

from pso_mujoco.atomic import atomic_output
from pso_mujoco.provenance import versions_line

__all__ = ["CONFIG_COLUMNS", "METRICS", "best_so_far", "paired", "rows", "summary",
           "write_csv", "write_outputs"]

CONFIG_COLUMNS = ("key", "scenario", "object", "change_to", "sensors", "faults", "tuner",
                  "controller", "seed", "iterations", "particles", "plant", "mode",
                  "log_space", "reevaluate_best", "fixed_cycles", "plant_file")
#: Every metric of a run, with its unit (the table's columns, in order).
METRICS = {
    "final_ise": "N²·s, hold ISE of the measured cycle with the best parameters",
    "floor": "N²·s, the speed-limited floor of the final object",
    "final_ise_over_floor": "final_ise / floor",
    "final_settle_s": "s, settle time of the measured cycle (2 %)",
    "final_peak_N": "N, peak force of the measured cycle",
    "best_ise": "N²·s, the tuner's best at the end (nan: not tuned)",
    "best_iteration": "iteration the best was found at: the first at the final best ISE",
    "learning_peak_N": "N, peak load-cell reading over the learning cycles",
    "learning_max_error_N": "N, largest |error| over the learning cycles",
    "true_peak_N": "N, peak of the true load cell (fault runs; nan otherwise)",
    "bangbang_fraction": "share of force-mode time in bang-bang, learning",
    "trips": "force-limit trips in learning",
    "failures": "learning cycles that scored 0",
    "recoveries": "safe recoveries after failed cycles",
    "forgot_at": "iteration after the change at which memories were cleared",
    "cycles": "learning grip cycles run",
    "sim_s": "s of simulation",
    "winding_C": "°C, the winding after the measured cycle (nan: no motor heating)",
    "best": "the best parameters, name=value;...",
}


def rows(records: list[dict]) -> list[dict]:
    """One flat row per record (configuration, status, metrics, wall_s)."""
    out = []
    for record in records:
        c = record["config"]
        s = c["scenario"]
        row = {"key": record["key"], "scenario": s["name"], "object": s["object"],
               "change_to": s["change_to"] or "",
               "sensors": "realistic" if s["realistic_sensors"] else "ideal",
               "faults": ";".join(s["faults"]), "tuner": c["tuner"],
               "controller": c["controller"]["name"]}
        row.update({name: c[name] for name in CONFIG_COLUMNS if name in c and name not in row})
        row.setdefault("plant_file", "")  # the paper's plant (its runs' keys carry no file)
        row["status"], row["error"] = record["status"], record.get("error", "")
        metrics = record.get("metrics", {})
        for name in METRICS:
            row[name] = metrics.get(name, "" if name == "best" else math.nan)
        row["wall_s"] = record.get("wall_s", math.nan)
        out.append(row)
    return out


def _csv_text(table: list[dict]) -> str:
    buffer = io.StringIO()
    columns = list(CONFIG_COLUMNS) + ["status", "error"] + list(METRICS) + ["wall_s"]
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for row in table:
        writer.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
    return buffer.getvalue()


def write_csv(table: list[dict], path: Path) -> Path:
    with atomic_output(str(path)) as tmp:
        Path(tmp).write_text(_csv_text(table))
    return path


# --- statistics ----------------------------------------------------------------------------
def summary(values) -> dict:
    """n, median, q1, q3 over the values that are not nan (∞ counts: a failed cycle)."""
    v = np.asarray([x for x in values if x is not None and not math.isnan(x)], dtype=float)
    if v.size == 0:
        return {"n": 0, "median": math.nan, "q1": math.nan, "q3": math.nan}
    big = 1e300  # ∞ stands in as a huge number, so that interpolation between two stays ∞
    q = np.percentile(np.minimum(v, big), [25, 50, 75])
    q = np.where(q >= big / 10, math.inf, q)
    return {"n": int(v.size), "q1": float(q[0]), "median": float(q[1]), "q3": float(q[2])}


def num(x, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    if isinstance(x, float) and math.isinf(x):
        return "∞"
    return f"{x:.{digits}g}"


def fmt(values, digits: int = 3) -> str:
    """median (IQR q1–q3)."""
    s = summary(values)
    if s["n"] == 0:
        return "n/a"
    if s["n"] == 1:
        return num(s["median"], digits)
    return f"{num(s['median'], digits)} ({num(s['q1'], digits)}–{num(s['q3'], digits)})"


def paired(a: dict[int, float], b: dict[int, float]) -> dict:
    """B against A over the seeds both have finite: pairs, median B − A, B lower in how
    many, the Wilcoxon signed-rank p (two-sided; nan with no pair, 1 when all equal)."""
    seeds = sorted(s for s in set(a) & set(b) if math.isfinite(a[s]) and math.isfinite(b[s]))
    x = np.array([a[s] for s in seeds])
    y = np.array([b[s] for s in seeds])
    out = {"pairs": len(seeds), "median_diff": math.nan, "b_lower": int(np.sum(y < x)),
           "p": math.nan}
    if not seeds:
        return out
    out["median_diff"] = float(np.median(y - x))
    if np.all(y == x):
        out["p"] = 1.0
        return out
    from scipy.stats import wilcoxon

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            out["p"] = float(wilcoxon(y, x).pvalue)
        except ValueError:
            pass
    return out


def best_so_far(costs: list[float], change: int | None) -> np.ndarray:
    """Running minimum of the cycle costs, started again at cycle ``change`` (0-based)."""
    values = np.array(costs, dtype=float)
    out = np.empty_like(values)
    cut = len(values) if change is None else change
    for part in (slice(0, cut), slice(cut, len(values))):
        if values[part].size:
            out[part] = np.minimum.accumulate(values[part])
    return out


# --- the report ----------------------------------------------------------------------------
def _groups(table: list[dict], keys: tuple[str, ...]) -> dict[tuple, list[dict]]:
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for row in table:
        groups[tuple(row[k] for k in keys)].append(row)
    return groups


def _ok(rows_: list[dict]) -> list[dict]:
    return [r for r in rows_ if r["status"] == "ok"]


def results_table(table: list[dict]) -> list[str]:
    lines = ["| scenario | mode | controller | tuner | runs ok | final ISE (N²·s) | ISE / floor | "
             "tuner's best ISE | learning peak (N) | trips | failed cycles |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for (scenario, mode, controller, tuner), group in _groups(
            table, ("scenario", "mode", "controller", "tuner")).items():
        ok = _ok(group)
        lines.append(
            f"| {scenario} | {mode} | {controller} | {tuner} | {len(ok)}/{len(group)} | "
            f"{fmt([r['final_ise'] for r in ok])} | "
            f"{fmt([r['final_ise_over_floor'] for r in ok])} | "
            f"{fmt([r['best_ise'] for r in ok])} | {fmt([r['learning_peak_N'] for r in ok])} | "
            f"{sum(int(r['trips']) for r in ok)} | {sum(int(r['failures']) for r in ok)} |")
    return lines


def comparisons(table: list[dict], metric: str = "final_ise") -> list[str]:
    """Paired rows: each tuner against the first of its group, each tuned controller against
    the first tuned controller, on the same scenario, mode and seeds."""
    lines = [f"| scenario | mode | A | B | pairs | median B − A ({metric}) | B lower | "
             "Wilcoxon p |", "|---|---|---|---|---|---|---|---|"]
    ok = [r for r in _ok(table) if r["tuner"] != "none"]

    def values(rows_):
        return {int(r["seed"]): float(r[metric]) for r in rows_}

    found = False
    for axis, other in (("tuner", "controller"), ("controller", "tuner")):
        for (scenario, mode, fixed), group in _groups(ok, ("scenario", "mode", other)).items():
            by = _groups(group, (axis,))
            names = [name for (name,) in by]
            for name in names[1:]:
                test = paired(values(by[(names[0],)]), values(by[(name,)]))
                found = True
                lines.append(
                    f"| {scenario} | {mode} | {names[0]} ({fixed}) | {name} ({fixed}) | "
                    f"{test['pairs']} | {num(test['median_diff'])} | "
                    f"{test['b_lower']}/{test['pairs']} | {num(test['p'], 2)} |")
    return lines if found else ["(nothing to pair: one tuner and one tuned controller)"]


def failures(table: list[dict]) -> list[str]:
    failed = [r for r in table if r["status"] != "ok"]
    if not failed:
        return ["None."]
    lines = ["| key | scenario | controller | tuner | seed | error |", "|---|---|---|---|---|---|"]
    lines += [f"| {r['key']} | {r['scenario']} | {r['controller']} | {r['tuner']} | {r['seed']} "
              f"| {r['error'].replace('|', '/')} |" for r in failed]
    return lines


def markdown(result, table: list[dict], *, command: str, figures: dict[str, str]) -> str:
    study = result.study
    lines = [f"# Study: {study.name}", ""]
    if study.description:
        lines += [study.description, ""]
    lines += [f"- Runs: {len(table)} ({result.reused} reused, {result.ran} run now, "
              f"{result.failed} failed); this session's wall time {result.wall:.0f} s"]
    if command:
        lines.append(f"- Command: `{command}`")
    from pso_mujoco.studies.engine import load_sessions  # the runner writes this page

    lines.append(f"- Versions: {versions_line(load_sessions(result.out))}")
    for index, grid in enumerate(study.grids):
        lines.append(f"- Grid {index + 1}: scenarios {', '.join(grid.scenarios)}; tuners "
                     f"{', '.join(grid.tuners) or 'none'}; controllers "
                     f"{', '.join(grid.controller_names)}; seeds {len(grid.seeds)}; "
                     f"{grid.particles} particles × {grid.iterations} iterations; "
                     f"{grid.plant} plant" + (f" from `{grid.plant_file}`" if grid.plant_file
                                              else "") + f", {grid.mode} mode")
    lines += ["", "The table is `results.csv` (one row per run); medians with the interquartile "
              "range in brackets, over seeds.", "", "## Results", ""]
    lines += results_table(table)
    lines += ["", "## Paired comparisons over seeds", "",
              "Same scenario, mode and seed (the same plant noise and faults); B − A < 0: B "
              "did better.", ""]
    lines += comparisons(table)
    lines += ["", "## Failed runs", ""] + failures(table)
    if figures:
        lines += ["", "## Figures", ""]
        lines += [f"![{name}]({path})" for name, path in figures.items()]
    return "\n".join(lines) + "\n"


# --- figures -------------------------------------------------------------------------------
def plot_learning(records: list[dict], path: Path) -> bool:
    tuned = [r for r in records if r["status"] == "ok" and r["config"]["tuner"] != "none"
             and r.get("costs")]
    if not tuned:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenarios = list(dict.fromkeys(r["config"]["scenario"]["name"] for r in tuned))
    cols = min(3, len(scenarios))
    rows_ = math.ceil(len(scenarios) / cols)
    fig, axes = plt.subplots(rows_, cols, figsize=(4.6 * cols, 3.4 * rows_), squeeze=False)
    for ax, scenario in zip(axes.flat, scenarios, strict=False):
        lines = defaultdict(list)
        for r in tuned:
            c = r["config"]
            if c["scenario"]["name"] == scenario:
                lines[(c["tuner"], c["controller"]["name"], c["mode"])].append(
                    best_so_far(r["costs"], r.get("change_cycle")))
        for (tuner, controller, mode), curves in lines.items():
            size = min(len(c) for c in curves)
            stack = np.array([c[:size] for c in curves])
            stack = np.where(np.isfinite(stack), stack, np.nan)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                q1, med, q3 = np.nanpercentile(stack, [25, 50, 75], axis=0)
            x = np.arange(1, size + 1)
            label = tuner if controller == "hybrid" else f"{tuner} ({controller})"
            label += "" if mode == "online" else f", {mode}"
            (line,) = ax.plot(x, med, label=label, lw=1.4)
            ax.fill_between(x, q1, q3, color=line.get_color(), alpha=0.15, lw=0)
        ax.set_yscale("log")
        ax.set_title(scenario, fontsize=10)
        ax.set_xlabel("grip cycles")
        ax.set_ylabel("best hold ISE so far (N²·s)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(scenarios):]:
        ax.set_visible(False)
    fig.tight_layout()
    _save(fig, path)
    return True


def plot_floor(table: list[dict], path: Path) -> bool:
    ok = [r for r in _ok(table) if r["mode"] == "online" and not r["change_to"]
          and not r["faults"] and r["sensors"] == "ideal"]
    if not ok:
        return False
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    objects = list(dict.fromkeys(r["object"] for r in ok))
    controllers = list(dict.fromkeys(r["controller"] for r in ok))
    fig, ax = plt.subplots(figsize=(1.6 + 1.4 * len(objects), 3.6))
    width = 0.8 / len(controllers)
    for j, name in enumerate(controllers):
        for i, obj in enumerate(objects):
            values = [r["final_ise_over_floor"] for r in ok
                      if r["object"] == obj and r["controller"] == name]
            s = summary(values)
            if s["n"] == 0 or not math.isfinite(s["median"]):
                continue
            x = i - 0.4 + width * (j + 0.5)
            ax.errorbar([x], [s["median"]], yerr=[[s["median"] - s["q1"]],
                                                  [max(s["q3"] - s["median"], 0.0)]],
                        fmt="o", color=f"C{j}", capsize=3, label=name if i == 0 else None)
    ax.axhline(1.0, color="k", lw=0.8, ls="--")
    ax.set_xticks(range(len(objects)), objects)
    ax.set_yscale("log")
    ax.set_ylabel("final ISE / speed-limited floor")
    ax.grid(alpha=0.3, which="both", axis="y")
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(fig, path)
    return True


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter, NullFormatter

    plain = FuncFormatter(lambda value, _: f"{value:g}")  # plain tick labels on log axes too
    for ax in fig.axes:
        if ax.get_yscale() == "log":
            ax.yaxis.set_major_formatter(plain)
            ax.yaxis.set_minor_formatter(NullFormatter())
    with atomic_output(str(path)) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)


def write_outputs(result, *, command: str = "") -> dict[str, Path]:
    """results.csv, learning.png, floor.png and report.md in ``result.out``."""
    out = Path(result.out)
    table = rows(result.records)
    files = {"table": write_csv(table, out / "results.csv")}
    figures = {}
    if plot_learning(result.records, out / "learning.png"):
        files["learning"] = out / "learning.png"
        figures["learning curves per tuner, in grip cycles"] = "learning.png"
    if plot_floor(table, out / "floor.png"):
        files["floor"] = out / "floor.png"
        figures["ISE against the floor per controller and object"] = "floor.png"
    report = out / "report.md"
    with atomic_output(str(report)) as tmp:
        Path(tmp).write_text(markdown(result, table, command=command, figures=figures))
    files["report"] = report
    return files
