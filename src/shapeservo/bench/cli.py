"""The ``shapeservo bench`` subcommand: argument parser and handler (the benchmark itself is
imported when it runs)."""

from __future__ import annotations

import argparse
from typing import Any

from shapeservo.experiments.cli_args import int_in, number_in

__all__ = ["add_bench_parser", "add_world_argument", "bench_command"]

MAX_TARGETS = 10_000  # = bench_config.MAX_TARGETS
MAX_SEEDS = 10_000  # = bench_config.MAX_SEEDS
MAX_WORKERS = 1024
MAX_TIMING_STEPS = 1_000_000


_int_in = int_in
#: Longest time budget of an episode, s (= config.MAX_DURATION_S).
MAX_DURATION_S = 3600.0
#: Largest start perturbation, rad (= config.MAX_RESET_NOISE).
MAX_RESET_NOISE = 0.5
positive_float = number_in(0.0, MAX_DURATION_S, low_open=True)
_nonneg_float = number_in(0.0, MAX_RESET_NOISE)


def add_world_argument(p: argparse.ArgumentParser) -> None:
    """``--world``: the world factory (overrides ``factory`` in the config's ``[world]``)."""
    p.add_argument(
        "--world",
        default=None,
        metavar="FACTORY",
        help="where the world comes from: mujoco (the built-in MuJoCo cable, default), "
        "elastica (a PyElastica Cosserat rod, pip install 'shapeservo[elastica]'), ur (a "
        "real UR arm, pip install 'shapeservo[ur]', docs/lab.md), ur-sim (the UR adapter on "
        "a simulated controller) or package.module:callable (see docs/world.md); replaces "
        "[world] factory",
    )


def add_bench_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``bench`` on the CLI's subparsers; returns its parser."""
    from shapeservo.control import CONTROLLERS  # the parser of `run` imports it too

    every = ",".join(CONTROLLERS)  # = bench.config.BENCH_CONTROLLERS
    b = sub.add_parser(
        "bench",
        help="controllers side by side over many seeded targets (local processes or Ray)",
        description="Benchmark controllers over seeded reachable targets; resumable. "
        "See docs/benchmark.md.",
    )
    b.add_argument(
        "--targets",
        type=_int_in(1, MAX_TARGETS),
        default=100,
        help=f"targets (default 100, at most {MAX_TARGETS})",
    )
    b.add_argument(
        "--controllers",
        default=every,
        help=f"comma-separated controllers (default {every})",
    )
    b.add_argument(
        "--seeds",
        default="0",
        help=f"episode seeds: list and ranges, e.g. 0,1,5-9 (default 0, at most {MAX_SEEDS})",
    )
    b.add_argument("--executor", choices=["local", "ray"], default="local")
    b.add_argument(
        "--address",
        default=None,
        help="Ray cluster address host:port or ray://host:port (default RAY_ADDRESS, else a "
        "local instance); checked with a connect timeout before any work",
    )
    b.add_argument(
        "--workers",
        type=_int_in(1, MAX_WORKERS),
        default=None,
        help="parallel episodes (default: CPUs)",
    )
    b.add_argument("--out", default="results/bench", help="results folder (default results/bench)")
    b.add_argument(
        "--config", default=None, help="TOML, YAML or JSON run configuration (scene, loop)"
    )
    b.add_argument("--duration", type=positive_float, default=None, help="time budget, s")
    b.add_argument(
        "--converge-px",
        type=number_in(0.0, 1000.0, low_open=True),
        default=None,
        help="success threshold, px",
    )
    b.add_argument(
        "--perfect-perception",
        action="store_true",
        help="use the simulator's ground-truth centreline instead of the camera image",
    )
    b.add_argument(
        "--reset-noise",
        type=_nonneg_float,
        default=0.0,
        help="half-width (rad) of the seeded start perturbation (default 0: none, at most "
        f"{MAX_RESET_NOISE:g})",
    )
    b.add_argument(
        "--disturbance",
        default=None,
        metavar="NAME=LEVEL",
        help="a disturbance scenario for every episode, e.g. noise=1, occlusion=0.2; a "
        "comma-separated list (none,noise=1,...) runs one benchmark per entry into "
        "OUT/<entry>/ and writes the robustness table OUT/robustness.md "
        "(see shapeservo.experiments.scenario); its randomness is seeded by the episode seed",
    )
    b.add_argument(
        "--target-seed", type=_int_in(0, 2**63 - 1), default=None, help="seed of the targets"
    )
    b.add_argument("--episode-logs", choices=["csv", "none"], default="csv")
    b.add_argument(
        "--timing-steps",
        type=_int_in(0, MAX_TIMING_STEPS),
        default=2000,
        help="steps of the SMC/MPC step-time micro-benchmark (0: skip)",
    )
    b.add_argument(
        "--no-explore-cache",
        action="store_true",
        help="explore in every episode instead of once per target and seed (same results, slower)",
    )
    b.add_argument(
        "--retry-failed", action="store_true", help="run again episodes recorded with an error"
    )
    b.add_argument("--quiet", action="store_true", help="no progress lines")
    add_world_argument(b)
    b.set_defaults(func=bench_command)
    return b


