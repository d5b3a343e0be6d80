"""``shapeservo track``: the ordered centreline of every frame of a recording or a live camera.

What the controller would see, before an arm is connected: each frame goes through the
configured segmenter and the :class:`~shapeservo.perception.CentrelineTracker`; the results
are written to a folder:

``track.csv``
    one row per frame: ``frame``, ``t`` (s: the video's timestamps, the image index /
    ``fps`` for a folder, wall time for a camera), ``status`` (``ok``, ``gap``,
    ``low_confidence``, ``no_object``, ``several_objects``, ``bad_input``), ``usable``
    (what the control loop would use: ``ok`` or ``gap``), ``confidence``, ``length_px``,
    ``width_px``, ``n_components``, ``n_crossings``, ``gap_px``, ``ms`` (perception time),
    ``message``;
``centrelines.npz``
    ``points`` (F, N, 2) px, NaN where a frame has none; ``t`` (F,); ``status`` (F,) str;
    ``confidence`` (F,);
``overlay.mp4`` (or ``overlay.avi`` when no MP4 encoder is available)
    the frames with the centreline drawn (green ok, yellow gap, orange low confidence;
    the gripper end marked by a circle) and the status.
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pandas as pd
from numpy.typing import NDArray

from shapeservo.cameras import open_source
from shapeservo.errors import ConfigError
from shapeservo.io import atomic_write_bytes, atomic_write_text
from shapeservo.perception.config import PerceptionConfig
from shapeservo.perception.types import CentrelineResult, Status

__all__ = ["track"]
COLOURS = {  # BGR
    Status.OK: (60, 200, 60),
    Status.GAP: (0, 220, 230),
    Status.LOW_CONFIDENCE: (0, 140, 255),
}


def draw_overlay(rgb: NDArray[np.uint8], res: CentrelineResult) -> NDArray[np.uint8]:
    """A BGR copy of the frame with the centreline and the status drawn on it."""
    img = np.ascontiguousarray(rgb[..., ::-1]).copy()
    if res.has_points:
        col = COLOURS.get(res.status, (0, 140, 255))
        pts = np.round(res.points * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(img, [pts], False, col, 2, cv2.LINE_AA, shift=4)
        x, y = (round(v) for v in res.points[0])
        cv2.circle(img, (x, y), 6, col, 2, cv2.LINE_AA)
    text = f"{res.status.value} {res.confidence:.2f}"
    cv2.putText(img, text, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(img, text, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def _writer(out: Path, shape: tuple[int, ...], fps: float) -> tuple[Any, Path]:
    h, w = shape[:2]
    for name, codec in (("overlay.mp4", "mp4v"), ("overlay.avi", "MJPG")):
        path = out / name
        part = path.with_name("partial-" + name)  # renamed when complete
        vw = cv2.VideoWriter(str(part), cv2.VideoWriter_fourcc(*codec), fps, (w, h))
        if vw.isOpened():
            return vw, path
        vw.release()
        part.unlink(missing_ok=True)
    raise ConfigError(f"OpenCV cannot write a video into {str(out)!r} (no mp4v or MJPG encoder)")


def track(
    source: str,
    out: Path,
    perception: PerceptionConfig | None = None,
    n_points: int = 32,
    start_hint: Any = None,
    max_frames: int | None = None,
    fps: float = 30.0,
    overlay: bool = True,
    progress: bool = True,
    recorder: Any = None,
) -> pd.DataFrame:
    """Track the cable through ``source``; write ``track.csv``, ``centrelines.npz`` and the
    overlay video into ``out``; return the table.

    Parameters
    ----------
    source : str
        Video file, folder of images (sorted by name), camera index (``"0"``), RealSense
        camera or recording, ROS 2 bag: anything :func:`shapeservo.cameras.open_source`
        opens.
    out : Path
        Results folder (created).
    perception : PerceptionConfig, optional
        Segmenter and tracker settings (default: the simulated orange cable's colours).
    n_points : int
        Points per centreline.
    start_hint : (2,) px, optional
        Where the gripper end is: the first frame's centreline starts at the end nearer to
        it (default: the topmost end), later frames keep the orientation.
    max_frames : int, optional
        Stop after this many frames (a camera runs until interrupted otherwise).
    fps : float
        Frame rate of a folder of images (and of a camera that does not report one).
    overlay, progress : bool
        Write the overlay video; show a progress bar.
    recorder : optional
        Also record each frame (its image, depth when the source has it, and the usable
        centreline or none) with ``recorder.frame(t, rgb, centreline_px, depth)`` (a
        :class:`~shapeservo.record.BagRecorder`; ``track --record``).
    """
    from tqdm import tqdm

    cfg = perception if perception is not None else PerceptionConfig()
    if max_frames is not None and (isinstance(max_frames, bool) or max_frames < 1):
        raise ConfigError(f"max_frames must be an integer >= 1, got {max_frames!r}")
    src = open_source(str(source), fps=fps)
    n_known, rate = src.n_frames, src.fps
    from shapeservo.io import prepare_out_dir

    try:
        out = prepare_out_dir(out, "--out")  # the source opens: now the results folder
    except BaseException:
        src.close()
        raise
    tracker = cfg.make_tracker(n_points, start_hint)
    total = min(n_known, max_frames) if n_known and max_frames else (n_known or max_frames)
    bar = tqdm(total=total, unit="frame", desc="tracking", disable=not progress, leave=False)
    rows: list[dict[str, Any]] = []
    pts: list[NDArray] = []
    writer, video_path = None, None
    try:
        for k, frame in enumerate(src):
            if max_frames is not None and k >= max_frames:
                break
            t, rgb = frame.t, frame.rgb
            res = tracker.update(rgb)
            usable = res.status in (Status.OK, Status.GAP)
            if recorder is not None:
                recorder.frame(t, rgb, res.points if usable else None, frame.depth)
            rows.append(
                {
                    "frame": k,
                    "t": float(t),
                    "status": res.status.value,
                    "usable": usable,
                    "confidence": res.confidence,
                    "length_px": res.length_px,
                    "width_px": res.width_px,
                    "n_components": res.n_components,
                    "n_crossings": res.n_crossings,
                    "gap_px": res.gap_px,
                    "ms": res.time_ms,
                    "message": res.message,
                }
            )
            pts.append(np.asarray(res.points, np.float64))
            if overlay:
                if writer is None:
                    writer, video_path = _writer(out, rgb.shape, rate)
                writer.write(draw_overlay(rgb, res))
            bar.update(1)
            bar.set_postfix_str(f"{res.status.value} {res.confidence:.2f}", refresh=False)
    except KeyboardInterrupt:  # a live camera stops with Ctrl-C: keep what was tracked
        pass
    finally:
        src.close()
        bar.close()
        if writer is not None:
            writer.release()
            assert video_path is not None
            os.replace(video_path.with_name("partial-" + video_path.name), video_path)
    table = pd.DataFrame(
        rows,
        columns=[
            "frame", "t", "status", "usable", "confidence", "length_px", "width_px",
            "n_components", "n_crossings", "gap_px", "ms", "message",
        ],
    )  # fmt: skip
    atomic_write_text(out / "track.csv", table.to_csv(index=False))
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        points=np.array(pts) if pts else np.zeros((0, n_points, 2)),
        t=table["t"].to_numpy(float),
        status=table["status"].to_numpy(str),
        confidence=table["confidence"].to_numpy(float),
    )
    atomic_write_bytes(out / "centrelines.npz", buf.getvalue())
    if video_path is not None:
        table.attrs["overlay"] = str(video_path)
    return table
