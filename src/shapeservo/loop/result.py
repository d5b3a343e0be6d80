"""What one episode produced: :class:`Episode` (the per-step log, the frames, the shapes)
and its summary (converged or not, errors, limits, timings, in words what it means in 3-D).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from shapeservo.convergence import held
from shapeservo.loop.config import LoopConfig

__all__ = ["Episode", "judged", "summarise"]


@dataclass
class Episode:
    """Everything one episode produced.

    Attributes
    ----------
    log : pandas.DataFrame
        One row per control step (see :func:`run_episode` for the columns).
    summary : dict
        Scalars: ``converged`` (under the threshold of ``success_metric``, px or mm, for
        ``hold_s``), ``final_rms_px``, ``final_rms_mm``, ``within_mm``, ``in_3d`` (what the
        result means in 3-D, in words), ``time_to_converge_s``, ``max_limit_violation``,
        ``saturated_fraction`` and more.
    frames : list of (t, image, measured centreline or None)
        Every ``frame_every``-th camera frame.
    start_image, final_image : ndarray or None
        Camera frames at the start and the end.
    target_px : ndarray (N, 2)
        Target centreline, px.
    start_px : ndarray (N, 2)
        Start centreline, px (ground truth when known).
    lyapunov : object or None
        :class:`~shapeservo.lyapunov.LyapunovCheck` of the run, for the SMC.
    """

    log: pd.DataFrame
    summary: dict[str, Any]
    frames: list[tuple[float, NDArray[np.uint8], NDArray[np.float64] | None]] = field(repr=False)
    start_image: NDArray[np.uint8] | None = field(repr=False)
    final_image: NDArray[np.uint8] | None = field(repr=False)
    target_px: NDArray[np.float64] = field(repr=False)
    start_px: NDArray[np.float64] = field(repr=False)
    final_px: NDArray[np.float64] = field(repr=False)
    lyapunov: Any = field(default=None, repr=False)


def judged(in_mm: bool, px_true: float, px: float, mm_true: float, mm: float) -> float:
    """The error a run is judged by: mm for 3-D runs, px otherwise; ground truth first."""
    if in_mm:
        return mm_true if math.isfinite(mm_true) else mm
    return px_true if math.isfinite(px_true) else px


def _truth_or_seen(log: pd.DataFrame, truth: str, seen: str) -> pd.Series:
    return log[truth] if log[truth].notna().any() else log[seen]


def _describe_3d(summary: dict[str, Any], converge_px: float, converge_mm: float) -> str:
    """In words: what the run's final error means for the cable's shape in 3-D."""
    px, mm = summary["final_rms_px"], summary["final_rms_mm"]
    mm_txt = f"{mm:.1f} mm" if math.isfinite(mm) else "an unknown distance"
    if summary["success_metric"] == "mm":
        verdict = "matched" if summary["converged"] else "not matched"
        return (
            f"3-D run, judged in 3-D: the cable's whole centreline is {mm_txt} RMS from the "
            f"target shape ({verdict} at <= {converge_mm:g} mm held {summary['hold_s']:g} s); "
            f"{px:.2f} px in the image"
        )
    if not math.isfinite(mm):
        return (
            "2-D run: an image match fixes what one camera sees, not the shape along its "
            "viewing rays; no 3-D ground truth here to say how far the shape is"
        )
    if not summary["converged"]:
        return f"not matched in the image ({px:.2f} px > {converge_px:g} px); {mm_txt} in 3-D"
    if mm <= converge_mm:
        return f"matched in the image ({px:.2f} px) and in 3-D ({mm_txt} <= {converge_mm:g} mm)"
    return (
        f"matched in the image only: {px:.2f} px, but the cable's whole centreline is "
        f"{mm_txt} RMS from the target shape in 3-D. One camera's features pin the image, "
        "not the depth along its viewing rays; servo with --features points3d (depth) or "
        "--perception stereo (two cameras) for a 3-D match"
    )


def summarise(
    log: pd.DataFrame,
    cfg: LoopConfig,
    dt: float,
    stopped_by: str,
    wall: float,
    lyap: Any,
    in_mm: bool = False,
) -> dict[str, Any]:
    px = _truth_or_seen(log, "rms_px_true", "rms_px")
    mm = _truth_or_seen(log, "rms_mm_true", "rms_mm")
    err, thr = (mm, cfg.converge_mm) if in_mm else (px, cfg.converge_px)
    converged, since = held(err.to_numpy(), thr, dt, cfg.hold_s)
    final_mm = float(mm.iloc[-1])
    ok = log["valid"]
    ctl_ms = log.loc[ok, "ms_control"]
    summary = {
        "converged": converged,
        "success_metric": "mm" if in_mm else "px",
        "converge_threshold": float(thr),
        "hold_s": float(cfg.hold_s),
        "final_rms_px": float(px.iloc[-1]),
        "initial_rms_px": float(px.iloc[0]),
        "final_rms_mm": final_mm,
        "initial_rms_mm": float(mm.iloc[0]),
        "within_mm": bool(held(mm.to_numpy(), cfg.converge_mm, dt, cfg.hold_s)[0]),
        "time_to_converge_s": float(since * dt) if since is not None else None,
        "max_limit_violation": float(log["violation"].max()),
        "saturated_fraction": float(log["saturated"].mean()),
        "steps": len(log),
        "sim_time_s": len(log) * dt,
        "wall_s": wall,
        "realtime_factor": len(log) * dt / wall if wall > 0 else math.inf,
        "stopped_by": stopped_by,
        "perception_failures": int((~ok).sum()),
        "position_scaled_fraction": float(log["position_scaled"].mean()),
        "controller_faults": int(log["fault"].sum()),
        "step_time_us_median": float(1e3 * ctl_ms.median()) if len(ctl_ms) else math.nan,
        "step_time_us_p99": float(1e3 * ctl_ms.quantile(0.99)) if len(ctl_ms) else math.nan,
        "ms_per_step_median": {
            k[3:]: float(log[k].median()) for k in log.columns if k.startswith("ms_")
        },
        "lyapunov_bound_holds": None if lyap is None else bool(lyap.holds),
        "lyapunov_parts": None if lyap is None else lyap.parts,
        "lyapunov_rate": None if lyap is None else lyap.a,
        "lyapunov_d1_max": None if lyap is None else lyap.d1_max,
        "lyapunov_noise": None if lyap is None else lyap.noise,
        "lyapunov_checked": None if lyap is None else lyap.checked,
    }
    summary["in_3d"] = _describe_3d(summary, cfg.converge_px, cfg.converge_mm)
    return summary
