"""``shapeservo perf episode``: where the wall time of one image episode goes.

Runs the default scene's episode (``shapeservo run`` without the report: rendered camera
images, exploration included) for a few target seeds and splits each episode's wall time
into stages:

- ``setup``: scene, target, controller;
- ``exploration``: the exploratory moves that give the initial Jacobian;
- per control step, the loop's stages (their ``ms_*`` log columns): ``render``,
  ``perceive``, ``features``, ``score`` (the errors, ground truth included), ``estimate``
  (the Jacobian update), ``control`` (the control law), ``safety`` (the safety rules),
  ``physics`` (the world's step), ``logging`` (the step's log row) and ``other`` (the loop
  itself);
- ``report``: writing the results folder of ``shapeservo run`` (timed once, first seed).

A warm-up episode runs first, untimed, so that loading the compiled kernels is not counted.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from shapeservo.perf.output import publish

__all__ = ["perf_episode", "time_episode"]

_STEP_STAGES = (
    "render",
    "perceive",
    "features",
    "score",
    "estimate",
    "control",
    "safety",
    "physics",
    "logging",
)
#: the loop's log column of each stage (``shapeservo.loop.runner``)
_COLUMNS = {
    "render": "ms_render",
    "perceive": "ms_perceive",
    "features": "ms_features",
    "score": "ms_score",
    "estimate": "ms_estimate",
    "control": "ms_command",
    "safety": "ms_safety",
    "physics": "ms_physics",
    "logging": "ms_log",
}


def time_episode(config: Any, report_dir: Path | None = None) -> dict[str, Any]:
    """Run one configured episode and return its wall time split by stage (s).

    Parameters
    ----------
    config : RunConfig
        The episode (``shapeservo run``'s configuration).
    report_dir : Path, optional
        Also write the run's report there and time it.
    """
    from shapeservo.episode.assemble import run_configured

    t0 = time.perf_counter()
    ep, _ = run_configured(config)
    wall = time.perf_counter() - t0
    s, log = ep.summary, ep.log
    stages = {k: log[col].sum() / 1e3 for k, col in _COLUMNS.items()}
    explore = float(s["explore_wall_s"])
    loop_wall = float(s["wall_s"])
    out: dict[str, Any] = {
        "wall_s": wall,
        "sim_s": float(s["sim_time_s"]) + float(s["explore_s"]),
        "steps": int(s["steps"]),
        "converged": bool(s["converged"]),
        "final_rms_px": float(s["final_rms_px"]),
        "stages_s": {
            "setup": wall - explore - loop_wall,
            "exploration": explore,
            **{k: stages[k] for k in _STEP_STAGES},
            "other": loop_wall - sum(stages[k] for k in _STEP_STAGES),
        },
    }
    if report_dir is not None:
        from shapeservo.report.run_report import write_run_report

        t1 = time.perf_counter()
        write_run_report(ep, report_dir, config.to_dict(), converge_px=config.loop.converge_px)
        out["stages_s"]["report"] = time.perf_counter() - t1
    return out


def perf_episode(
    seeds: Sequence[int] = (0, 1, 2, 3, 4),
    json_path: Path | None = None,
    say: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Time the default scene's image episode over target ``seeds``; print a table.

    Returns (and writes to ``json_path``) ``median_s`` and ``p90_s`` (wall time of one whole
    episode, exploration included, s), ``realtime_factor`` (simulated s per wall s, all
    episodes together), the per-episode records and the stage table.
    """
    from dataclasses import replace

    from shapeservo.experiments.config import RunConfig

    base = RunConfig()
    base = replace(base, loop=replace(base.loop, frame_every=0))
    say("warm-up episode (loads the compiled kernels; not timed) ...")
    time_episode(replace(base, loop=replace(base.loop, duration=0.5)))
    episodes = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, seed in enumerate(seeds):
            cfg = replace(base, seed=int(seed))
            if i == 0:  # the report needs the kept frames, as `shapeservo run` keeps them
                cfg = replace(cfg, loop=replace(cfg.loop, frame_every=RunConfig().loop.frame_every))
            rec = time_episode(cfg, Path(tmp) / "report" if i == 0 else None)
            rec["seed"] = int(seed)
            episodes.append(rec)
            say(
                f"  seed {seed}: {rec['wall_s']:.2f} s wall, {rec['sim_s']:.1f} s simulated, "
                f"{rec['steps']} steps, final {rec['final_rms_px']:.2f} px"
            )
    walls = [e["wall_s"] for e in episodes]
    names = list(episodes[0]["stages_s"])
    rows = []
    for name in names:
        per_ep = [e["stages_s"][name] for e in episodes if name in e["stages_s"]]
        row = {"stage": name, "s_per_episode_median": statistics.median(per_ep)}
        if name in _STEP_STAGES or name == "other":
            row["ms_per_step"] = (
                1e3 * sum(per_ep) / sum(e["steps"] for e in episodes if name in e["stages_s"])
            )
        else:
            row["ms_per_step"] = float("nan")
        row["share_pct"] = 100.0 * sum(per_ep) / sum(walls[: len(per_ep)])
        rows.append(row)
    result = {
        "median_s": statistics.median(walls),
        "p90_s": float(np.percentile(walls, 90)),
        "realtime_factor": sum(e["sim_s"] for e in episodes) / sum(walls),
        "seeds": [int(s) for s in seeds],
        "episodes": episodes,
        "stages": rows,
    }
    publish(
        result,
        rows,
        notes=[
            f"episode wall time: median {result['median_s']:.2f} s, p90 {result['p90_s']:.2f} s; "
            f"{result['realtime_factor']:.2f} simulated s per wall s "
            "(report timed on the first seed only)"
        ],
        json_path=json_path,
        say=say,
        table_in_json=True,
    )
    return result
