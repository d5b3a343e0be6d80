"""The results folder of one episode: plots, overlays, an animation, the log and summary.json.

A results folder is complete or says it is not. ``summary.json`` (and ``summary.txt`` just
before it) are written last, after every other file, so their presence means a complete
run; while the report is written (and whenever it was cut short: a full disk, a file-size
limit, a kill) the folder holds ``INCOMPLETE.txt`` and no summary of a previous run. Every
file is written atomically (temporary file + rename), so no file is ever half-written; a
write that fails is an error naming the file. The files a report can write are
:data:`RUN_FILES`; a report removes those of a previous run that it does not write again
(an old ``animation.gif`` beside a run without frames), and nothing else.
"""

from __future__ import annotations

import importlib.util
import io
import math
from pathlib import Path
from typing import Any

import cv2
import imageio.v3 as iio
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

from shapeservo.errors import ShapeServoError
from shapeservo.io import atomic_write_bytes, atomic_write_text, figure_bytes, write_json
from shapeservo.loop import Episode
from shapeservo.report.lyapunov_story import lyapunov_story

__all__ = [
    "INCOMPLETE",
    "RUN_FILES",
    "draw_centrelines",
    "format_summary",
    "write_incomplete_report",
    "write_run_report",
]

TARGET_RGB = (0, 200, 255)
CURRENT_RGB = (40, 220, 40)

#: Every file a run report may write, in the order a reader would open them.
RUN_FILES = (
    "summary.txt",
    "error.png",
    "start.png",
    "end.png",
    "animation.mp4",
    "animation.gif",
    "joints.png",
    "gains_lyapunov.png",
    "log.csv",
    "summary.json",
    "config.json",
    "INCOMPLETE.txt",
)
#: The file that marks a results folder whose report is being written or was cut short.
INCOMPLETE = "INCOMPLETE.txt"
#: The files that mark a complete run, written last (in this order).
SUMMARY_FILES = ("summary.txt", "summary.json")


def _save(fig: Any, path: Path) -> Path:
    data = figure_bytes(fig, dpi=110)
    plt.close(fig)
    return atomic_write_bytes(path, data)


def _text(img: NDArray[np.uint8], text: str, org: tuple[int, int], scale: float) -> None:
    """White text (drawn on the legend's darkened box)."""
    thick = max(1, round(scale * 1.6))
    cv2.putText(
        img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), thick, cv2.LINE_AA
    )


def draw_centrelines(
    image: NDArray[np.uint8],
    target: NDArray[np.float64] | None,
    current: NDArray[np.float64] | None,
    text: str = "",
    error_px: float | None = None,
    current_label: str = "cable",
) -> NDArray[np.uint8]:
    """A copy of ``image`` (H, W, 3 RGB) with the target and current curves and a legend.

    The target is drawn in cyan, the current centreline in green, each with a dot at its
    gripper end; the legend in the top-left corner names both colours, followed by ``text``
    (e.g. the time) and the RMS error ``error_px`` between the two, px, when given.
    """
    out = np.ascontiguousarray(image.copy())
    h = out.shape[0]
    scale = max(0.45, h / 800.0)
    lw = max(2, round(h / 240))
    for curve, colour in ((target, TARGET_RGB), (current, CURRENT_RGB)):
        if curve is None or not np.all(np.isfinite(curve)):
            continue
        pts = np.round(np.asarray(curve) * 4).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(out, [pts], False, colour, lw, cv2.LINE_AA, shift=2)
        cv2.circle(out, tuple(int(v) for v in np.round(curve[0])), 2 * lw + 1, colour, -1)
    line = round(30 * scale / 0.6)
    x0, y = 10, 10 + line - round(8 * scale)
    head = "  ".join(
        t for t in (text, "" if error_px is None else f"error {error_px:.2f} px RMS") if t
    )
    rows: list[tuple[str, tuple[int, int, int] | None]] = [(head, None)] if head else []
    rows += [("target", TARGET_RGB), (current_label, CURRENT_RGB)]
    width = max(cv2.getTextSize(r, cv2.FONT_HERSHEY_SIMPLEX, scale, 2)[0][0] for r, _ in rows)
    box = out[0 : 14 + line * len(rows), 0 : 2 * x0 + width + 40]
    box[:] = (0.45 * box).astype(np.uint8)  # darken behind the legend
    for label, colour in rows:
        tx = x0
        if colour is not None:
            yy = y - round(6 * scale)
            cv2.line(out, (x0, yy), (x0 + 28, yy), colour, lw + 1, cv2.LINE_AA)
            tx = x0 + 36
        _text(out, label, (tx, y), scale)
        y += line
    return out


