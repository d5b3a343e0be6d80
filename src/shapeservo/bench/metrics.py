"""Benchmark metrics: per episode (from the step log) and per controller (with intervals).

Definitions (also in docs/benchmark.md). ``E_k`` is the ground-truth RMS distance (px) between
the cable's projected centreline and the target, ``E_0`` before the first command and ``E_k``
after the ``k``-th control step, at time ``t_k = k dt``; ``thr`` is ``converge_px``. ``M_k``
is the same in 3-D: the whole-centreline RMS distance (mm) to the target shape.

success
    The run's own criterion (``success_metric``): for 2-D runs ``success_px``, for 3-D runs
    (3-D features) ``success_mm``.
success_px
    The episode ended (budget spent, or early stop) with ``E_k <= thr`` over its last
    ``hold_s`` (see :mod:`shapeservo.convergence`): a last step that dips under the
    threshold after an excursion does not count.
success_mm
    The same with ``M_k <= converge_mm`` (5 mm), for every run that knows its 3-D error.
time_to_converge_s
    Smallest ``t_j`` with the run's error under its threshold for every ``k >= j`` (entered
    the band for good); ``None`` unless successful.
overshoot_px
    Largest rise of the error above its running minimum, ``max_k (E_k - min_{j<=k} E_j)``
    (0 for a monotone decrease); ``overshoot_pct`` is the same in % of ``E_0``.
saturated_fraction
    Fraction of control steps in which some joint's designed command ``v_j`` reached its
    limit within 0.1 % (``v_j >= 0.999 u_max,j`` or ``v_j <= 0.999 u_min,j``).
chattering
    Total variation of the applied input per second, ``sum_{k>=1} ||u_k - u_{k-1}||_1 / T``
    (rad/s per s), ``T`` the servoing time.
limit_violations
    Control steps in which the controller's output left ``[u_min, u_max]`` (must be 0);
    ``max_limit_violation`` is the largest excess, rad/s.
t_min_s
    A lower bound on the time to reach the target's joint configuration ``q*`` from the
    start ``q_0`` under the asymmetric velocity limits, ``max_i abs(q*_i - q_0,i) /
    m_i`` with ``m_i = u_max,i`` where ``q*_i > q_0,i`` else ``-u_min,i``. It bounds that
    configuration only: the image target may be matched by another one.
    ``t_conv_over_t_min`` is ``time_to_converge_s / t_min_s`` (episodes without an event).
event_t_s / recovery_s
    With a scheduled event (a camera move): its time, and the time from it until the error
    entered the band for good (0 if the event never took it out; ``None`` unless
    successful).
step_time_us_median / _p99
    Median / 99th percentile of the wall time of one ``controller.step()`` (estimator
    update + law + saturation), microseconds, over the steps with a valid measurement.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from shapeservo.convergence import held
from shapeservo.io import figure_bytes

__all__ = [
    "SATURATION_TOL",
    "bootstrap_interval",
    "episode_metrics",
    "min_time_to",
    "plot_error_distributions",
    "plot_success_vs_time",
    "summarise",
    "wilson_interval",
]

#: Relative tolerance of "at the limit" for the saturated fraction.
SATURATION_TOL = 1e-3
_Z95 = 1.959963984540054


def _cols(log: pd.DataFrame, prefix: str) -> NDArray[np.float64]:
    names = [c for c in log.columns if c.startswith(prefix) and c[len(prefix) :].isdigit()]
    names.sort(key=lambda c: int(c[len(prefix) :]))
    return log[names].to_numpy(dtype=np.float64)


def episode_metrics(
    log: pd.DataFrame,
    start_error_px: float,
    dt: float,
    converge_px: float,
    *,
    hold_s: float = 0.0,
    converge_mm: float = 5.0,
    metric: str = "px",
    target_q: ArrayLike | None = None,
    event_t: float | None = None,
) -> dict[str, Any]:
    """Metrics of one episode from its step log (see the module docstring).

    Parameters
    ----------
    log : pandas.DataFrame
        :attr:`shapeservo.loop.Episode.log`.
    start_error_px : float
        Ground-truth RMS error before the first command, px.
    dt : float
        Control period, s.
    converge_px : float
        Success threshold of 2-D runs, px.
    hold_s : float
        Time the error must stay under the threshold at the end, s.
    converge_mm : float
        Success threshold in 3-D, mm.
    metric : {"px", "mm"}
        Which criterion is the run's ``success`` (``"mm"`` for 3-D runs).
    target_q : array_like (q,), optional
        The target's joint configuration (rad), for ``t_min_s``.
    event_t : float, optional
        Time of the scheduled event (s), for ``recovery_s``.

    Returns
    -------
    dict
        Flat, JSON-able (``None`` where undefined).
    """
    if metric not in ("px", "mm"):
        raise ValueError(f"metric must be 'px' or 'mm', got {metric!r}")
    err = log["rms_px_true"] if log["rms_px_true"].notna().any() else log["rms_px"]
    E = np.concatenate([[float(start_error_px)], err.to_numpy(dtype=np.float64)])
    n = len(log)
    final = float(E[-1])
    mm_col = log["rms_mm_true"]
    if not mm_col.notna().any() and "rms_mm" in log:
        mm_col = log["rms_mm"]
    mm = mm_col.to_numpy(dtype=np.float64)
    success_px, k_px = held(E[1:], converge_px, dt, hold_s)
    success_mm, k_mm = held(mm, converge_mm, dt, hold_s)
    success, k = (success_mm, k_mm) if metric == "mm" else (success_px, k_px)
    # E has E_0 in front of the log's rows: row k is E_{k+1}, at t_{k+1}
    ttc: float | None = None if k is None else (k + 1) * dt
    finite = np.where(np.isfinite(E), E, np.inf)
    run_min = np.minimum.accumulate(finite)
    rise = np.where(np.isfinite(E), E - run_min, 0.0)
    overshoot = float(max(0.0, np.max(rise)))
    v, u = _cols(log, "v_"), _cols(log, "u_")
    lo, hi = _cols(log, "u_min_"), _cols(log, "u_max_")
    tol = 1.0 - SATURATION_TOL
    sat = np.any((v >= tol * hi) | (v <= tol * lo), axis=1)
    T = n * dt
    tv = float(np.abs(np.diff(u, axis=0)).sum()) if n > 1 else 0.0
    excess = np.maximum(u - hi, lo - u).max(axis=1) if n else np.zeros(0)
    viol = log["violation"].to_numpy(dtype=np.float64)
    per_step = np.maximum(viol, np.maximum(excess, 0.0))
    ok = (log["status"] == "ok").to_numpy()
    ctl_us = 1e3 * log.loc[ok, "ms_control"].to_numpy(dtype=np.float64)
    t_min = None
    if target_q is not None and n:
        t_min = min_time_to(_cols(log, "q_")[0], target_q, lo[0], hi[0])
    return {
        "success": success,
        "success_metric": metric,
        "success_px": success_px,
        "success_mm": success_mm,
        "initial_rms_px": float(E[0]),
        "final_rms_px": final,
        "initial_rms_mm": float(mm[0]) if n and np.isfinite(mm[0]) else None,
        "final_rms_mm": float(mm[-1]) if n and np.isfinite(mm[-1]) else None,
        "time_to_converge_s": ttc,
        "overshoot_px": overshoot,
        "overshoot_pct": 100.0 * overshoot / E[0] if E[0] > 0 else None,
        "saturated_fraction": float(sat.mean()) if n else 0.0,
        "chattering": tv / T if T > 0 else 0.0,
        "limit_violations": int(np.count_nonzero(per_step > 0.0)),
        "max_limit_violation": float(per_step.max()) if n else 0.0,
        "step_time_us_median": float(np.median(ctl_us)) if ctl_us.size else None,
        "step_time_us_p99": float(np.quantile(ctl_us, 0.99)) if ctl_us.size else None,
        "steps": n,
        "sim_time_s": T,
        "t_min_s": t_min,
        # with an event, the time to converge includes the recovery: no ratio
        "t_conv_over_t_min": ttc / t_min if ttc is not None and t_min and event_t is None else None,
        "event_t_s": event_t,
        "recovery_s": None if event_t is None or ttc is None else max(0.0, ttc - event_t),
    }


def min_time_to(q0: ArrayLike, q_target: ArrayLike, u_min: ArrayLike, u_max: ArrayLike) -> float:
    """``max_i abs(dq_i) / m_i`` (s): the least time from ``q0`` to ``q_target`` (rad) with
    joint speeds within ``[u_min, u_max]`` (rad/s), ``m_i = u_max,i`` for ``dq_i > 0`` else
    ``-u_min,i``. A bound for that configuration (the image target may have others)."""
    dq = np.asarray(q_target, dtype=np.float64) - np.asarray(q0, dtype=np.float64)
    m = np.where(dq > 0, np.asarray(u_max, dtype=np.float64), -np.asarray(u_min, dtype=float))
    return float(np.max(np.abs(dq) / m)) if dq.size else 0.0


# ---------------------------------------------------------------------------- intervals
def wilson_interval(k: int, n: int, z: float = _Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``k / n`` (95 % by default)."""
    if n <= 0:
        return (math.nan, math.nan)
    p = k / n
    d = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / d
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, centre - half), min(1.0, centre + half))


