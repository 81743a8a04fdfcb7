"""The main job's outputs: the summary (the JSON contract), the figure, the trace CSV and
the video of a :class:`~pso_mujoco.job.JobResult` (and of a compare run).

:func:`write_outputs` writes each atomically (temp file, then rename), the summary and
figure before the video so that a rendering failure loses nothing already computed.
Imports nothing of the job at run time (its types only), so the job imports this module.
"""
from __future__ import annotations

import json
import math
import os
from typing import TYPE_CHECKING

import numpy as np

from pso_mujoco.atomic import atomic_output
from pso_mujoco.control import ControllerConfig
from pso_mujoco.control.cycle import Phase
from pso_mujoco.control.types import Params
from pso_mujoco.evaluate.metrics import best_iteration
from pso_mujoco.model.params import (
    IDEAL_SCREW,
    ObjectParams,
)
from pso_mujoco.model.plantfile import PlantSpec
from pso_mujoco.provenance import versions

if TYPE_CHECKING:  # the types only: the job imports this module
    from pso_mujoco.job import CompareResult, FinalGrip, JobConfig, JobResult

__all__ = [
    "PHASE_LABELS",
    "best_dict",
    "compare_line",
    "compare_summary",
    "phase_labels",
    "render_final_grip",
    "summary",
    "write_compare_figure",
    "write_compare_outputs",
    "write_figure",
    "write_json_atomic",
    "write_outputs",
    "write_trace_csv",
]


def best_dict(params: Params, space) -> dict[str, float]:
    """A law's parameters by name: {m, b, k} for the impedance law."""
    return dict(zip(space.names, params.as_tuple(), strict=True))


def _units(params: Params, config: JobConfig) -> list[tuple[str, float, str]]:
    """(name, value, unit) of each of the law's parameters."""
    space = config.resolved_controller.law.parameters
    return list(zip(space.names, params.as_tuple(), space.units, strict=True))


def _params_panel(params: Params, config: JobConfig) -> str:
    """The video panel's parameter lines: two a line ("m 0.01 kg   b 15.4 N·s/m")."""
    items = [f"{name} {value:.3g} {unit}" for name, value, unit in _units(params, config)]
    return "\n".join("   ".join(items[i:i + 2]) for i in range(0, len(items), 2))


# --- outputs ---------------------------------------------------------------------------------
def summary(result: JobResult, *, video: str | None, figure: str | None,
            trace: str | None = None) -> dict:
    """The summary JSON contract (README, "grip.py"). Iterations are numbered from 1."""
    config = result.config
    obj = config.resolved_object
    best_ise = [r.best_cost for r in result.reports]
    return {
        "object": config.label,
        "stiffness_N_per_m": _finite_or_none(obj.stiffness),
        "force_command_N": config.force,
        "controller": config.controller_name,
        "motor": config.motor,
        "motor_code": result.motor_code,
        "contact": result.contact,
        "control_code": result.control_code,
        "seed": config.seed,
        "particles": config.particles if result.reports else 0,
        "iterations": len(result.reports),  # 0: a fixed controller runs no tuning
        # the tuner the job ran (TUNERS' name) and its search space; null: no tuning
        "tuner": ({"name": config.tuner, "log_space": config.log_space} if result.reports
                  else None),
        "change": (None if config.change_to is None else
                   {"to": config.change_to, "at_iteration": config.change_at,
                    "stiffness_N_per_m": _finite_or_none(config.resolved_change.stiffness),
                    "adaptive": config.adapt}),
        "best": best_dict(result.best, config.resolved_controller.law.parameters),
        "best_iteration": best_iteration(best_ise),
        "best_ise_per_iteration": [_finite_or_none(v) for v in best_ise],
        "final": {"object": config.final_object.name,
                  "stiffness_N_per_m": _finite_or_none(config.final_object.stiffness),
                  **result.final.metrics(config.force),
                  "load_cell_glitches": result.final.result.glitches},
        "learning": {"peak_force_N": result.learning_peak_force,
                     "bangbang_fraction": result.learning_bangbang_fraction,
                     "force_limit_trips": result.learning_trips,
                     "load_cell_glitches": result.learning_glitches},
        "sim_time_s": result.sim_time,
        "wall_time_s": result.wall_time,
        "realtime_factor": result.sim_time / result.wall_time,
        "video": video,
        "figure": figure,
        "trace": trace,
        "faults": result.faults,
        "recoveries": result.recoveries,
        "true_peak_force_N": result.true_peak_force,
        "versions": versions(),
        **({} if config.plant is None
           else {"plant": _plant_summary(config.resolved_plant, result.screw_code)}),
    }