def _rms(a: NDArray[np.float64] | None, b: NDArray[np.float64] | None) -> float | None:
    if a is None or b is None or np.shape(a) != np.shape(b):
        return None
    d = float(np.sqrt(np.mean(np.sum((np.asarray(a) - np.asarray(b)) ** 2, axis=1))))
    return d if math.isfinite(d) else None


def _joints(ep: Episode, path: Path) -> Path:
    log = ep.log
    q = sum(1 for c in log.columns if c.startswith("u_") and c[2:].isdigit())
    fig, axes = plt.subplots(q, 1, figsize=(9, 1.6 * q), sharex=True)
    for j, ax in enumerate(np.atleast_1d(axes)):
        ax.plot(log.t, log[f"v_{j}"], color="0.6", lw=1, label="v (designed)")
        ax.plot(log.t, log[f"u_{j}"], color="C0", lw=1.5, label="u (applied)")
        ax.plot(log.t, log[f"u_max_{j}"], "k--", lw=0.8, label="limits")
        ax.plot(log.t, log[f"u_min_{j}"], "k--", lw=0.8)
        lo, hi = float(log[f"u_min_{j}"].iloc[0]), float(log[f"u_max_{j}"].iloc[0])
        ax.set_ylim(1.6 * lo, 1.6 * hi)
        ax.set_ylabel(f"joint {j + 1}\n[rad/s]")
    np.atleast_1d(axes)[-1].set_xlabel("t [s]")
    handles, labels = np.atleast_1d(axes)[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper right", ncol=3, fontsize=9, bbox_to_anchor=(1.0, 0.985))
    fig.suptitle(
        f"joint velocities: saturated {100 * log.saturated.mean():.0f} % of the steps\n"
        "(the axes end at 1.6 x the limits; v beyond them is cut off)",
        x=0.02,
        ha="left",
        fontsize=10,
    )
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    return _save(fig, path)


def _error(ep: Episode, path: Path, converge_px: float) -> Path:
    log = ep.log
    fig, ax = plt.subplots(figsize=(8, 3.8))
    if log.rms_px_true.notna().any():
        ax.semilogy(log.t, log.rms_px_true, label="true centreline (ground truth)")
    ax.semilogy(log.t, log.rms_px, lw=1, alpha=0.7, label="perceived centreline")
    ax.axhline(converge_px, color="k", ls="--", lw=0.8, label=f"success {converge_px:g} px")
    ax.set_title("RMS distance between the cable's centreline and the target", fontsize=10)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("RMS centreline error [px]")
    ax.grid(alpha=0.3, which="both")
    handles, labels = ax.get_legend_handles_labels()
    mm = log["rms_mm_true"] if log["rms_mm_true"].notna().any() else log.get("rms_mm")
    if mm is not None and mm.notna().any():
        ax2 = ax.twinx()
        ax2.semilogy(log.t, mm, color="C3", lw=1.2, label="3-D error (whole centreline)")
        ax2.set_ylabel("3-D RMS error [mm]", color="C3")
        h2, l2 = ax2.get_legend_handles_labels()
        handles, labels = handles + h2, labels + l2
    ax.legend(handles, labels, fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def _at_cap(name: str, eta: Any, cap: float | None) -> str:
    """``"eta1 at its cap 1 for 98 % of the run"``, ``"eta1 below its cap 1"`` or ``name``."""
    x = np.asarray(eta, dtype=np.float64)
    if cap is None or not np.isfinite(cap) or cap <= 0 or not np.isfinite(x).any():
        return name
    at = x >= (1.0 - 1e-3) * cap
    if not at.any():
        return f"{name} below its cap {cap:g} throughout"
    return f"{name} at its cap {cap:g} for {100.0 * at.mean():.0f} % of the run"


def _gains(ep: Episode, path: Path, caps: dict[str, float | None]) -> Path:
    log = ep.log
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.6))
    names = []
    for key, what in (("eta1", "controller"), ("eta2", "Jacobian law")):
        if key not in log or not log[key].notna().any():
            continue
        (line,) = a1.plot(log.t, log[key], label=f"{key} ({what})")
        cap = caps.get(key)
        if cap is not None and np.isfinite(cap):
            a1.axhline(cap, color=line.get_color(), ls=":", lw=1, label=f"{key} cap = {cap:g}")
        names.append(_at_cap(key, log[key], cap))
    a1.set_xlabel("t [s]")
    a1.set_ylabel("adaptive gain eta_hat (feature units / s)")
    a1.set_title("adaptive gains\n" + "\n".join(names), fontsize=9)
    if names:
        a1.legend(fontsize=8, loc="lower right")
    a1.grid(alpha=0.3)
    ly = ep.lyapunov
    story = lyapunov_story(ep.summary, ly)
    if ly is not None and story is not None:
        a2.semilogy(ly.t, np.maximum(ly.V, 1e-12), label="V(t), logged")
        a2.semilogy(ly.t, np.maximum(ly.bound, 1e-12), "--", label="bound of section 6")
        over = np.asarray(ly.V) > np.asarray(ly.bound)
        if over.any():
            a2.fill_between(
                ly.t,
                np.maximum(ly.bound, 1e-12),
                np.maximum(ly.V, 1e-12),
                where=over,
                color="C3",
                alpha=0.2,
                label="V above the bound",
            )
        lines = [f"Lyapunov check: {story.verdict}", *story.lines()[1:]]
        a2.set_title("\n".join(_wrap(line, 80) for line in lines), fontsize=8)
        a2.set_ylabel("V (feature units^2)")
        a2.legend(fontsize=8)
    else:
        a2.text(0.5, 0.5, "no sliding variables (baseline)", ha="center", transform=a2.transAxes)
        a2.set_title("Lyapunov check: not applicable", fontsize=9)
    a2.set_xlabel("t [s]")
    a2.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return _save(fig, path)


