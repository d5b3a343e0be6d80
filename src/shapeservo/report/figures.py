"""Figures of the method itself (not of a run)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from shapeservo.io import atomic_write_bytes, figure_bytes
from shapeservo.saturation import ErfSaturation, HardClip, TanhSaturation

__all__ = ["px_mm_figure", "saturation_figure"]


def saturation_figure(out: Path, u_max: float = 5.0, u_min: float = -6.0) -> Path:
    """The paper's Fig. 1: ``v(t) = 10 sin 2t`` through hard, erf and tanh saturation.

    Parameters
    ----------
    out : Path
        Image file to write (format from the suffix: .png, .pdf, .svg).
    u_max, u_min : float
        The limits (rad/s), the paper's 5 and -6 by default.
    """
    out = Path(out)
    t = np.linspace(0.0, 3.0 * np.pi, 1500)
    v = 10.0 * np.sin(2.0 * t)
    models = {
        "hard clip (eq. 21)": HardClip([u_min], [u_max]),
        "erf, asymmetric (eq. 23, corrected)": ErfSaturation([u_min], [u_max]),
        "tanh, asymmetric": TanhSaturation([u_min], [u_max]),
    }
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [2, 1]})
    ax.plot(t, v, color="0.6", lw=1, ls="--", label="commanded v = 10 sin 2t")
    for (name, g), style in zip(models.items(), ["-", "-", ":"], strict=True):
        ax.plot(t, g._numpy(v[:, None])[:, 0], ls=style, lw=1.8, label=name)
    for lim in (u_max, u_min):
        ax.axhline(lim, color="k", lw=0.6)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("joint velocity [rad/s]")
    ax.set_title(f"Saturation with asymmetric limits u_max = {u_max:g}, u_min = {u_min:g}")
    ax.set_ylim(-14, 14)
    ax.legend(loc="upper center", fontsize=8, ncol=2, framealpha=0.9)
    vv = np.linspace(-20, 20, 801)
    ax2.plot(vv, vv, color="0.6", lw=1, ls="--")
    for (name, g), style in zip(models.items(), ["-", "-", ":"], strict=True):
        ax2.plot(vv, g._numpy(vv[:, None])[:, 0], ls=style, lw=1.8, label=name.split(" (")[0])
    ax2.set_ylim(u_min * 1.3, u_max * 1.3)
    ax2.set_xlabel("v [rad/s]")
    ax2.set_ylabel("u = g(v) [rad/s]")
    ax2.set_title("u = g(v)")
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    data = figure_bytes(fig, out.suffix.lstrip(".") or "png", dpi=120)
    plt.close(fig)
    return atomic_write_bytes(out, data)


def px_mm_figure(
    logs: Mapping[str, Any], out: Path, converge_px: float = 2.0, converge_mm: float = 5.0
) -> Path:
    """Image error against 3-D error over episodes: what a match in pixels means in 3-D.

    Parameters
    ----------
    logs : mapping label -> step log
        :attr:`shapeservo.loop.Episode.log` tables (``t``, ``rms_px_true``, ``rms_mm_true``),
        e.g. one camera, two cameras and depth on the same target.
    out : Path
        Image file to write.
    converge_px, converge_mm : float
        The 2-D and 3-D success thresholds, drawn as dashed lines.
    """
    out = Path(out)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.6))
    for k, (label, log) in enumerate(logs.items()):
        px = np.asarray(log["rms_px_true"], dtype=float)
        mm = np.asarray(log["rms_mm_true"], dtype=float)
        t = np.asarray(log["t"], dtype=float)
        c = f"C{k}"
        ax.plot(px, mm, color=c, lw=1.3, label=label)
        ax.plot(px[:1], mm[:1], "o", color=c, ms=5)
        ax.plot(px[-1:], mm[-1:], "s", color=c, ms=7)
        ax2.semilogy(t, px, color=c, lw=1.3, label=f"{label}: px")
        ax2.semilogy(t, mm, color=c, lw=1.3, ls="--", label=f"{label}: mm")
    for a in (ax, ax2):
        a.axhline(converge_mm, color="0.3", ls=":", lw=1)
        a.grid(alpha=0.3, which="both")
    ax.axvline(converge_px, color="0.3", ls=":", lw=1)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("image RMS error, main camera [px]")
    ax.set_ylabel("3-D RMS error, whole centreline [mm]")
    ax.set_title("over an episode (o start, square end); dotted: 2 px, 5 mm", fontsize=9)
    ax.legend(fontsize=8)
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel("RMS error [px solid, mm dashed]")
    ax2.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    data = figure_bytes(fig, dpi=110)
    plt.close(fig)
    return atomic_write_bytes(out, data)