def bootstrap_interval(
    x: Sequence[float] | NDArray[np.float64],
    level: float = 0.95,
    n_resamples: int = 4000,
    seed: int = 0,
) -> tuple[float, float]:
    """Percentile-bootstrap confidence interval of the mean (NaN for fewer than 2 values).

    The resampled means lie between the smallest and the largest value, so the interval
    respects the range of what it bounds (never below 0 for an error), unlike a Student-t
    interval on a small, skewed sample. Deterministic (fixed ``seed``).
    """
    a = np.asarray([v for v in x if v is not None and math.isfinite(v)], dtype=np.float64)
    if a.size < 2:
        return (math.nan, math.nan)
    rng = np.random.default_rng(seed)
    means = a[rng.integers(0, a.size, size=(n_resamples, a.size))].mean(axis=1)
    lo, hi = np.quantile(means, [0.5 - level / 2, 0.5 + level / 2])
    return (float(lo), float(hi))


def _vals(recs: Sequence[Mapping[str, Any]], key: str) -> NDArray[np.float64]:
    return np.asarray(
        [r[key] for r in recs if r.get(key) is not None and math.isfinite(r[key])],
        dtype=np.float64,
    )


def _mean(a: NDArray[np.float64]) -> float | None:
    return float(a.mean()) if a.size else None