def _wrap(text: str, width: int) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width))


def video_format() -> str:
    """``"mp4"`` when imageio can write MP4 (PyAV or imageio-ffmpeg installed), else ``"gif"``."""
    if importlib.util.find_spec("av") or importlib.util.find_spec("imageio_ffmpeg"):
        return "mp4"
    return "gif"


def _frame_error(log: Any, t: float) -> float | None:
    col = log.rms_px_true if log.rms_px_true.notna().any() else log.rms_px
    ok = col.notna().to_numpy()
    if not ok.any():
        return None
    return float(np.interp(t, log.t.to_numpy()[ok], col.to_numpy()[ok]))


def _animation(ep: Episode, out: Path, fps: float) -> Path | None:
    """Full-size animation of the kept frames: ``animation.mp4`` or ``animation.gif``."""
    if not ep.frames:
        return None
    imgs = np.stack(
        [
            draw_centrelines(
                img,
                ep.target_px,
                c,
                f"t = {t:5.2f} s",
                _frame_error(ep.log, t),
                "cable (perceived)",
            )
            for t, img, c in ep.frames
        ]
    )
    fmt = video_format()
    if fmt == "mp4":
        try:
            buf = iio.imwrite("<bytes>", imgs, extension=".mp4", fps=fps)
        except Exception:  # a broken video writer: fall back to a GIF
            buf = None
        if buf is not None:
            return atomic_write_bytes(out / "animation.mp4", buf)
    return atomic_write_bytes(out / "animation.gif", gif_bytes(imgs, fps))


