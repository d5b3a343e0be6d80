"""Perception benchmark with knobs (the CLI's ``shapeservo perf perception`` runs the defaults).

Usage::

    .venv/bin/python benchmarks/perception_perf.py [--scale 1.0] [--repeats 3] [--seed 0]
        [--no-baseline] [--json results/perception.json]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from shapeservo.perf.perception import perf_perception


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", type=float, default=1.0, help="masks per kind x this (1: 320)")
    ap.add_argument("--repeats", type=int, default=3, help="timed passes over all masks")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-baseline", action="store_true", help="skip skeletonize + skan")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args()
    perf_perception(
        json_path=a.json,
        n_scale=a.scale,
        repeats=a.repeats,
        seed=a.seed,
        baseline=not a.no_baseline,
    )


if __name__ == "__main__":
    main()
