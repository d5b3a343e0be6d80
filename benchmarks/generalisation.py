"""Generalisation check: the default ``shapeservo run`` on scenes it was not tuned on.

Runs one default episode (target seed 0, 30 s) per scene of ``benchmarks/scenes/*.toml``
(camera focal length x0.5 / x2, the view rotated, the cable +-30 % long, 3x stiffer/softer,
half the velocity limits) for each controller, with perfect perception and/or from images,
and prints a table (converged, final error, time to converge, limit violations, stall and
conditioning-guard events, cond of J0). Writes the rows as JSON. A benchmark, not a test.

    python benchmarks/generalisation.py --controllers smc,classic --perception perfect,images \\
        --json generalisation.json
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from shapeservo.episode.assemble import run_configured
from shapeservo.experiments.config import load_config
from shapeservo.io import format_table, write_json

SCENES = Path(__file__).parent / "scenes"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", default="all", help="comma-separated scene names (default all)")
    ap.add_argument("--controllers", default="smc,classic")
    ap.add_argument("--perception", default="perfect,images", help="perfect, images or both")
    ap.add_argument("--seed", type=int, default=0, help="target seed")
    ap.add_argument("--json", default=None, help="write the rows here")
    args = ap.parse_args()
    files = sorted(SCENES.glob("*.toml"))
    if args.scenes != "all":
        wanted = set(args.scenes.split(","))
        files = [f for f in files if f.stem in wanted]
    rows = []
    for f in files:
        base = load_config(f)
        for mode in args.perception.split(","):
            for name in args.controllers.split(","):
                cfg = base.with_overrides(
                    controller=name,
                    seed=args.seed,
                    loop_perfect_perception=mode == "perfect",
                    loop_frame_every=0,
                )
                t0 = time.perf_counter()
                try:
                    ep, _ = run_configured(cfg)
                except Exception as exc:  # a scene that cannot run is a row, not a crash
                    rows.append(
                        {
                            "scene": f.stem,
                            "perception": mode,
                            "controller": name,
                            "converged": False,
                            "error": f"{type(exc).__name__}: {exc}",
                        }
                    )
                    print(rows[-1], flush=True)
                    continue
                s = ep.summary
                cond = ep.log["cond"].to_numpy()
                rows.append(
                    {
                        "scene": f.stem,
                        "perception": mode,
                        "controller": s["controller"],
                        "converged": s["converged"],
                        "final_px": round(s["final_rms_px"], 2),
                        "initial_px": round(s["initial_rms_px"], 1),
                        "t_conv_s": s["time_to_converge_s"],
                        "violations": s["max_limit_violation"],
                        "stalls": s["stall_events"],
                        "cond_guard": s["cond_guard_events"],
                        "cond_first": float(np.round(cond[0], 0)) if cond.size else None,
                        "wall_s": round(time.perf_counter() - t0, 1),
                    }
                )
                print(format_table(rows[-1:]), flush=True)
    print(format_table(rows))
    n = {}
    for r in rows:
        key = (r["perception"], r["controller"])
        ok, tot = n.get(key, (0, 0))
        n[key] = (ok + bool(r["converged"]), tot + 1)
    for (mode, name), (ok, tot) in sorted(n.items()):
        print(f"{mode:8s} {name:14s} converged on {ok} of {tot} scenes")
    if args.json:
        write_json(args.json, rows)


if __name__ == "__main__":
    main()