def gif_bytes(frames: NDArray[np.uint8], fps: float) -> bytes:
    """An animated GIF of ``frames`` (K, H, W, 3) RGB uint8 at ``fps`` frames per second.

    One 256-colour palette, made once from the first, middle and last frames, serves every
    frame (the scene barely changes its colours), which is ~20 times faster than quantising
    each frame on its own.
    """
    from PIL import Image

    k = len(frames)
    sample = np.concatenate([frames[0], frames[k // 2], frames[-1]], axis=0)
    palette = Image.fromarray(sample).quantize(256, method=Image.Quantize.MEDIANCUT)
    pics = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    buf = io.BytesIO()
    pics[0].save(
        buf,
        format="GIF",
        save_all=True,
        append_images=pics[1:],
        duration=round(1000.0 / fps),
        loop=0,
        optimize=False,
    )
    return buf.getvalue()


def format_summary(summary: dict[str, Any], lyapunov: Any = None) -> str:
    """Short human-readable summary of an episode (``lyapunov``: the episode's
    :class:`~shapeservo.lyapunov.LyapunovCheck`, for where and by how much a bound that
    did not hold was exceeded)."""
    ttc = summary.get("time_to_converge_s")
    unit = summary.get("success_metric", "px")
    thr = summary.get("converge_threshold")
    rule = "" if thr is None else f", <= {thr:g} {unit} held {summary.get('hold_s', 0):g} s"
    lines = [
        f"converged:            {summary['converged']} (stopped by {summary['stopped_by']}{rule})",
        f"RMS centreline error: {summary['initial_rms_px']:.2f} px -> "
        f"{summary['final_rms_px']:.2f} px in the image",
        f"3-D RMS error:        {summary.get('initial_rms_mm', float('nan')):.1f} mm -> "
        f"{summary['final_rms_mm']:.1f} mm (whole centreline)",
        f"in 3-D:               {summary.get('in_3d', '-')}",
        f"time to converge:     {'-' if ttc is None else f'{ttc:.2f} s'}",
        f"saturated:            {100 * summary['saturated_fraction']:.1f} % of the steps",
        f"max limit violation:  {summary['max_limit_violation']:.3g} rad/s",
        f"controller step:      {summary['step_time_us_median']:.0f} us median",
        f"simulated {summary['sim_time_s']:.1f} s in {summary['wall_s']:.1f} s wall "
        f"(+ {summary['explore_s']:.1f} s exploration)",
    ]
    if summary.get("perception_error"):  # a user segmenter raised (episode/failures.py)
        n = summary.get("perception_error_frames", 0)
        lines.append(f"perception error:     {summary['perception_error']} (on {n} frames)")
    if "deadline_misses" in summary:  # a world on a real-time clock (loop/pacing.py)
        lines.append(
            f"deadline misses:      {summary['deadline_misses']} "
            f"(worst {summary['worst_late_ms']:.1f} ms late)"
        )
    story = lyapunov_story(summary, lyapunov)
    if story is not None:
        lines += [f"Lyapunov check:       {story.verdict}"]
        lines += [f"                      {story.why}"] if story.why else []
    return "\n".join(lines)


def _incomplete_note(out: Path, why: str = "", what: str = "could not finish writing it") -> str:
    import os
    import time

    return (
        f"This folder's run report is incomplete: shapeservo run (pid {os.getpid()}, "
        f"{time.strftime('%Y-%m-%d %H:%M:%S %Z')}) "
        + (f"{what}: {why}.\n" if why else "is writing it, or was cut short.\n")
        + "summary.json is written last: without it, nothing here is a finished run. "
        "Run again with --overwrite to replace this folder.\n"
    )


def write_incomplete_report(
    out: Path, log: Any, config: dict[str, Any] | None, why: str
) -> dict[str, Path]:
    """The results folder of an episode that could not finish (its world raised):
    ``config.json``, the log of the steps that ran (``log.csv``, when there were any) and
    :data:`INCOMPLETE` saying ``why``; no summary. A previous run's files of
    :data:`RUN_FILES` are removed, no other file is touched. Returns the files by role.

    Raises
    ------
    ShapeServoError
        When a file cannot be written (the message names it).
    """
    out = Path(out)
    marker = out / INCOMPLETE
    files: dict[str, Path] = {}
    try:
        atomic_write_text(marker, _incomplete_note(out))
        if config is not None:
            files["config"] = write_json(out / "config.json", config)
        if log is not None and len(log):
            files["log"] = atomic_write_text(out / "log.csv", log.to_csv(index=False))
        written = {p.name for p in files.values()} | {INCOMPLETE}
        for name in RUN_FILES:
            stale = out / name
            if name not in written and stale.is_file():
                stale.unlink()
        files["incomplete"] = atomic_write_text(
            marker, _incomplete_note(out, why, "could not finish the episode")
        )
    except OSError as exc:
        name = Path(exc.filename).name if exc.filename else "a file"
        raise ShapeServoError(
            f"the results in {out} are incomplete: cannot write {name}: {exc.strerror or exc}"
        ) from None
    return files


def write_run_report(
    ep: Episode, out: Path, config: dict[str, Any] | None = None, converge_px: float = 2.0
) -> dict[str, Path]:
    """Write the results folder of ``ep`` into ``out``; return the files by role.

    ``summary.txt`` and ``summary.json`` are written last; until then (and for good when a
    write fails) the folder holds :data:`INCOMPLETE` and no previous summary. Files of
    :data:`RUN_FILES` left by an earlier run that this report does not write are removed; no
    other file is touched.

    Raises
    ------
    ShapeServoError
        When a file cannot be written (a full disk, a file-size limit, ...): the message
        names the file and says the folder is incomplete.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    marker = out / INCOMPLETE
    files: dict[str, Path] = {}
    try:
        atomic_write_text(marker, _incomplete_note(out))
        for name in SUMMARY_FILES:  # a previous run's summaries go first
            (out / name).unlink(missing_ok=True)
        _write_files(ep, out, config, converge_px, files)
        written = {p.name for p in files.values()} | set(SUMMARY_FILES) | {INCOMPLETE}
        for name in RUN_FILES:
            stale = out / name
            if name not in written and stale.is_file():
                stale.unlink()
        files["text"] = atomic_write_text(
            out / "summary.txt", format_summary(ep.summary, ep.lyapunov) + "\n"
        )
        marker.unlink()
        files["summary"] = write_json(out / "summary.json", ep.summary)
    except OSError as exc:
        name = Path(exc.filename).name if exc.filename else "a file"
        why = f"cannot write {name}: {exc.strerror or exc}"
        try:
            (out / "summary.txt").unlink(missing_ok=True)
            atomic_write_text(marker, _incomplete_note(out, why))
        except OSError:
            pass  # a full disk: the missing summary.json still says it
        raise ShapeServoError(
            f"the results in {out} are incomplete (no summary.json): {why}"
        ) from None
    return files


def _write_files(
    ep: Episode,
    out: Path,
    config: dict[str, Any] | None,
    converge_px: float,
    files: dict[str, Path],
) -> None:
    """Every file of the report but the summaries, into ``files`` by role."""
    if config is not None:
        files["config"] = write_json(out / "config.json", config)
    files["log"] = atomic_write_text(out / "log.csv", ep.log.to_csv(index=False))
    files["error"] = _error(ep, out / "error.png", converge_px)
    for role, image, curve in (
        ("start", ep.start_image, ep.start_px),
        ("end", ep.final_image, ep.final_px),
    ):
        if image is not None:
            img = draw_centrelines(image, ep.target_px, curve, role, _rms(curve, ep.target_px))
            files[role] = atomic_write_bytes(
                out / f"{role}.png", iio.imwrite("<bytes>", img, extension=".png")
            )
    dt = float(ep.log.t.iloc[1] - ep.log.t.iloc[0]) if len(ep.log) > 1 else 1 / 30
    every = max(1, round((ep.frames[1][0] - ep.frames[0][0]) / dt)) if len(ep.frames) > 1 else 1
    anim = _animation(ep, out, fps=min(30.0, 1.0 / (dt * every)))
    if anim is not None:
        files["animation"] = anim
    files["joints"] = _joints(ep, out / "joints.png")
    params = dict((config or {}).get("controller_params", {}))
    est_params = dict((config or {}).get("estimator_params", {}))
    caps = {"eta1": params.get("eta1_max"), "eta2": est_params.get("eta2_max")}
    caps.update({k: v for k, v in dict(ep.summary.get("gain_caps") or {}).items() if v is not None})
    files["gains"] = _gains(ep, out / "gains_lyapunov.png", caps)