def _median(a: NDArray[np.float64]) -> float | None:
    return float(np.median(a)) if a.size else None


def summarise(records: Sequence[Mapping[str, Any]], controllers: Sequence[str]) -> list[dict]:
    """One row per controller (in ``controllers`` order) of aggregated metrics.

    Success counts an episode that raised (``error`` not null) as a failure; the error-based
    means are over the episodes that ran.

    Returns
    -------
    list of dict
        ``controller``, ``n``, ``n_error``, ``success_rate`` with ``success_ci_low/high``
        (95 % Wilson), ``final_rms_px_mean`` with ``_ci_low/high`` (95 % percentile
        bootstrap of the mean, :func:`bootstrap_interval`) and
        ``final_rms_px_median``, ``final_rms_mm_mean`` with its interval and
        ``final_rms_mm_median``, ``success_mm_rate`` with ``success_mm_ci_low/high`` (under
        ``converge_mm`` held ``hold_s``, whatever the run's own criterion),
        ``time_to_converge_s_median`` (successful episodes), ``overshoot_px_mean``,
        ``saturated_fraction_mean``, ``chattering_mean``, ``limit_violations_total``,
        ``max_limit_violation``, ``step_time_us_median`` (median over episodes of their
        median) and ``step_time_us_p99`` (median over episodes of their p99);
        ``t_conv_over_t_min_median`` and ``recovery_s_median`` (successful episodes),
        ``lyapunov_holds_rate`` (of the successful episodes with a Lyapunov check, the
        fraction where the bound held; ``None`` without any), ``lyapunov_fails_rate`` (the
        same over the failed ones), ``stall_events_total`` and ``cond_guard_episodes``
        (episodes in which the conditioning guard fired), ``t_over_mpc_paired_median``
        (median over the targets and seeds on which both this controller and ``mpc``
        succeeded of the ratio of their times to converge; ``None`` without ``mpc``) with
        ``n_paired``.
    """
    ref = {
        (r.get("target_id"), r.get("seed")): r.get("time_to_converge_s")
        for r in records
        if r["controller"] == "mpc" and r.get("success") and r.get("error") is None
    }
    rows = []
    for c in controllers:
        recs = [r for r in records if r["controller"] == c]
        ran = [r for r in recs if r.get("error") is None]
        paired = [
            r["time_to_converge_s"] / ref[(r.get("target_id"), r.get("seed"))]
            for r in ran
            if r.get("success") and ref.get((r.get("target_id"), r.get("seed")))
        ]
        n = len(recs)
        k = sum(1 for r in ran if r.get("success"))
        lo, hi = wilson_interval(k, n)
        k_mm = sum(1 for r in ran if r.get("success_mm"))
        smm_lo, smm_hi = wilson_interval(k_mm, n)
        px = _vals(ran, "final_rms_px")
        mm = _vals(ran, "final_rms_mm")
        px_lo, px_hi = bootstrap_interval(px)
        mm_lo, mm_hi = bootstrap_interval(mm)
        viol = _vals(ran, "limit_violations")
        maxv = _vals(ran, "max_limit_violation")
        rows.append(
            {
                "controller": c,
                "n": n,
                "n_error": n - len(ran),
                "success_rate": k / n if n else None,
                "success_ci_low": lo,
                "success_ci_high": hi,
                "final_rms_px_mean": _mean(px),
                "final_rms_px_ci_low": px_lo,
                "final_rms_px_ci_high": px_hi,
                "final_rms_px_median": _median(px),
                "final_rms_mm_mean": _mean(mm),
                "final_rms_mm_ci_low": mm_lo,
                "final_rms_mm_ci_high": mm_hi,
                "final_rms_mm_median": _median(mm),
                "success_mm_rate": k_mm / n if n else None,
                "success_mm_ci_low": smm_lo,
                "success_mm_ci_high": smm_hi,
                "time_to_converge_s_median": _median(_vals(ran, "time_to_converge_s")),
                "overshoot_px_mean": _mean(_vals(ran, "overshoot_px")),
                "saturated_fraction_mean": _mean(_vals(ran, "saturated_fraction")),
                "chattering_mean": _mean(_vals(ran, "chattering")),
                "limit_violations_total": int(viol.sum()) if viol.size else 0,
                "max_limit_violation": float(maxv.max()) if maxv.size else 0.0,
                "step_time_us_median": _median(_vals(ran, "step_time_us_median")),
                "step_time_us_p99": _median(_vals(ran, "step_time_us_p99")),
                "t_conv_over_t_min_median": _median(_vals(ran, "t_conv_over_t_min")),
                "recovery_s_median": _median(_vals(ran, "recovery_s")),
                "lyapunov_holds_rate": _rate(ran, True),
                "lyapunov_fails_rate": _rate(ran, False),
                "stall_events_total": int(_vals(ran, "stall_events").sum()),
                "t_over_mpc_paired_median": _median(np.asarray(paired)) if ref else None,
                "n_paired": len(paired),
                "cond_guard_episodes": sum(1 for r in ran if (r.get("cond_guard_events") or 0) > 0),
            }
        )
    return rows


