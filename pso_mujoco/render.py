"""Off-screen rendering: GL backend choice, frames with a force panel, video files.

MuJoCo picks its GL backend from ``MUJOCO_GL`` when it first creates a
context, so :func:`choose_gl_backend` must run before the first renderer. A
``MUJOCO_GL`` the user set is respected; otherwise EGL (Mesa renders it on the
CPU) is tried, then OSMesa, each in a subprocess so that a failing backend
cannot take this process down.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from collections.abc import Iterator, Sequence

import numpy as np

from pso_mujoco.atomic import atomic_output

__all__ = [
    "GL_BACKENDS",
    "ForcePanel",
    "NoGLBackendError",
    "choose_gl_backend",
    "offscreen_renderer",
    "write_video",
]

GL_BACKENDS = ("egl", "osmesa")

_PROBE = (
    "import mujoco\n"
    "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"1\"/></worldbody>"
    "</mujoco>')\n"
    "with mujoco.Renderer(m, 16, 16) as r:\n"
    "    r.update_scene(mujoco.MjData(m)); r.render()\n"
)


class NoGLBackendError(RuntimeError):
    """No off-screen GL backend works on this machine."""


def probe_gl_backend(name: str, *, timeout: float = 60.0) -> str:
    """'' if ``name`` renders here, else the reason it does not."""
    env = dict(os.environ, MUJOCO_GL=name)
    if name == "osmesa":
        env.setdefault("PYOPENGL_PLATFORM", "osmesa")
    try:
        done = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True,
                              text=True, timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        return f"timed out after {timeout:.0f} s"
    if done.returncode == 0:
        return ""
    lines = [line for line in done.stderr.strip().splitlines() if line.strip()]
    return lines[-1] if lines else f"exit code {done.returncode}"


def choose_gl_backend() -> str:
    """Set and return ``MUJOCO_GL``: the user's choice, else the first working backend."""
    chosen = os.environ.get("MUJOCO_GL")
    if chosen:
        return chosen
    reasons = []
    for name in GL_BACKENDS:
        reason = probe_gl_backend(name)
        if not reason:
            os.environ["MUJOCO_GL"] = name
            if name == "osmesa":
                os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
            return name
        reasons.append(f"{name}: {reason}")
    raise NoGLBackendError("no off-screen GL backend works (" + "; ".join(reasons)
                           + "); install Mesa's EGL or libosmesa6, or use --no-video")


@contextlib.contextmanager
def offscreen_renderer(model, *, width: int, height: int) -> Iterator:
    """A ``mujoco.Renderer`` that is always closed (OSMesa complains at exit otherwise)."""
    import mujoco

    renderer = mujoco.Renderer(model, height=height, width=width)
    try:
        yield renderer
    finally:
        renderer.close()


class ForcePanel:
    """A strip chart of force against command beside each frame.

    matplotlib draws the axes, the command and the bang-bang shading once; each
    frame then paints the force trace up to its time onto a copy of that image
    with numpy (a full matplotlib redraw per frame would cost more than the 3-D
    render).
    """

    def __init__(self, *, width: int, height: int, t: np.ndarray, force: np.ndarray,
                 command: np.ndarray, in_band: np.ndarray, title: str) -> None:
        import matplotlib

        matplotlib.use("Agg")
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        dpi = 100
        figure = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
        canvas = FigureCanvasAgg(figure)
        ax = figure.add_subplot()
        ax.plot(t, command, color="0.3", lw=1.0, ls="--", label="command")
        _shade_bangbang(ax, t, in_band)
        ax.plot([], [], color="tab:red", lw=1.5, label="load cell")
        top = max(float(np.max(force)), float(np.max(command))) * 1.15 + 0.5
        ax.set_xlim(t[0], t[-1])
        ax.set_ylim(min(0.0, float(np.min(force))), top)
        ax.set_xlabel("time (s)", fontsize=8)
        ax.set_ylabel("force (N)", fontsize=8)
        ax.set_title(title, fontsize=9)
        ax.tick_params(labelsize=7)
        ax.legend(loc="lower right", fontsize=7)
        figure.tight_layout()
        canvas.draw()
        self._background = np.asarray(canvas.buffer_rgba())[..., :3].copy()
        # The trace's pixels (row from the top), and the plot area for the cursor.
        xy = ax.transData.transform(np.column_stack([t, force]))
        self._t = t
        self._cols = np.clip(np.round(xy[:, 0]).astype(int), 0, width - 2)
        self._rows = np.clip(np.round(height - xy[:, 1]).astype(int), 0, height - 2)
        (x0, y0), (x1, y1) = ax.transData.transform([(t[0], ax.get_ylim()[0]),
                                                     (t[-1], ax.get_ylim()[1])])
        self._cursor_rows = slice(int(height - y1), int(height - y0))
        self._time_to_col = (float(x0), float(x1), float(t[0]), float(t[-1]))

    def draw(self, time: float) -> np.ndarray:
        """The panel at ``time`` as an RGB uint8 array (height, width, 3)."""
        image = self._background.copy()
        x0, x1, t0, t1 = self._time_to_col
        column = int(round(x0 + (x1 - x0) * (time - t0) / max(t1 - t0, 1e-12)))
        image[self._cursor_rows, min(max(column, 0), image.shape[1] - 1)] = (128, 128, 128)
        shown = self._t <= time
        rows, cols = self._rows[shown], self._cols[shown]
        for dr in (0, 1):
            for dc in (0, 1):
                image[rows + dr, cols + dc] = (214, 39, 40)  # matplotlib's tab:red
        return image


def _shade_bangbang(ax, t: np.ndarray, in_band: np.ndarray) -> None:
    """Shade the spans where the controller was in bang-bang (force mode, out of band)."""
    outside = ~in_band.astype(bool)
    edges = np.flatnonzero(np.diff(np.concatenate(([0], outside.astype(int), [0]))))
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        ax.axvspan(t[start], t[min(stop, len(t) - 1)], color="tab:orange", alpha=0.15, lw=0)


def write_video(path: str, frames: Sequence[np.ndarray], *, fps: int) -> None:
    """Write an mp4 atomically (temp file, then rename), with the ffmpeg imageio-ffmpeg ships."""
    import imageio_ffmpeg
    import mediapy

    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
    with atomic_output(path) as tmp:
        mediapy.write_video(tmp, frames, fps=fps)