def _plant_summary(spec: PlantSpec, screw_code: str | None) -> dict:
    """The summary's ``plant`` (only with a plant): its file, step, servo gains and the
    hardware realism it turns on (null where off; ``screw_code``: which code ran the
    screw's friction, where it has any)."""
    servo = ControllerConfig.for_spec(spec)
    screw = None
    if spec.screw != IDEAL_SCREW:
        screw = {"coulomb_friction_N": spec.screw.coulomb_friction,
                 "viscous_friction_N_s_per_m": spec.screw.viscous_friction,
                 "forward_efficiency": spec.screw.forward_efficiency,
                 "back_efficiency": spec.screw.back_efficiency,
                 "self_locking": spec.screw.self_locking, "backlash_m": spec.screw.backlash,
                 "code": screw_code}
    thermal = None if spec.thermal is None else {
        "thermal_resistance_K_per_W": spec.thermal.thermal_resistance,
        "thermal_capacitance_J_per_K": spec.thermal.thermal_capacitance,
        "temperature_coefficient_per_K": spec.thermal.temperature_coefficient,
        "ambient_temperature_C": spec.thermal.ambient_temperature}
    return {"file": spec.source or None, "timestep_s": spec.sim.timestep,
            "servo_kp_V_per_rad": servo.kp, "servo_kd_V_s_per_rad": servo.kd,
            "current_limit_A": None if spec.current_limit is None
            else spec.current_limit.current,
            "thermal": thermal, "screw": screw}


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def write_json_atomic(path: str, data: dict) -> None:
    with atomic_output(path) as tmp, open(tmp, "w") as handle:
        json.dump(data, handle, indent=2)
        handle.write("\n")


#: What the CSV and the video panel call each tick (README, "grip.py").
PHASE_LABELS = ("opening", "closing", "holding")


def phase_labels(final: FinalGrip) -> list[str]:
    """One label per tick: opening (the servo opens the jaw), closing (bang-bang until the
    band), then in the hold "impedance" (the law in the band) or "bang-bang" (outside it)."""
    labels = []
    for phase, in_band in zip(final.phase, final.in_band, strict=True):
        if phase == Phase.OPENING:
            labels.append("opening")
        elif phase == Phase.CLOSING:
            labels.append("closing")
        else:
            labels.append("impedance" if in_band else "bang-bang")
    return labels


def write_trace_csv(path: str, result: JobResult) -> None:
    """The final grip, one row per control tick, to replot (README, "grip.py")."""
    final = result.final
    columns = (("time_s", final.t), ("force_N", final.force), ("command_N", final.command),
               ("voltage_V", final.voltage), ("current_A", final.current),
               ("travel_m", final.travel))
    labels = phase_labels(final)
    with atomic_output(path) as tmp, open(tmp, "w") as handle:
        handle.write(",".join([name for name, _ in columns] + ["phase"]) + "\n")
        for i, label in enumerate(labels):
            handle.write(",".join([repr(float(values[i])) for _, values in columns] + [label])
                         + "\n")