def _rate(recs: Sequence[Mapping[str, Any]], success: bool) -> float | None:
    """Among the episodes with ``success`` and a Lyapunov check, the fraction where the
    bound held (``success=True``) or failed (``False``); ``None`` without any."""
    checked = [
        r["lyapunov_bound_holds"]
        for r in recs
        if bool(r.get("success")) == success and r.get("lyapunov_bound_holds") is not None
    ]
    if not checked:
        return None
    held = sum(1 for h in checked if h)
    return (held if success else len(checked) - held) / len(checked)


def _fmt(x: Any, spec: str) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return format(x, spec)


def table_rows(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, str]]:
    """The summary rows as short strings for the markdown table."""
    out = []
    for r in rows:
        out.append(
            {
                "controller": r["controller"],
                "n": str(r["n"]),
                "errors": str(r["n_error"]),
                "success [95% CI]": f"{_fmt(r['success_rate'], '.2f')} "
                f"[{_fmt(r['success_ci_low'], '.2f')}, {_fmt(r['success_ci_high'], '.2f')}]",
                "final px mean [95% CI]": f"{_fmt(r['final_rms_px_mean'], '.2f')} "
                f"[{_fmt(r['final_rms_px_ci_low'], '.2f')}, "
                f"{_fmt(r['final_rms_px_ci_high'], '.2f')}]",
                "final px median": _fmt(r["final_rms_px_median"], ".2f"),
                "final mm mean": _fmt(r["final_rms_mm_mean"], ".2f"),
                "final mm median": _fmt(r.get("final_rms_mm_median"), ".2f"),
                "within mm [95% CI]": f"{_fmt(r.get('success_mm_rate'), '.2f')} "
                f"[{_fmt(r.get('success_mm_ci_low'), '.2f')}, "
                f"{_fmt(r.get('success_mm_ci_high'), '.2f')}]",
                "t conv median s": _fmt(r["time_to_converge_s_median"], ".2f"),
                "overshoot px": _fmt(r["overshoot_px_mean"], ".2f"),
                "saturated": _fmt(r["saturated_fraction_mean"], ".2f"),
                "chattering rad/s2": _fmt(r["chattering_mean"], ".3f"),
                "violations": str(r["limit_violations_total"]),
                "t/t_min median": _fmt(r.get("t_conv_over_t_min_median"), ".2f"),
                "t/t_mpc paired median": _fmt(r.get("t_over_mpc_paired_median"), ".2f"),
                "recovery s median": _fmt(r.get("recovery_s_median"), ".2f"),
                "Lyapunov holds (ok) / fails (failed)": (
                    f"{_fmt(r.get('lyapunov_holds_rate'), '.2f')} / "
                    f"{_fmt(r.get('lyapunov_fails_rate'), '.2f')}"
                ),
                "stalls": str(r.get("stall_events_total", 0)),
                "cond guard episodes": str(r.get("cond_guard_episodes", 0)),
                "step us median": _fmt(r["step_time_us_median"], ".0f"),
                "step us p99": _fmt(r["step_time_us_p99"], ".0f"),
            }
        )
    return out


