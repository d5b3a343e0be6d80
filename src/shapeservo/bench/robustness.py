"""The robustness table: the benchmark repeated under each disturbance, side by side.

``shapeservo bench --disturbance none,noise=1,occlusion=0.2,camera=5 --out DIR`` runs one
ordinary, resumable benchmark per disturbance into ``DIR/<disturbance>/`` (same targets,
controllers and seeds) and writes, atomically, ``DIR/robustness.csv``, ``robustness.md``
and ``robustness.json``: success rate with its 95 % interval and final error per disturbance
and controller.
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path
from typing import Any

from shapeservo.bench.driver import BenchConfig, run_bench
from shapeservo.errors import ConfigError
from shapeservo.experiments.scenario import parse_disturbance
from shapeservo.io import atomic_write_text, format_table, write_json

__all__ = ["ROBUSTNESS_FIELDS", "run_robustness"]

ROBUSTNESS_FIELDS = (
    "success_rate",
    "success_ci_low",
    "success_ci_high",
    "final_rms_px_mean",
    "final_rms_px_median",
    "final_rms_mm_mean",
    "final_rms_mm_median",
    "success_mm_rate",
    "time_to_converge_s_median",
    "limit_violations_total",
    "t_conv_over_t_min_median",
    "t_over_mpc_paired_median",
    "recovery_s_median",
    "lyapunov_holds_rate",
    "lyapunov_fails_rate",
    "stall_events_total",
    "cond_guard_episodes",
)


def _folder(label: str) -> str:
    return label.replace("=", "_").replace("/", "_") or "none"


def run_robustness(
    config: BenchConfig,
    disturbances: list[str],
    out: str | os.PathLike[str],
    **run_kw: Any,
) -> list[dict[str, Any]]:
    """Run the benchmark of ``config`` once per disturbance; write and return the table.

    Parameters
    ----------
    config : BenchConfig
        Targets, controllers, seeds and the run configuration (its own disturbance is
        replaced by each entry of ``disturbances``).
    disturbances : list of str
        ``name=level`` strings (see :mod:`shapeservo.experiments.scenario`); ``none`` is
        the undisturbed reference.
    out : path
        Results folder; each disturbance gets its own resumable sub-folder.
    **run_kw
        Passed to :func:`~shapeservo.bench.driver.run_bench` (executor, workers, ...).
    """
    if not disturbances:
        raise ConfigError("give at least one disturbance, e.g. none,noise=1")
    parsed = [parse_disturbance(d) for d in disturbances]  # validate all before running
    labels = [label for label, _ in parsed]
    if len(set(labels)) != len(labels):
        raise ConfigError(f"disturbances repeat: {labels}")
    from shapeservo.io import folder_lock, prepare_out_dir

    out = prepare_out_dir(out, "the results folder")
    rows: list[dict[str, Any]] = []
    with folder_lock(out, "shapeservo bench (robustness sweep)"):
        cfgs = [replace(config, run=replace(config.run, disturbance=sc)) for _, sc in parsed]
        for (label, _), cfg in zip(parsed, cfgs, strict=True):  # all validated before running
            res = run_bench(cfg, out / _folder(label), **run_kw)
            for c in res.summary["controllers"]:
                rows.append(
                    {
                        "disturbance": label,
                        "controller": c["controller"],
                        "n": c["n"],
                        **{k: c.get(k) for k in ROBUSTNESS_FIELDS},
                    }
                )
            _write(out, rows, labels)
    return rows


def _write(out: Path, rows: list[dict[str, Any]], labels: list[str]) -> None:
    def fmt(v: Any) -> Any:
        return float("nan") if v is None else v

    table = [
        {
            "disturbance": r["disturbance"],
            "controller": r["controller"],
            "n": r["n"],
            "success": f"{fmt(r['success_rate']):.2f} [{fmt(r['success_ci_low']):.2f}, "
            f"{fmt(r['success_ci_high']):.2f}]",
            "final px mean": fmt(r["final_rms_px_mean"]),
            "final px median": fmt(r["final_rms_px_median"]),
            "final mm mean": fmt(r["final_rms_mm_mean"]),
            "final mm median": fmt(r["final_rms_mm_median"]),
            "within mm": fmt(r["success_mm_rate"]),
            "t conv median s": fmt(r["time_to_converge_s_median"]),
            "violations": r["limit_violations_total"],
            "t/t_min median": fmt(r.get("t_conv_over_t_min_median")),
            "t/t_mpc paired median": fmt(r.get("t_over_mpc_paired_median")),
            "recovery s median": fmt(r.get("recovery_s_median")),
            "Lyapunov holds (ok)": fmt(r.get("lyapunov_holds_rate")),
            "Lyapunov fails (failed)": fmt(r.get("lyapunov_fails_rate")),
            "stalls": r.get("stall_events_total", 0),
            "cond guard episodes": r.get("cond_guard_episodes", 0),
        }
        for r in rows
    ]
    md = format_table(table, floatfmt=".2f")
    atomic_write_text(out / "robustness.md", md + "\n")
    keys = list(rows[0].keys()) if rows else []
    csv = [",".join(keys)] + [
        ",".join("" if r[k] is None else str(r[k]) for k in keys) for r in rows
    ]
    atomic_write_text(out / "robustness.csv", "\n".join(csv) + "\n")
    write_json(out / "robustness.json", {"disturbances": labels, "rows": rows, "table_md": md})