def _plain_ticks(axes) -> None:
    """Tick labels as plain numbers (0.5, not 5×10⁻¹; no offsets), linear or log axes."""
    from matplotlib.ticker import FuncFormatter

    plain = FuncFormatter(lambda value, _: f"{value:g}")
    for axis in (axes.xaxis, axes.yaxis):
        if axis.get_scale() == "log":
            axis.set_major_formatter(plain)
            axis.set_minor_formatter(plain)
        else:
            formatter = axis.get_major_formatter()
            if hasattr(formatter, "set_useOffset"):
                formatter.set_useOffset(False)
                formatter.set_scientific(False)


def _draw_grip(axes, final: FinalGrip, *, color: str, label: str, shade: bool,
               style: str = "-", zorder: float = 2.0) -> None:
    """Force and command from the close command on (t = 0), bang-bang shaded."""
    from pso_mujoco.render import _shade_bangbang

    keep = final.t >= final.close_start
    t = final.t[keep] - final.close_start
    if shade:
        _shade_bangbang(axes, t, final.in_band[keep])
        axes.axvspan(0, 0, color="tab:orange", alpha=0.15, label="bang-bang")
        axes.plot(t, final.command[keep], "--", color="0.3", lw=1, label="command")
    axes.plot(t, final.force[keep], style, color=color, lw=1.4, label=label, zorder=zorder)
    axes.set(xlabel="time from the close command (s)", ylabel="force (N)")
    _plain_ticks(axes)


def _object_text(obj: ObjectParams) -> str:
    if obj.kind == "sls":  # viscoelastic: instantaneous -> long-term stiffness
        return (f"{obj.name} ({obj.instantaneous_stiffness:g} → {obj.stiffness:g} N/m, "
                f"τ {obj.relaxation_time:g} s)")
    return obj.name if math.isnan(obj.stiffness) else f"{obj.name} ({obj.stiffness:g} N/m)"


