"""The side-by-side video of ``--compare``: adaptive and frozen on one clock.

Both final grips are shown at the same time from their close command (the grip cycle's
force step, t = 0 in each half), so the halves are in the same phase of the cycle in every
frame: the close command falls on the same frame in both. Each half has a label strip
(which run, the clock, the live load cell and force error, the phase, the hold ISE so far
against the speed-limited floor, the tuned parameters) over its scene, from the same
camera. One chart below both draws the two load cells against the command, and the two
hold ISEs so far against the floor, up to the present time. A CSV beside the video
records, per frame, the simulated time and readout each half shows (so a test reads the
clock back without reading pixels).

Every text is fitted to its box (the font shrinks until it fits): nothing is clipped at a
half's edge, whatever the size.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pso_mujoco.atomic import atomic_output
from pso_mujoco.render import PHASE_COLOURS, offscreen_renderer, write_video

__all__ = ["CompareLayout", "CompareSide", "compare_frames", "hold_ise_so_far",
           "write_compare_video"]

#: RGB of each half's label and trace: matplotlib's tab:blue and tab:red, as the figure's.
ADAPTIVE_COLOUR = (31, 119, 180)
FROZEN_COLOUR = (214, 39, 40)
_STRIP = (255, 255, 255)  # the label strips' background
_TEXT = (60, 60, 60)


@dataclass(frozen=True)
class CompareSide:
    """One half: a run's final grip and what its label says.

    ``final`` is the job's ``FinalGrip`` (per tick ``t`` s, ``force`` N, ``command`` N,
    ``phase`` (the cycle's Phase), ``in_band``; ``frame_times`` s and ``frame_qpos`` for
    the scene; ``close_start`` s; ``result.ise`` N²·s, the hold ISE).
    """

    label: str  # "adaptive", "non-adaptive (frozen)"
    colour: tuple[int, int, int]  # RGB of the label and the chart's trace
    model: object  # the run's compiled MjModel
    final: object  # the run's FinalGrip
    phases: Sequence[str]  # one render.PHASES label per tick
    params: str  # the law's parameters with units, one line


@dataclass(frozen=True)
class CompareLayout:
    """Where everything sits in a width × height frame (pixels, rows from the top).

    Boxes are (top, bottom, left, right), bottom and right exclusive, relative to a half
    (add ``half`` to the columns for the right half) except ``header`` and ``chart``.
    """

    width: int
    height: int
    half: int  # px, the left half's width (the right one starts here)
    scale: float  # 1 at 640 × 360
    header: tuple[int, int, int, int]
    strip: tuple[int, int, int, int]  # the label strip
    label: tuple[int, int, int, int]  # the run's name
    stamp: tuple[int, int, int, int]  # "t = +0.53 s"
    badge_at: tuple[int, int, int]  # px, the phase badge's top, height and left padding
    badge: tuple[int, int, int, int]  # a probe in the badge's left padding (its colour)
    scene: tuple[int, int, int, int]
    chart: tuple[int, int, int, int]
    pad: int  # px of margin kept free of text at each half's edges

    @classmethod
    def for_size(cls, width: int, height: int) -> CompareLayout:
        if width < 320 or height < 180:
            raise ValueError(f"compare video: width × height must be at least 320 × 180, got "
                             f"{width} × {height}")
        s = min(width / 640, height / 360)
        half = width // 2
        header_h = int(round(18 * s))
        strip_h = int(round(66 * s))
        chart_h = int(round(118 * s))
        scene_top = header_h + strip_h
        scene_h = height - scene_top - chart_h
        pad = max(int(round(6 * s)), 3)
        line = int(round(16 * s))
        top = header_h + int(round(2 * s))
        badge_y, badge_x = top + line, half - pad - int(round(78 * s))
        badge_h, badge_pad = max(int(round(15 * s)), 11), max(int(round(8 * s)), 6)
        return cls(
            width=width, height=height, half=half, scale=s,
            header=(0, header_h, 0, width),
            strip=(header_h, scene_top, 0, half),
            label=(top, top + line, pad, half // 2),
            stamp=(top, top + line, half - pad - int(round(92 * s)), half - pad),
            badge_at=(badge_y, badge_h, badge_pad),
            badge=(badge_y + badge_h // 2 - 2, badge_y + badge_h // 2 + 2, badge_x + 1,
                   badge_x + badge_pad - 2),
            scene=(scene_top, scene_top + scene_h, 0, half),
            chart=(height - chart_h, height, 0, width),
            pad=pad)


def hold_ise_so_far(final) -> np.ndarray:
    """N²·s per tick: the hold ISE accumulated up to that tick, as the grip cycle scores it.

    The cycle scores a tick's error under the phase it was in before the tick advanced
    it; the trace records the phase after. So tick i counts when tick i - 1 was HOLDING,
    and the last value is ``final.result.ise``.
    """
    from pso_mujoco.control.cycle import Phase

    t = np.asarray(final.t, dtype=float)
    error = np.asarray(final.command, dtype=float) - np.asarray(final.force, dtype=float)
    holding = np.zeros(len(t), dtype=bool)
    holding[1:] = np.asarray(final.phase)[:-1] == int(Phase.HOLDING)
    step = np.diff(t, prepend=t[0])
    return np.cumsum(np.where(holding, error * error * step, 0.0))


class _Chart:
    """Both load cells against the command (left) and both hold ISEs so far against the
    speed-limited floor (right), on the time from the close command, drawn up to the
    present (the ForcePanel's trick: two matplotlib images, columns copied per frame)."""

    def __init__(self, sides: Sequence[CompareSide], ise: Sequence[np.ndarray], *,
                 width: int, height: int, span: tuple[float, float], force_command: float,
                 floor: float, scale: float) -> None:
        import matplotlib

        matplotlib.use("Agg")
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        dpi = 100
        figure = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
        canvas = FigureCanvasAgg(figure)
        s = scale
        bottom, top = 30 * s / height, 1.0 - 20 * s / height
        force_ax = figure.add_axes((0.075, bottom, 0.545, top - bottom))
        ise_ax = figure.add_axes((0.715, bottom, 0.265, top - bottom))
        t0, t1 = span
        peak = max(float(np.nanmax(side.final.force)) for side in sides)
        force_ax.set_ylim(0.0, max(peak, force_command) * 1.15 + 0.5)
        force_ax.set_ylabel("force (N)", fontsize=7.5 * s, labelpad=1)
        ise_ax.set_ylim(0.0, max(float(values[-1]) for values in ise) * 1.15)
        ise_ax.set_ylabel("hold ISE (N²·s)", fontsize=7.5 * s, labelpad=1)
        for ax in (force_ax, ise_ax):
            ax.set_xlim(t0, t1)
            ax.tick_params(labelsize=7 * s, pad=1.5)
            ax.grid(True, alpha=0.25, lw=0.5)
            ax.yaxis.get_offset_text().set_fontsize(6.5 * s)
        force_ax.set_xlabel("time from the close command (s)", fontsize=7.5 * s, labelpad=1)
        ise_ax.set_xlabel("time (s)", fontsize=7.5 * s, labelpad=1)
        styles = [dict(color=np.array(side.colour) / 255, ls="-" if index == 0 else "--")
                  for index, side in enumerate(sides)]
        lines = [matplotlib.lines.Line2D([], [], lw=1.5, label=side.label, **style)
                 for side, style in zip(sides, styles, strict=True)]
        lines.append(matplotlib.lines.Line2D([], [], color="0.3", lw=1.0, ls=":",
                                             label=f"command {force_command:g} N"))
        lines.append(matplotlib.lines.Line2D([], [], color="k", lw=1.0, ls="-.",
                                             label=f"speed-limited floor {floor:.3g} N²·s"))
        figure.legend(handles=lines, loc="upper center", ncol=4, fontsize=7 * s,
                      frameon=False, handlelength=1.8, columnspacing=1.2,
                      borderaxespad=0.1)
        # The floor and the command are there from the first frame: the yardsticks.
        force_ax.axhline(force_command, color="0.3", lw=1.0, ls=":")
        ise_ax.axhline(floor, color="k", lw=1.0, ls="-.")
        canvas.draw()
        self._background = np.asarray(canvas.buffer_rgba())[..., :3].copy()
        force_ax.axvline(0.0, color="0.6", lw=0.8)
        for side, values, style in zip(sides, ise, styles, strict=True):
            time = np.asarray(side.final.t) - side.final.close_start
            force_ax.plot(time, side.final.force, lw=1.4, **style)
            ise_ax.plot(time, values, lw=1.4, **style)
        canvas.draw()
        self._full = np.asarray(canvas.buffer_rgba())[..., :3].copy()
        self._areas = []  # per axes: plot rows, (first, last) columns, time -> column map
        for ax in (force_ax, ise_ax):
            (x0, y0), (x1, y1) = ax.transData.transform([(t0, ax.get_ylim()[0]),
                                                         (t1, ax.get_ylim()[1])])
            self._areas.append((slice(int(np.ceil(height - y1)) + 1, int(np.floor(height - y0))),
                                (int(np.ceil(x0)) + 1, int(np.floor(x1))),
                                (float(x0), float(x1), t0, t1)))

    def draw(self, time: float) -> np.ndarray:
        image = self._background.copy()
        for rows, (first, last), (x0, x1, t0, t1) in self._areas:
            column = int(round(x0 + (x1 - x0) * (time - t0) / max(t1 - t0, 1e-12)))
            shown = min(max(column, first), last)
            if column >= first:
                image[rows, first:shown + 1] = self._full[rows, first:shown + 1]
            if first <= column <= last:
                image[rows, column] = (128, 128, 128)
        return image


def _font(size: float, bold: bool):
    from matplotlib import font_manager
    from PIL import ImageFont

    try:
        path = font_manager.findfont(font_manager.FontProperties(
            family="DejaVu Sans", weight="bold" if bold else "normal"))
        return ImageFont.truetype(path, max(int(round(size)), 6))
    except OSError:
        return ImageFont.load_default()


class _Writer:
    """Pillow text that always fits its width: the font shrinks until it does."""

    def __init__(self, pen) -> None:
        self._pen = pen
        self._cache: dict[tuple[int, bool], object] = {}

    def font(self, size: float, bold: bool = False):
        key = (max(int(round(size)), 6), bold)
        if key not in self._cache:
            self._cache[key] = _font(*key)
        return self._cache[key]

    def fitted(self, text: str, size: float, width: float, bold: bool = False):
        for trial in range(int(round(size)), 5, -1):
            font = self.font(trial, bold)
            if self._pen.textlength(text, font=font) <= width:
                return font
        return self.font(6, bold)

    def text(self, xy, text: str, *, size: float, width: float, bold: bool = False,
             fill=_TEXT, anchor: str = "la") -> tuple[int, int, int, int]:
        font = self.fitted(text, size, width, bold)
        while len(text) > 1 and self._pen.textlength(text, font=font) > width:
            text = text[:-2] + "…"  # too long even at the smallest size: cut, not clipped
        self._pen.text(xy, text, font=font, fill=fill, anchor=anchor)
        return self._pen.textbbox(xy, text, font=font, anchor=anchor)


def _pose(model, data, qpos, screw: int, carriage: int, gear: float) -> None:
    import mujoco

    from pso_mujoco.model.plant import screw_quaternion

    data.qpos[:] = qpos
    if screw >= 0:
        data.mocap_quat[screw] = screw_quaternion(gear * qpos[carriage])
    mujoco.mj_fwdPosition(model, data)  # poses, tendons, flex: all a frame needs


def _qpos_at(final, model, time: float) -> np.ndarray:
    """The recorded joint positions at ``time`` (s, simulated): interpolated between the
    recorded frames where every joint is scalar (nq == nv), else the nearest frame."""
    times = np.asarray(final.frame_times, dtype=float)
    qpos = np.asarray(final.frame_qpos, dtype=float)
    if model.nq == model.nv:
        return np.array([np.interp(time, times, qpos[:, i]) for i in range(qpos.shape[1])])
    return qpos[int(np.argmin(np.abs(times - time)))]


def compare_frames(sides: Sequence[CompareSide], *, width: int, height: int, fps: int,
                   camera: str, title: str, force_command: float,
                   floor: float) -> tuple[list[np.ndarray], list[dict]]:
    """The frames (height × width RGB uint8) and, per frame, what each half shows.

    Frame k is at time k / fps from the close command in both halves, from the later of
    the two grips' starts to the earlier of their ends. ``floor``: N²·s, the
    speed-limited least hold ISE the labels compare with.
    """
    import mujoco
    from PIL import Image, ImageDraw

    from pso_mujoco.model.plant import NAMES

    if len(sides) != 2:
        raise ValueError(f"compare_frames: two sides (adaptive, frozen), got {len(sides)}")
    layout = CompareLayout.for_size(width, height)
    s = layout.scale
    starts = [float(side.final.t[0]) - side.final.close_start for side in sides]
    ends = [float(side.final.t[-1]) - side.final.close_start for side in sides]
    if not all(math.isfinite(value) for value in starts + ends):
        raise ValueError("compare_frames: a final grip has no close command to align on")
    first, last = math.ceil(max(starts) * fps - 1e-9), math.floor(min(ends) * fps + 1e-9)
    clock = np.arange(first, last + 1) / fps  # s from the close command, both halves
    ise = [hold_ise_so_far(side.final) for side in sides]
    chart = _Chart(sides, ise, width=width, height=layout.chart[1] - layout.chart[0],
                   span=(float(clock[0]), float(clock[-1])), force_command=force_command,
                   floor=floor, scale=s)
    top, bottom, _, half_width = layout.scene
    scenes = []
    for side in sides:
        model = side.model
        data = mujoco.MjData(model)
        screw_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, NAMES.screw)
        screw = int(model.body_mocapid[screw_body]) if screw_body >= 0 else -1
        gear = float(model.actuator_gear[model.actuator(NAMES.motor).id, 0])
        carriage = int(model.joint(NAMES.carriage).qposadr[0])
        frames = []
        with offscreen_renderer(model, width=half_width, height=bottom - top) as renderer:
            for time in clock:
                _pose(model, data, _qpos_at(side.final, model, side.final.close_start + time),
                      screw, carriage, gear)
                renderer.update_scene(data, camera=camera)
                frames.append(renderer.render())
        scenes.append(frames)
    header = Image.new("RGB", (width, layout.header[1]), (235, 235, 235))
    _Writer(ImageDraw.Draw(header)).text(
        (width // 2, layout.header[1] // 2), title, size=10.5 * s, bold=True,
        width=width - 2 * layout.pad, anchor="mm")
    header = np.asarray(header)
    frames, records = [], []
    for index, time in enumerate(clock):
        frame = np.empty((height, width, 3), dtype=np.uint8)
        frame[:layout.header[1]] = header
        record = {"frame": index, "time_from_close_s": float(time)}
        for which, side in enumerate(sides):
            final = side.final
            ticks = np.asarray(final.t) - final.close_start
            tick = max(int(np.searchsorted(ticks, time + 1e-9, side="right")) - 1, 0)
            force, command = float(final.force[tick]), float(final.command[tick])
            phase, so_far = str(side.phases[tick]), float(ise[which][tick])
            left = which * layout.half
            right = width if which == len(sides) - 1 else left + layout.half
            strip = _strip(layout, side, right - left, time=time, force=force,
                           command=command, phase=phase, so_far=so_far, floor=floor)
            frame[layout.strip[0]:layout.strip[1], left:right] = strip
            frame[top:bottom, left:left + half_width] = scenes[which][index]
            if right - left > half_width:  # an odd width: the right half is a column wider
                frame[top:bottom, left + half_width:right] = _STRIP
            key = "adaptive" if which == 0 else "frozen"
            record.update({f"{key}_sim_time_s": float(final.close_start + time),
                           f"{key}_force_N": force, f"{key}_hold_ise_N2s": so_far,
                           f"{key}_phase": phase})
        frame[layout.chart[0]:] = chart.draw(float(time))
        frames.append(frame)
        records.append(record)
    return frames, records


def _strip(layout: CompareLayout, side: CompareSide, width: int, *, time: float,
           force: float, command: float, phase: str, so_far: float,
           floor: float) -> np.ndarray:
    """One half's label strip: name and clock, readout and phase, ISE, parameters."""
    from PIL import Image, ImageDraw

    s, pad = layout.scale, layout.pad
    image = Image.new("RGB", (width, layout.strip[1] - layout.strip[0]), _STRIP)
    pen = ImageDraw.Draw(image)
    write = _Writer(pen)
    y0 = layout.strip[0]
    line = layout.label[1] - layout.label[0]
    top = layout.label[0] - y0
    inner = width - 2 * pad
    # Line 1: the run's name (its colour) and the shared clock.
    stamp_left = layout.stamp[2]
    write.text((pad, top), side.label, size=12.5 * s, bold=True, fill=side.colour,
               width=stamp_left - 2 * pad)
    write.text((width - pad, top), f"t = {time:+.2f} s", size=11 * s, bold=True,
               anchor="ra", width=width - pad - stamp_left)
    # Line 2: the load cell, the error, and the phase badge at a fixed place.
    badge_left = layout.badge[2] - 1
    badge_top, badge_h, badge_pad = layout.badge_at
    badge_top -= y0
    write.text((pad, top + line), f"{force:5.2f} N  error {command - force:+.2f} N",
               size=11 * s, fill=(214, 39, 40) if command > 0 else _TEXT,
               width=badge_left - 2 * pad - 4)
    colour = PHASE_COLOURS.get(phase, (110, 110, 110))
    font = write.fitted(phase, 10.5 * s, width - pad - badge_left - 2 * badge_pad, bold=True)
    middle = (badge_left + badge_pad, badge_top + badge_h / 2)
    right = pen.textbbox(middle, phase, font=font, anchor="lm")[2]
    pen.rounded_rectangle((badge_left, badge_top, min(right + badge_pad, width - pad),
                           badge_top + badge_h - 1), radius=3, fill=colour)
    pen.text(middle, phase, font=font, fill=(255, 255, 255), anchor="lm")
    # Line 3: the hold ISE so far against the floor; line 4: the parameters.
    write.text((pad, top + 2 * line),
               f"hold ISE so far {so_far:.3g} N²·s ({so_far / floor:.2f}× the floor "
               f"{floor:.3g})", size=10 * s, width=inner)
    write.text((pad, top + 3 * line), side.params, size=9.5 * s, width=inner,
               fill=(90, 90, 90))
    return np.asarray(image)


def write_compare_video(path: str, sides: Sequence[CompareSide], *, frames_csv: str,
                        width: int, height: int, fps: int, camera: str, title: str,
                        force_command: float, floor: float) -> list[dict]:
    """The mp4 and, beside it, the per-frame CSV (each written atomically); the records."""
    frames, records = compare_frames(sides, width=width, height=height, fps=fps,
                                     camera=camera, title=title,
                                     force_command=force_command, floor=floor)
    write_video(path, frames, fps=fps)
    columns = list(records[0])
    with atomic_output(frames_csv) as tmp, open(tmp, "w") as handle:
        handle.write(",".join(columns) + "\n")
        for record in records:
            handle.write(",".join(repr(record[name]) if isinstance(record[name], float)
                                  else str(record[name]) for name in columns) + "\n")
    return records
