"""Image error against 3-D error over one episode: one camera, two cameras, depth.

Runs ``shapeservo run`` three times on the same target (``--seed``): the default 2-D run
(one camera, ``bezier3``), ``--features points3d --perception stereo`` (two uncalibrated
colour cameras) and ``--features points3d`` (the RGB-D sensor model), then draws the true
image error (px, main camera) against the true whole-centreline 3-D error (mm) of each.
Prints a table and writes ``px_vs_mm.png`` and ``px_vs_mm.json`` into ``--out``.

    python benchmarks/px_vs_mm.py --seed 0 --out results/px_vs_mm [--controller smc]
    python benchmarks/px_vs_mm.py --from one=DIR two=DIR depth=DIR --out ...  # saved runs
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from shapeservo.episode.assemble import run_configured
from shapeservo.experiments.config import RunConfig
from shapeservo.io import format_table, write_json
from shapeservo.report.figures import px_mm_figure

SETUPS = {
    "one camera (bezier3)": {"features": "bezier3"},
    "two cameras (stereo)": {"features": "points3d", "sensing": "stereo"},
    "depth (RGB-D model)": {"features": "points3d"},
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0, help="target seed")
    ap.add_argument("--controller", default="smc")
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--out", default="results/px_vs_mm")
    ap.add_argument(
        "--from",
        dest="runs",
        nargs="*",
        default=None,
        metavar="LABEL=DIR",
        help="draw saved run folders (their log.csv) instead of running",
    )
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    logs: dict[str, pd.DataFrame] = {}
    rows = []
    if args.runs:
        for item in args.runs:
            label, _, folder = item.partition("=")
            logs[label] = pd.read_csv(Path(folder) / "log.csv")
    else:
        for label, kw in SETUPS.items():
            cfg = RunConfig(controller=args.controller, seed=args.seed, **kw).with_overrides(
                loop_frame_every=0, loop_duration=args.duration, loop_hold_s=0.0
            )
            ep, _ = run_configured(cfg)
            logs[label] = ep.log
    for label, log in logs.items():
        rows.append(
            {
                "setup": label,
                "start px": float(log.rms_px_true.iloc[0]),
                "final px": float(log.rms_px_true.iloc[-1]),
                "start mm": float(log.rms_mm_true.iloc[0]),
                "final mm": float(log.rms_mm_true.iloc[-1]),
                "min mm": float(log.rms_mm_true.min()),
            }
        )
    table = format_table(rows, floatfmt=".2f")
    print(table)
    png = px_mm_figure(logs, out / "px_vs_mm.png")
    write_json(
        out / "px_vs_mm.json",
        {"seed": args.seed, "controller": args.controller, "rows": rows, "table_md": table},
    )
    print(f"wrote {png}")


if __name__ == "__main__":
    main()