def write_figure(path: str, result: JobResult) -> None:
    """The final grip (from the close command on, bang-bang shaded) and the learning."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    final, config = result.final, result.config
    figure = Figure(figsize=(10, 4), dpi=110)
    left, right = figure.subplots(1, 2, gridspec_kw={"width_ratios": [1.6, 1]})
    _draw_grip(left, final, color="tab:red", label="load cell", shade=True)
    b = final.params
    where = _object_text(config.final_object)
    if config.change_to is not None:
        where += f", after {config.resolved_object.name} → {config.change_to}"
    values = ", ".join(f"{name}={value:.3g} {unit}" for name, value, unit in _units(b, config))
    left.set_title(f"final grip on {where}\n{values}", fontsize=9)
    left.legend(loc="lower right", fontsize=8)
    best = [r.best_cost for r in result.reports]
    if best:
        iterations = np.arange(1, len(best) + 1)
        right.semilogy(iterations, best, "o-", color="tab:blue")
        right.set_xticks(iterations if len(best) <= 15 else iterations[::2])
        if config.change_at is not None:
            right.axvline(config.change_at - 0.5, color="0.5", ls=":",
                          label=f"→ {config.change_to} before iteration {config.change_at}")
            right.legend(fontsize=8)
        right.set(xlabel="PSO iteration", ylabel="best ISE (N²·s)",
                  title=f"{config.controller_name} learning, {config.particles} particles")
        right.grid(True, which="both", alpha=0.3)
        _plain_ticks(right)
    else:
        right.axis("off")
        right.text(0.5, 0.5, f"{config.controller_name}: no tuning\n(m, b, k) given", ha="center",
                   va="center", fontsize=11)
    figure.tight_layout()
    with atomic_output(path) as tmp:
        figure.savefig(tmp, format="png")


def render_final_grip(result: JobResult, *, width: int, height: int,
                      camera: str = "overview") -> list[np.ndarray]:
    """Frames (height × width) of the final grip: the scene, and a live force panel in
    the right third; the screw turns."""
    import mujoco

    from pso_mujoco.model.plant import NAMES, screw_quaternion
    from pso_mujoco.render import ForcePanel, offscreen_renderer

    model, final = result.model, result.final
    data = mujoco.MjData(model)
    screw = int(model.body_mocapid[model.body(NAMES.screw).id])
    gear = float(model.actuator_gear[model.actuator(NAMES.motor).id, 0])
    carriage = int(model.joint(NAMES.carriage).qposadr[0])
    panel_width = width // 3
    t0 = final.t[0]
    title = _object_text(result.config.final_object)
    panel = ForcePanel(width=panel_width, height=height, t=final.t - t0, force=final.force,
                       command=final.command, in_band=final.in_band | (final.command <= 0),
                       title=title, phase=phase_labels(final),
                       params=_params_panel(final.params, result.config))
    frames = []
    with offscreen_renderer(model, width=width - panel_width, height=height) as renderer:
        for time_s, qpos in zip(final.frame_times, final.frame_qpos, strict=True):
            data.qpos[:] = qpos
            data.mocap_quat[screw] = screw_quaternion(gear * qpos[carriage])
            mujoco.mj_fwdPosition(model, data)  # poses, tendons, flex: all a frame needs
            renderer.update_scene(data, camera=camera)
            scene = renderer.render()
            frames.append(np.concatenate([scene, panel.draw(time_s - t0)], axis=1))
    return frames


def write_outputs(result: JobResult, *, out_dir: str, summary_path: str | None = None,
                  video: bool = True, width: int = 640, height: int = 360, fps: int = 30,
                  camera: str = "overview") -> dict:
    """Figure, trace and summary first, then the video (and the summary again with its
    path). Creates ``out_dir``.

    Returns the summary. A rendering error propagates, after the summary and the
    figure are on disk.
    """
    from pso_mujoco.render import write_video

    os.makedirs(out_dir, exist_ok=True)
    name = result.config.name
    figure = os.path.join(out_dir, f"{name}.png")
    trace = os.path.join(out_dir, f"{name}.csv")
    summary_path = summary_path or os.path.join(out_dir, f"{name}.json")
    write_figure(figure, result)
    write_trace_csv(trace, result)
    data = summary(result, video=None, figure=figure, trace=trace)
    write_json_atomic(summary_path, data)
    if video:
        path = os.path.join(out_dir, f"{name}.mp4")
        frames = render_final_grip(result, width=width, height=height, camera=camera)
        write_video(path, frames, fps=fps)
        data["video"] = path
        write_json_atomic(summary_path, data)
    return data


def write_compare_figure(path: str, result: CompareResult) -> None:
    """Both final grips after the change, and both ISEs per iteration against the floor."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    config = result.adaptive.config
    figure = Figure(figsize=(10, 4.8), dpi=110)
    left, right = figure.subplots(1, 2, gridspec_kw={"width_ratios": [1.4, 1]})
    # The frozen run first and dashed, the adaptive on top and solid: where the two coincide
    # (the speed limit on soft) both stay visible.
    _draw_grip(left, result.frozen.final, color="tab:red", label="non-adaptive (frozen)",
               shade=False, style="--", zorder=2)
    _draw_grip(left, result.adaptive.final, color="tab:blue", label="adaptive", shade=False,
               zorder=3)
    left.axhline(config.force, ls=":", color="0.3", lw=1, label="command")
    left.set_title(f"final grip on {_object_text(config.final_object)}, after "
                   f"{config.resolved_object.name} → {config.change_to}", fontsize=9)
    # Legends below the axes: they cover no data.
    left.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3, fontsize=8,
                frameon=False)
    iterations = np.arange(1, config.iterations + 1)
    for run, color, label, style, zorder in (
            (result.frozen, "tab:red", "non-adaptive: frozen best's ISE", "s--", 2),
            (result.adaptive, "tab:blue", "adaptive: best ISE", "o-", 3)):
        right.semilogy(iterations, [r.best_cost for r in run.reports], style, ms=4,
                       color=color, label=label, zorder=zorder)
    right.axhline(result.floor, color="k", lw=1, ls="-.",
                  label=f"speed-limited floor {result.floor:.3g} N²·s")
    right.axvline(config.change_at - 0.5, color="0.5", ls=":")
    right.set_xticks(iterations if len(iterations) <= 15 else iterations[::2])
    right.set(xlabel="PSO iteration", ylabel="hold ISE (N²·s)",
              title=f"→ {config.change_to} before iteration {config.change_at}")
    right.grid(True, which="both", alpha=0.3)
    _plain_ticks(right)
    right.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=1, fontsize=7,
                 frameon=False)
    figure.text(0.5, 0.005, compare_line(result), ha="center", va="bottom", fontsize=8)
    figure.tight_layout(rect=(0, 0.05, 1, 1))
    with atomic_output(path) as tmp:
        figure.savefig(tmp, format="png")


