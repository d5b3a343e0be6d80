"""Subcommands of ``shapeservo`` built on the experiments package (``run``, ``bench``)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def _run(args: argparse.Namespace) -> int:
    from shapeservo.experiments.config import load_config
    from shapeservo.experiments.run import run
    from shapeservo.experiments.scenario import parse_disturbance

    scenario = None
    if args.disturbance:
        scenario = parse_disturbance(args.disturbance, seed=args.seed or 0)[1]
    cfg = load_config(args.config).with_overrides(
        disturbance=scenario,
        seed=args.seed,
        controller=args.controller,
        estimator=args.estimator,
        features=args.features,
        perception=args.perception,
        loop_perfect_perception=True if args.perfect_perception else None,
        loop_duration=args.duration,
    )
    run(cfg, Path(args.out), progress=not args.no_progress)
    return 0


def add_subcommands(sub: Any) -> None:
    """Register ``run`` (and ``bench`` when available) on the CLI's subparsers."""
    from shapeservo.control import CONTROLLERS
    from shapeservo.estimation import ESTIMATORS
    from shapeservo.experiments.config import PERCEPTIONS
    from shapeservo.features import FEATURES

    p = sub.add_parser("run", help="one closed-loop episode on the default scene, with a report")
    p.add_argument("--config", default=None, help="TOML or YAML run configuration")
    p.add_argument("--out", default="results/run", help="results folder (default results/run)")
    p.add_argument("--seed", type=int, default=None, help="seed of the target")
    p.add_argument("--controller", choices=[*sorted(CONTROLLERS), "mpc"], default=None)
    p.add_argument("--estimator", choices=sorted(ESTIMATORS), default=None)
    p.add_argument("--features", choices=sorted(FEATURES), default=None)
    p.add_argument("--duration", type=float, default=None, help="time budget, s")
    p.add_argument(
        "--perception",
        choices=list(PERCEPTIONS),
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
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)

    from shapeservo.experiments.bench_cli import add_bench_parser

    add_bench_parser(sub)
