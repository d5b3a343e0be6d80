"""``shapeservo run``: one closed-loop episode on a scene, with its results folder."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from tqdm import tqdm

from shapeservo.control import make_controller
from shapeservo.experiments.config import RunConfig
from shapeservo.features import make_features
from shapeservo.loop import Episode, run_episode

__all__ = ["run"]


def run(
    config: RunConfig, out: Path | None = None, progress: bool = True, verbose: bool = True
) -> Episode:
    """Draw a reachable target, servo the cable to it, write the report to ``out``.

    Parameters
    ----------
    config : RunConfig
        The run (scene, loop, controller, estimator, features, seed).
    out : Path, optional
        Results folder; nothing is written when ``None``.
    progress : bool
        Show a progress bar on stderr.
    verbose : bool
        Print what happens and the summary.
    """
    from shapeservo.report.run_report import format_summary, write_run_report
    from shapeservo.sim import CableWorld
    from shapeservo.sim.targets import make_targets

    say = print if verbose else (lambda *a, **k: None)
    wall0 = time.perf_counter()
    world = CableWorld(config.world)
    try:
        target = make_targets(
            None,
            1,
            seed=config.seed,
            min_rms_px=config.target_min_rms_px,
            max_rms_px=config.target_max_rms_px,
            camera=config.loop.camera,
            world=world,
        )[0]
        say(
            f"target (seed {config.seed}): {target.meta['rms_px_from_start']:.1f} px RMS from the "
            f"start shape; controller {config.controller}, estimator {config.estimator_name}, "
            f"features {config.features}"
        )
        world.reset()
        fmap = make_features(config.features, **dict(config.feature_params))
        lo, hi = world.velocity_limits()
        ctl = make_controller(
            config.controller,
            n_features=fmap.dim,
            n_joints=lo.size,
            dt=config.world.dt,
            u_min=tuple(lo),
            u_max=tuple(hi),
            estimator=config.estimator_name,
            controller_params=config.controller_params,
            estimator_params=config.resolved_estimator_params,
        )
        bar: Any = None
        if progress:
            bar = tqdm(total=round(config.loop.duration, 2), unit="s", desc="servoing", leave=False)

        def tick(t: float, err: float) -> None:
            if bar is not None:
                bar.n = round(min(t, config.loop.duration), 2)
                bar.set_postfix_str(f"rms {err:6.2f} px", refresh=False)
                bar.refresh()

        ep = run_episode(
            world,
            target.centreline_px,
            ctl,
            fmap,
            config.loop,
            target_3d=target.centreline_3d,
            progress=tick,
        )
        if bar is not None:
            bar.close()
    finally:
        world.close()
    ep.summary["target_seed"] = config.seed
    ep.summary["target_rms_px_from_start"] = float(target.meta["rms_px_from_start"])
    ep.summary["total_wall_s"] = time.perf_counter() - wall0
    if out is not None:
        write_run_report(ep, out, config.to_dict(), config.loop.converge_px)
        say(f"results in {out}/")
    say(format_summary(ep.summary))
    return ep
