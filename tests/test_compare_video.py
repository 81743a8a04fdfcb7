"""The --compare video (issue 22, item 6): both halves on one clock, labelled, unclipped.

The checks read the decoded mp4 back. Each is shown able to fail: the video as it was
before (each half's own single-run video, side by side, frame for frame from each grip's
start) fails all three.
"""

from __future__ import annotations

import csv

import numpy as np
import pytest

from pso_mujoco.compare_video import CompareLayout, hold_ise_so_far
from pso_mujoco.job import JobConfig, run_compare
from pso_mujoco.outputs import render_final_grip, write_compare_outputs
from pso_mujoco.render import PHASE_COLOURS, write_video

FPS = 10


@pytest.fixture(scope="module")
def compared():
    # Seeded, small: nominal -> soft before iteration 2 of 3. The two final grips open for
    # 0.999 s and 1.063 s before their close commands: a grip-start clock puts them apart.
    return run_compare(JobConfig(object="nominal", change_to="soft", change_at=2,
                                 iterations=3, particles=3, seed=0), fps=FPS)


def _decode(path: str) -> list[np.ndarray]:
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(path)
    meta = next(reader)
    width, height = meta["size"]
    return [np.frombuffer(frame, dtype=np.uint8).reshape(height, width, 3) for frame in reader]


def _crop(frame: np.ndarray, box, offset: int) -> np.ndarray:
    top, bottom, left, right = box
    return frame[top:bottom, left + offset:right + offset].astype(int)


def _close_frame(frames, box, offset: int) -> int | None:
    """The first frame whose phase badge (the probe ``box``) is the closing colour."""
    closing = np.array(PHASE_COLOURS["closing"])
    for index, frame in enumerate(frames):
        if np.abs(_crop(frame, box, offset).mean(axis=(0, 1)) - closing).max() < 30:
            return index
    return None


def problems(frames, *, half: int, badge, label, strip_rows, pad: int) -> list[str]:
    """What is wrong with a side-by-side video: [] when nothing is.

    * sync: the close command (the badge turning "closing") on the same frame in both;
    * labels: the two halves' label boxes differ (different names);
    * clipping: no text in the ``pad`` columns at either edge of either half, over the
      header's and label strips' rows (a cropped text runs to the edge).
    """
    found = []
    closes = [_close_frame(frames, badge, offset) for offset in (0, half)]
    if None in closes or closes[0] != closes[1]:
        found.append(f"sync: the close command on frames {closes}")
    differing = [np.mean(np.abs(_crop(f, label, 0) - _crop(f, label, half)).max(axis=2) > 60)
                 for f in frames]
    if min(differing) < 0.03:
        found.append(f"labels: as little as {min(differing):.1%} of the label boxes differ")
    width = frames[0].shape[1]
    band = max(pad - 3, 2)  # inside the pad: the codec smears a glyph's edge by a pixel
    outer, inner = slice(0, strip_rows[1]), slice(*strip_rows)  # the header spans both
    for rows, edge in ((outer, 0), (inner, half - band), (inner, half), (outer, width - band)):
        darkest = min(int(f[rows, edge:edge + band].min()) for f in frames)
        if darkest < 170:
            found.append(f"clipping: text at columns {edge}..{edge + band - 1} (darkest "
                         f"{darkest})")
    return found


def _layout_boxes(layout: CompareLayout) -> dict:
    return {"half": layout.half, "badge": layout.badge, "label": layout.label,
            "strip_rows": layout.strip[:2], "pad": layout.pad}


