"""``shapeservo run``: one closed-loop episode on a scene, with its results folder."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from tqdm import tqdm

from shapeservo.experiments.config import RunConfig
from shapeservo.experiments.episode import run_configured
from shapeservo.loop import Episode

__all__ = ["run"]


def run(
    config: RunConfig, out: Path | None = None, progress: bool = True, verbose: bool = True
) -> Episode:
    """Draw a reachable target, servo the cable to it, write the report to ``out``.

    Parameters
    ----------
    config : RunConfig
        The run (scene, loop, controller, estimator, features, disturbance, seed).
    out : Path, optional
        Results folder; nothing is written when ``None``.
    progress : bool
        Show a progress bar on stderr.
    verbose : bool
        Print what happens and the summary.
    """
    from shapeservo.report.run_report import format_summary, write_run_report

    say = print if verbose else (lambda *a, **k: None)
    wall0 = time.perf_counter()
    say(
        f"controller {config.controller}, estimator {config.estimator_name}, features "
        f"{config.features}, perception {config.perception_kind}, target seed {config.seed}"
        + (f", disturbance {config.disturbance.to_dict()}" if config.disturbance.active else "")
    )
    bar: Any = None
    if progress:
        bar = tqdm(total=round(config.loop.duration, 2), unit="s", desc="servoing", leave=False)

    def tick(t: float, err: float) -> None:
        if bar is not None:
            bar.n = round(min(t, config.loop.duration), 2)
            bar.set_postfix_str(f"rms {err:6.2f} px", refresh=False)
            bar.refresh()

    try:
        ep, _ = run_configured(config, progress=tick)
    finally:
        if bar is not None:
            bar.close()
    ep.summary["total_wall_s"] = time.perf_counter() - wall0
    say(f"target: {ep.summary['target_rms_px_from_start']:.1f} px RMS from the start shape")
    if out is not None:
        write_run_report(ep, out, config.to_dict(), config.loop.converge_px)
        say(f"results in {out}/")
    say(format_summary(ep.summary))
    return ep
