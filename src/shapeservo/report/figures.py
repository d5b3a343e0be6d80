"""Figures of the method itself (not of a run)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from shapeservo.io import atomic_write_bytes, figure_bytes
from shapeservo.saturation import ErfSaturation, HardClip, TanhSaturation

__all__ = ["saturation_figure"]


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