@pytest.mark.parametrize("size", [(640, 360), (320, 180)])
def test_compare_video_is_synchronised_labelled_and_unclipped(compared, tmp_path, size):
    width, height = size
    data = write_compare_outputs(compared, out_dir=str(tmp_path), width=width, height=height,
                                 fps=FPS)
    frames = _decode(data["video"])
    assert frames[0].shape == (height, width, 3)
    layout = CompareLayout.for_size(width, height)
    assert problems(frames, **_layout_boxes(layout)) == []
    # The clock, read back from the CSV beside it: one row a frame, both halves at the same
    # time from their own close command, frame k at k / fps.
    with open(data["video_frames"]) as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == len(frames)
    runs = {"adaptive": compared.adaptive.final, "frozen": compared.frozen.final}
    first = float(rows[0]["time_from_close_s"])
    assert first == pytest.approx(-min(f.close_start - f.t[0] for f in runs.values()),
                                  abs=1.0 / FPS)
    for index, row in enumerate(rows):
        time = float(row["time_from_close_s"])
        assert time == pytest.approx(first + index / FPS, abs=1e-9)
        for key, final in runs.items():
            assert float(row[f"{key}_sim_time_s"]) - final.close_start == pytest.approx(
                time, abs=1e-9)
            tick = np.searchsorted(final.t - final.close_start, time + 1e-9, "right") - 1
            assert float(row[f"{key}_force_N"]) == final.force[tick]
            assert float(row[f"{key}_hold_ise_N2s"]) == hold_ise_so_far(final)[tick]
    # The close command's frame is the one at t = 0 (the badge said so above).
    close = next(i for i, row in enumerate(rows) if float(row["time_from_close_s"]) == 0.0)
    assert _close_frame(frames, layout.badge, 0) == close


def test_the_video_before_fails_each_check(compared, tmp_path):
    """The side-by-side as it was: each run's own video in a half, frame for frame."""
    width, height, half = 640, 360, 320
    sides = [render_final_grip(run, width=half, height=height)
             for run in (compared.adaptive, compared.frozen)]
    length = max(len(frames) for frames in sides)
    sides = [frames + [frames[-1]] * (length - len(frames)) for frames in sides]
    path = str(tmp_path / "before.mp4")
    write_video(path, [np.concatenate(pair, axis=1) for pair in zip(*sides, strict=True)],
                fps=FPS)
    frames = _decode(path)
    # Its phase badge: the ForcePanel's, in the right third of each half (scene 214 px).
    # (Its top band, above the glyphs: the text starts 3 px in, too little to probe.)
    badge = (44 + 29 + 18 + 1, 44 + 29 + 18 + 4, 214 + 8 + 62 - 1, 214 + 8 + 62 + 8)
    layout = CompareLayout.for_size(width, height)
    found = problems(frames, half=half, badge=badge, label=layout.label,
                     strip_rows=layout.strip[:2], pad=layout.pad)
    # The close commands 0.999 s and 1.063 s after each grip's start: frames 10 and 11.
    assert found[0] == "sync: the close command on frames [10, 11]", found
    kinds = {line.split(":")[0] for line in found}
    assert kinds == {"sync", "labels", "clipping"}, found
    # Its panel's text runs off the left half's right edge ("impe", "closin").
    assert any(line.startswith(f"clipping: text at columns {half - 3}..{half - 1}")
               for line in found), found


def test_hold_ise_so_far_ends_at_the_cycle_score(compared):
    for run in (compared.adaptive, compared.frozen):
        so_far = hold_ise_so_far(run.final)
        assert np.all(np.diff(so_far) >= 0)
        assert so_far[-1] == pytest.approx(run.final.result.ise, rel=1e-9)
        assert so_far[-1] == pytest.approx(run.final.metrics(run.config.force)["ise"],
                                           rel=1e-9)


def test_compare_layout_refuses_a_too_small_frame():
    with pytest.raises(ValueError, match="at least 320 × 180, got 200 × 120"):
        CompareLayout.for_size(200, 120)


def test_compare_without_a_change_takes_the_default_change():
    from pso_mujoco.cli import COMPARE_CHANGE_TO, parse

    args = parse(["--compare"])
    assert (args.object, args.change_to, args.change_at) == ("soft", COMPARE_CHANGE_TO, 7)
    assert COMPARE_CHANGE_TO == "hard"  # docs/compare.md: where adaptation shows most
    args = parse(["--compare", "--iterations", "5", "--object", "nominal"])
    assert (args.change_to, args.change_at) == ("hard", 3)
    given = parse(["--compare", "--change-to", "soft", "--change-at", "2", "--object",
                   "nominal"])
    assert (given.change_to, given.change_at) == ("soft", 2)