# -------------------------------------------------------------------------------- plots
def _png(fig: Any) -> bytes:
    return figure_bytes(fig, bbox_inches="tight")


def plot_success_vs_time(
    records: Sequence[Mapping[str, Any]], controllers: Sequence[str], duration: float
) -> bytes:
    """PNG: fraction of episodes that have converged for good by time ``t``, per controller."""
    from matplotlib.figure import Figure  # no pyplot: no global backend state

    fig = Figure(figsize=(6.4, 4.0))
    ax = fig.subplots()
    t = np.linspace(0.0, duration, 400)
    for c in controllers:
        recs = [r for r in records if r["controller"] == c]
        if not recs:
            continue
        ttc = np.asarray(
            [
                r["time_to_converge_s"]
                for r in recs
                if r.get("error") is None
                and r.get("success")
                and r.get("time_to_converge_s") is not None
            ],
            dtype=np.float64,
        )
        frac = (ttc[None, :] <= t[:, None]).sum(axis=1) / len(recs)
        ax.step(t, frac, where="post", label=f"{c} (n={len(recs)})")
    ax.set_xlabel("time since the start of servoing (s)")
    ax.set_ylabel("fraction converged")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlim(0.0, duration)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("success rate vs time")
    return _png(fig)


def plot_error_distributions(
    records: Sequence[Mapping[str, Any]], controllers: Sequence[str], converge_px: float
) -> bytes:
    """PNG: box plots of the final error (px and mm) per controller, the threshold dashed."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11.0, 4.4), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, key, unit in ((axes[0], "final_rms_px", "px"), (axes[1], "final_rms_mm", "mm")):
        data, labels = [], []
        for c in controllers:
            vals = _vals([r for r in records if r["controller"] == c and not r.get("error")], key)
            vals = vals[vals > 0] if vals.size else vals
            if vals.size:
                data.append(vals)
                labels.append(c)
        if data:
            ax.boxplot(data, showfliers=True)
            ax.set_xticks(range(1, len(labels) + 1), labels, rotation=25, ha="right")
            ax.set_yscale("log")
        if unit == "px":
            ax.axhline(converge_px, ls="--", color="0.4", lw=1, label=f"threshold {converge_px} px")
            ax.legend(fontsize=8)
        ax.set_ylabel(f"final RMS error ({unit})")
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle("final RMS error per controller (episodes that ran; box: quartiles)")
    return _png(fig)