def bench_command(args: argparse.Namespace) -> int:
    """Handler of ``shapeservo bench``."""
    from pathlib import Path

    from shapeservo.bench.config import parse_controllers
    from shapeservo.bench.driver import BenchConfig, run_bench
    from shapeservo.bench.executors import check_ray
    from shapeservo.errors import ConfigError
    from shapeservo.experiments.config import load_config
    from shapeservo.io import prepare_out_dir

    scenario = None
    sweep = [d for d in (args.disturbance or "").split(",") if d.strip()]
    if args.disturbance is not None and not sweep:
        raise ConfigError(f"--disturbance {args.disturbance!r} names no disturbance")
    if args.address is not None and args.executor != "ray":
        raise ConfigError("--address is the Ray cluster's: it needs --executor ray")
    if len(sweep) == 1:
        from shapeservo.experiments.scenario import parse_disturbance

        scenario = parse_disturbance(sweep[0])[1]
    run = load_config(args.config, world_factory=args.world).with_overrides(
        disturbance=scenario,
        seed=args.target_seed,
        loop_perfect_perception=True if args.perfect_perception else None,
        loop_duration=args.duration,
        loop_converge_px=args.converge_px,
        loop_frame_every=0,
    )
    # the configuration's [controller_params] are its controller's (they were ignored)
    own = {run.controller: dict(run.controller_params)} if run.controller_params else {}
    if own and run.controller not in (names := parse_controllers(args.controllers)):
        raise ConfigError(
            f"--config sets controller_params for {run.controller!r}, which --controllers "
            f"does not run ({', '.join(names)})"
        )
    cfg = BenchConfig(
        n_targets=args.targets,
        controllers=args.controllers,
        controller_params=own,
        seeds=args.seeds,
        run=run,
        reset_noise=args.reset_noise,
        episode_logs=args.episode_logs,
        timing_steps=args.timing_steps,
        explore_cache=not args.no_explore_cache,
    )
    prepare_out_dir(args.out, "--out")  # before any work
    if args.executor == "ray":  # installed, and the cluster answers, before any work
        check_ray(args.address, connect=True)
    run_kw = {
        "executor": args.executor,
        "workers": args.workers,
        "address": args.address,
        "retry_failed": args.retry_failed,
        "verbose": not args.quiet,
    }
    if len(sweep) > 1:
        from shapeservo.bench.robustness import run_robustness

        rows = run_robustness(cfg, sweep, Path(args.out), **run_kw)
        print((Path(args.out) / "robustness.md").read_text())
        return 0 if all(r["n"] for r in rows) else 1
    res = run_bench(cfg, Path(args.out), **run_kw)
    return 0 if res.summary["n_errors"] == 0 else 1