def _final_ise(run: JobResult) -> float:
    return run.final.metrics(run.config.force)["ise"]


def compare_line(result: CompareResult) -> str:
    """The headline the figure and the console both print: each final grip's ISE against the
    floor, rounded alike (the figure once quoted the tuner's remembered best, the console
    the final grip: 1.13× against 1.14×), and what a small gap means."""
    adaptive, frozen = _final_ise(result.adaptive), _final_ise(result.frozen)
    line = (f"final grip: adaptive {adaptive:.4g} N²·s ({adaptive / result.floor:.2f}× the "
            f"floor), non-adaptive {frozen:.4g} N²·s ({frozen / result.floor:.2f}×)")
    if math.isfinite(adaptive) and math.isfinite(frozen) and adaptive > 0.9 * frozen:
        line += ": little gap, the jaw's top speed bounds how fast the force can build"
    return line


def compare_summary(result: CompareResult, *, figure: str, video: str | None) -> dict:
    runs = {}
    for key, run in (("adaptive", result.adaptive), ("non_adaptive", result.frozen)):
        data = summary(run, video=None, figure="")
        runs[key] = {name: data[name] for name in ("best", "best_ise_per_iteration", "final",
                                                   "learning")}
    return {"object": result.adaptive.config.label, "change": summary(
        result.adaptive, video=None, figure="")["change"], "seed": result.adaptive.config.seed,
        "speed_limited_floor_N2s": result.floor, **runs, "figure": figure, "video": video,
        "video_frames": None, "versions": versions()}


def write_compare_outputs(result: CompareResult, *, out_dir: str, video: bool = True,
                          width: int = 640, height: int = 360, fps: int = 30,
                          camera: str = "overview") -> dict:
    """``<name>-compare.png``, ``.json``, a side-by-side ``.mp4`` (adaptive left, both on
    one clock from the close command) and its per-frame ``-frames.csv``."""
    from pso_mujoco.compare_video import (
        ADAPTIVE_COLOUR,
        FROZEN_COLOUR,
        CompareSide,
        write_compare_video,
    )

    os.makedirs(out_dir, exist_ok=True)
    stem = os.path.join(out_dir, result.name)
    figure = f"{stem}.png"
    write_compare_figure(figure, result)
    data = compare_summary(result, figure=figure, video=None)
    write_json_atomic(f"{stem}.json", data)
    if video:
        config = result.adaptive.config
        sides = [CompareSide(label=label, colour=colour, model=run.model, final=run.final,
                             phases=phase_labels(run.final),
                             params=_params_panel(run.final.params, config).replace("\n", "   "))
                 for label, colour, run in (("adaptive", ADAPTIVE_COLOUR, result.adaptive),
                                            ("non-adaptive (frozen)", FROZEN_COLOUR,
                                             result.frozen))]
        title = (f"final grip on {_object_text(config.final_object)}, after "
                 f"{config.resolved_object.name} → {config.change_to} before iteration "
                 f"{config.change_at}; same seed, same camera")
        write_compare_video(f"{stem}.mp4", sides, frames_csv=f"{stem}-frames.csv",
                            width=width, height=height, fps=fps, camera=camera, title=title,
                            force_command=config.force, floor=result.floor)
        data["video"] = f"{stem}.mp4"
        data["video_frames"] = f"{stem}-frames.csv"
        write_json_atomic(f"{stem}.json", data)
    return data
