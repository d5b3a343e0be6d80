"""The results folder of one episode: plots, overlays, an animation, the log and summary.json.

Every file is written atomically (temporary file + rename), so a killed run never leaves a
half-written result.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import imageio.v3 as iio
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

from shapeservo.io import atomic_write_bytes, atomic_write_text, figure_bytes, write_json
from shapeservo.loop import Episode

__all__ = ["draw_centrelines", "format_summary", "write_run_report"]

TARGET_RGB = (0, 200, 255)
CURRENT_RGB = (40, 220, 40)


def _save(fig: Any, path: Path) -> Path:
    data = figure_bytes(fig, dpi=110)
    plt.close(fig)
    return atomic_write_bytes(path, data)


def draw_centrelines(
    image: NDArray[np.uint8],
    target: NDArray[np.float64] | None,
    current: NDArray[np.float64] | None,
    text: str = "",
) -> NDArray[np.uint8]:
    """A copy of ``image`` (H, W, 3 RGB) with the target (cyan) and current (green) curves."""
    out = np.ascontiguousarray(image.copy())
    for curve, colour in ((target, TARGET_RGB), (current, CURRENT_RGB)):
        if curve is None or not np.all(np.isfinite(curve)):
            continue
        pts = np.round(np.asarray(curve) * 4).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(out, [pts], False, colour, 2, cv2.LINE_AA, shift=2)
        cv2.circle(out, tuple(int(v) for v in np.round(curve[0])), 5, colour, -1, cv2.LINE_AA)
    if text:
        cv2.putText(
            out, text, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2, cv2.LINE_AA
        )
        cv2.putText(out, text, (10, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
    return out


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
        if j == 0:
            ax.legend(loc="upper right", fontsize=7, ncol=3)
    np.atleast_1d(axes)[-1].set_xlabel("t [s]")
    fig.suptitle(f"joint velocities; saturated {100 * log.saturated.mean():.0f} % of the steps")
    fig.tight_layout()
    return _save(fig, path)


def _error(ep: Episode, path: Path, converge_px: float) -> Path:
    log = ep.log
    fig, ax = plt.subplots(figsize=(8, 3.5))
    if log.rms_px_true.notna().any():
        ax.semilogy(log.t, log.rms_px_true, label="true centreline (ground truth)")
    ax.semilogy(log.t, log.rms_px, lw=1, alpha=0.7, label="perceived centreline")
    ax.axhline(converge_px, color="k", ls="--", lw=0.8, label=f"{converge_px:g} px")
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


def _gains(ep: Episode, path: Path) -> Path:
    log = ep.log
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.5))
    a1.plot(log.t, log.eta1, label="eta1 (controller)")
    if log.eta2.notna().any():
        a1.plot(log.t, log.eta2, label="eta2 (Jacobian law)")
    a1.set_xlabel("t [s]")
    a1.set_ylabel("adaptive gain")
    a1.legend(fontsize=8)
    a1.grid(alpha=0.3)
    ly = ep.lyapunov
    if ly is not None:
        a2.semilogy(ly.t, np.maximum(ly.V, 1e-12), label="V(t)")
        a2.semilogy(ly.t, np.maximum(ly.bound, 1e-12), "--", label="bound (section 6)")
        a2.set_title(f"Lyapunov bound {'holds' if ly.holds else 'VIOLATED'}", fontsize=9)
        a2.legend(fontsize=8)
    else:
        a2.text(0.5, 0.5, "no sliding variables (baseline)", ha="center", transform=a2.transAxes)
    a2.set_xlabel("t [s]")
    a2.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return _save(fig, path)


def _animation(ep: Episode, path: Path, fps: float) -> Path | None:
    if not ep.frames:
        return None
    imgs = [
        draw_centrelines(img, ep.target_px, c, f"t = {t:5.2f} s")[::2, ::2]
        for t, img, c in ep.frames
    ]
    buf = iio.imwrite("<bytes>", np.stack(imgs), extension=".gif", duration=1000.0 / fps, loop=0)
    return atomic_write_bytes(path, buf)


def format_summary(summary: dict[str, Any]) -> str:
    """Short human-readable summary of an episode."""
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
    return "\n".join(lines)


def write_run_report(
    ep: Episode, out: Path, config: dict[str, Any] | None = None, converge_px: float = 2.0
) -> dict[str, Path]:
    """Write the results folder of ``ep`` into ``out``; return the files by role."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    files["log"] = atomic_write_text(out / "log.csv", ep.log.to_csv(index=False))
    files["error"] = _error(ep, out / "error.png", converge_px)
    files["joints"] = _joints(ep, out / "joints.png")
    files["gains"] = _gains(ep, out / "gains_lyapunov.png")
    if ep.start_image is not None:
        img = draw_centrelines(ep.start_image, ep.target_px, ep.start_px, "start")
        files["start"] = atomic_write_bytes(
            out / "start.png", iio.imwrite("<bytes>", img, extension=".png")
        )
    if ep.final_image is not None:
        img = draw_centrelines(ep.final_image, ep.target_px, ep.final_px, "end")
        files["end"] = atomic_write_bytes(
            out / "end.png", iio.imwrite("<bytes>", img, extension=".png")
        )
    dt = float(ep.log.t.iloc[1] - ep.log.t.iloc[0]) if len(ep.log) > 1 else 1 / 30
    every = max(1, round((ep.frames[1][0] - ep.frames[0][0]) / dt)) if len(ep.frames) > 1 else 1
    anim = _animation(ep, out / "animation.gif", fps=min(30.0, 1.0 / (dt * every)))
    if anim is not None:
        files["animation"] = anim
    if config is not None:
        files["config"] = write_json(out / "config.json", config)
    files["summary"] = write_json(out / "summary.json", ep.summary)
    atomic_write_text(out / "summary.txt", format_summary(ep.summary) + "\n")
    return files
