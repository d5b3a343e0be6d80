"""Subcommands of ``shapeservo`` built on the experiments package (``run``, ``bench``,
``config``). Each ``add_*_parser`` registers one subcommand; handlers import the heavy parts
only when they run."""

from __future__ import annotations

import argparse
from typing import Any

from shapeservo.bench.cli import add_bench_parser, add_world_argument, positive_float
from shapeservo.errors import ConfigError
from shapeservo.experiments.cli_args import int_in


def _run(args: argparse.Namespace) -> int:
    from shapeservo.episode.run import run
    from shapeservo.experiments.config import load_config
    from shapeservo.experiments.scenario import parse_disturbance

    scenario = None
    if args.disturbance is not None:
        scenario = parse_disturbance(args.disturbance, seed=args.seed or 0)[1]
    cfg = load_config(args.config, world_factory=args.world).with_overrides(
        disturbance=scenario,
        seed=args.seed,
        controller=args.controller,
        estimator=args.estimator,
        features=args.features,
        sensing=args.perception,
        loop_perfect_perception=True if args.perfect_perception else None,
        loop_duration=args.duration,
    )
    # run() checks and claims --out before any work
    run(cfg, args.out, progress=not args.no_progress, overwrite=args.overwrite, record=args.record)
    return 0


def add_run_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``run`` on the CLI's subparsers; returns its parser."""
    from shapeservo.control import CONTROLLERS
    from shapeservo.estimation import ESTIMATORS
    from shapeservo.experiments.config import SENSING
    from shapeservo.features import FEATURES

    p = sub.add_parser(
        "run",
        help="one closed-loop episode on the default scene, with a report",
        description="One closed-loop episode on the default scene: draw a reachable target, "
        "servo the cable to it, write plots, overlays, an animation and the log into --out. "
        "See docs/closed-loop.md and, for --config, docs/config.md.",
    )
    p.add_argument(
        "--config",
        default=None,
        help="TOML, YAML or JSON run configuration (a run's config.json replays it; "
        "template: shapeservo config template)",
    )
    p.add_argument("--out", default="results/run", help="results folder (default results/run)")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the previous run's files in --out (without it, a non-empty --out is refused)",
    )
    p.add_argument("--seed", type=int_in(0, 2**63 - 1), default=None, help="seed of the target")
    p.add_argument("--controller", choices=sorted(CONTROLLERS), default=None)
    p.add_argument("--estimator", choices=sorted(ESTIMATORS), default=None)
    p.add_argument("--features", choices=sorted(FEATURES), default=None)
    p.add_argument("--duration", type=positive_float, default=None, help="time budget, s")
    p.add_argument(
        "--perception",
        choices=list(SENSING),
        default=None,
        help="how the cable is seen: image (one camera), depth (RGB-D sensor model, for "
        "points3d), stereo (two uncalibrated colour cameras); auto (default) picks image "
        "for 2-D features and depth for points3d",
    )
    p.add_argument(
        "--perfect-perception",
        action="store_true",
        help="use the simulator's ground-truth centreline instead of the camera image",
    )
    p.add_argument(
        "--disturbance",
        default=None,
        metavar="NAME=LEVEL",
        help="a disturbance scenario, e.g. noise=1, occlusion=0.2, camera=5 "
        "(see shapeservo.experiments.scenario)",
    )
    add_world_argument(p)
    p.add_argument(
        "--record",
        default=None,
        metavar="FILE.mcap",
        help="also record the episode into a ROS 2 bag (MCAP): camera image, joint states, "
        "centreline, target, commanded and applied velocities (docs/recording.md)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)
    return p


def _config(args: argparse.Namespace) -> int:
    from shapeservo.experiments.config_doc import reference_markdown, template_toml

    text = template_toml() if args.what == "template" else reference_markdown()
    if args.out is None:
        print(text, end="")
        return 0
    from shapeservo.io import atomic_write_text, check_out_file

    path = atomic_write_text(check_out_file(args.out, "--out"), text)
    print(f"wrote {path}")
    return 0


def add_config_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``config`` on the CLI's subparsers; returns its parser."""
    p = sub.add_parser(
        "config",
        help="print the run configuration's commented template or its key reference",
        description="template: a TOML file with every key at its default, commented "
        "(examples/run.toml); reference: the markdown key reference (docs/config.md).",
    )
    p.add_argument("what", choices=["template", "reference"])
    p.add_argument("--out", default=None, help="write to this file instead of printing")
    p.set_defaults(func=_config)
    return p


def _replay(args: argparse.Namespace) -> int:
    from shapeservo.episode.replay import replay
    from shapeservo.ros2bag import bag_status

    if not 0 <= args.tolerance <= 10:  # NaN fails too
        raise ConfigError(f"--tolerance must be in [0, 10] rad/s, got {args.tolerance}")
    r = replay(args.bag)
    status = bag_status(args.bag)
    diff = r.max_abs_diff
    same = diff <= args.tolerance
    print(
        f"replayed {r.steps} steps of {args.bag}"
        + ("" if status.get("complete") else f" (the bag is incomplete: {status.get('reason')})")
    )
    print(
        f"applied joint velocities: largest difference {diff:.3g} rad/s "
        + ("(the same commands)" if same else f"(above the tolerance {args.tolerance:g} rad/s)")
    )
    if not same:
        import numpy as np

        bad = np.nonzero(np.abs(r.replayed_u - r.recorded_u).max(axis=1) > args.tolerance)[0]
        print(f"first step that differs: {int(bad[0])} (t = {bad[0] * r.dt:.3f} s)")
    return 0 if same else 1


def add_replay_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``replay`` on the CLI's subparsers; returns its parser."""
    p = sub.add_parser(
        "replay",
        help="replay a recorded run (run --record) through its perception and controller",
        description="Run the frames of a bag recorded by `shapeservo run --record` through "
        "the same perception and controller again and compare the commands with the recorded "
        "ones (exit 1 when they differ). See docs/recording.md.",
    )
    p.add_argument("bag", help="the recorded run (.mcap)")
    p.add_argument(
        "--tolerance",
        type=float,
        default=0.0,
        help="largest difference of an applied joint velocity that counts as the same, "
        "rad/s (0-10, default 0)",
    )
    p.set_defaults(func=_replay)
    return p


def add_subcommands(sub: Any) -> None:
    """Register ``run``, ``bench``, ``config`` and ``replay`` on the CLI's subparsers."""
    add_run_parser(sub)
    add_bench_parser(sub)
    add_config_parser(sub)
    add_replay_parser(sub)
