"""Issue 22's controller checks: speed against the limits, recovery, the Lyapunov check.

For each scenario, target and controller one episode (``run_configured``, the episode of
``shapeservo run``) and one JSON row in ``OUT/rows.jsonl`` (resumable by appending), then a
table per (scenario, controller):

- ``t_conv / t_min``: time to converge (held 1 s under 2 px, true error) over ``t_min =
  max_i abs(q*_i - q0_i) / m_i`` (``m_i`` the velocity limit towards the target's joint
  configuration ``q*``; a bound for that configuration only: the image target may be
  matched by another one);
- with a camera move (``camera=DEG``): the episode runs its whole budget (no early stop),
  and the recovery is the time from the move until the error is under 2 px for good
  (infinite when it never is);
- the Lyapunov check of the run summary, ``sup ||d1||``, conditioning-guard and stall
  events; ``--flip-j0`` starts from the explored ``J0`` with every column's sign flipped
  (a broken estimate: the check should fail).

    python benchmarks/smc_issue22.py OUT 12 smc,mpc none,camera=5 [--perfect] [--duration 10]
        [--scene benchmarks/scenes/NAME.toml] [--flip-j0] [--params JSON]

A benchmark, not a test (about 5-50 s per episode on a loaded 2-core machine).
"""

from __future__ import annotations

import argparse
import collections
import json
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

import shapeservo.episode.assemble as assemble
from shapeservo.convergence import held
from shapeservo.episode.assemble import run_configured
from shapeservo.episode.explore_cache import ExploreCache
from shapeservo.experiments.config import RunConfig, load_config
from shapeservo.experiments.scenario import parse_disturbance
from shapeservo.loop import Start
from shapeservo.sim.targets import make_targets

THRESHOLD_PX = 2.0
HOLD_S = 1.0


def _flipped_start(J0: Any = None, explored: Any = None, feature_noise: Any = None) -> Start:
    """``Start`` with the explored (or given) ``J0`` sign-flipped in every column."""
    if explored is not None:
        return Start(J0=-np.asarray(explored.J0), feature_noise=explored.feature_noise)
    return Start(J0=None if J0 is None else -np.asarray(J0), feature_noise=feature_noise)


def run(args: argparse.Namespace) -> None:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.flip_j0:
        assemble.Start = _flipped_start  # type: ignore[assignment,misc]
    base = load_config(args.scene) if args.scene else RunConfig()
    loop = replace(base.loop, perfect_perception=args.perfect, duration=args.duration)
    base = replace(base, loop=loop)
    world = base.factory(base.world, base.world_params)
    lo, hi = (np.asarray(x) for x in world.velocity_limits())
    targets = make_targets(
        None,
        args.n,
        seed=base.seed,
        min_rms_px=base.target_min_rms_px,
        max_rms_px=base.target_max_rms_px,
        camera=base.loop.camera,
        world=world,
    )
    q0 = np.asarray(world.q).copy()
    world.close()
    cache = ExploreCache(out / "cache")
    params = json.loads(args.params)
    with open(out / "rows.jsonl", "a") as rows:
        for scen in args.scenarios.split(","):
            _, sc = parse_disturbance(scen)
            moved = sc.camera_move_time is not None
            for ti, tg in enumerate(targets):
                dq = np.asarray(tg.q) - q0
                t_min = float(np.max(np.abs(dq) / np.where(dq >= 0, hi, -lo)))
                for c in args.controllers.split(","):
                    lp = replace(loop, hold_s=0.0 if moved else loop.hold_s)
                    cfg = replace(
                        base,
                        controller=c,
                        disturbance=sc,
                        loop=lp,
                        controller_params=params.get(c, {}),
                    )
                    t0 = time.time()
                    ep, _ = run_configured(cfg, target=tg, explore_cache=cache)
                    s, dt = ep.summary, float(ep.summary["dt"])
                    err = ep.log["rms_px_true"].to_numpy()
                    ok, k = held(err, THRESHOLD_PX, dt, HOLD_S)
                    t_conv = k * dt if ok and k is not None else None
                    recovery = None
                    if moved:
                        km = round(sc.camera_move_time / dt)
                        ok2, k2 = held(err[km:], THRESHOLD_PX, dt, HOLD_S)
                        recovery = k2 * dt if ok2 and k2 is not None else None
                    row = {
                        "scen": scen,
                        "ctl": c,
                        "target": ti,
                        "t_min": t_min,
                        "t_conv": t_conv,
                        "ratio": t_conv / t_min if t_conv else None,
                        "final": float(err[-1]),
                        "recovery": recovery,
                        "lyap": s.get("lyapunov_bound_holds"),
                        "d1": s.get("lyapunov_d1_max"),
                        "stall": s.get("stall_events"),
                        "cond": s.get("cond_guard_events"),
                        "wall": time.time() - t0,
                    }
                    print(json.dumps(row), flush=True)
                    rows.write(json.dumps(row) + "\n")
                    rows.flush()
    summarise([out / "rows.jsonl"])


def summarise(paths: list[Path]) -> None:
    """Print the table of the rows in ``paths`` (the last row of each episode counts)."""
    last: dict[tuple[str, str, int], dict[str, Any]] = {}
    for path in paths:
        for line in open(path):
            r = json.loads(line)
            last[(r["scen"], r["ctl"], r["target"])] = r
    groups: dict[tuple[str, str], list[dict[str, Any]]] = collections.defaultdict(list)
    for r in last.values():
        groups[(r["scen"], r["ctl"])].append(r)
    for (scen, c), rs in sorted(groups.items()):
        ok = [r for r in rs if r["t_conv"] is not None]
        ratio = np.median([r["ratio"] for r in ok]) if ok else float("nan")
        t_conv = np.median([r["t_conv"] for r in ok]) if ok else float("nan")
        rec = [np.inf if r["recovery"] is None else r["recovery"] for r in rs]
        lyap = [bool(r["lyap"]) for r in ok if r["lyap"] is not None]
        line = (
            f"{scen:10s} {c:10s} success {len(ok)}/{len(rs)}  t_conv/t_min {ratio:.2f}  "
            f"t_conv {t_conv:.2f} s  Lyapunov holds {sum(lyap)}/{len(lyap)}"
        )
        if scen != "none":
            line += f"  recovery median {np.median(rec):.2f} s"
        print(line)
    paired: dict[tuple[str, int], dict[str, float]] = collections.defaultdict(dict)
    for r in last.values():
        if r["t_conv"] is not None:
            paired[(r["scen"], r["target"])][r["ctl"]] = r["t_conv"]
    for scen in sorted({k[0] for k in paired}):
        for c in sorted({c for (s, _), v in paired.items() if s == scen for c in v}):
            if c == "mpc":
                continue
            pr = [
                v[c] / v["mpc"]
                for (s, _), v in paired.items()
                if s == scen and {c, "mpc"} <= set(v)
            ]
            if pr:
                med = float(np.median(pr))
                print(f"{scen}: {c} / mpc t_conv paired by target, median {med:.2f} (n {len(pr)})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("n", type=int, help="targets")
    ap.add_argument("controllers", help="comma-separated, e.g. smc,mpc")
    ap.add_argument("scenarios", help="comma-separated, e.g. none,camera=5")
    ap.add_argument("--perfect", action="store_true", help="perfect perception")
    ap.add_argument("--duration", type=float, default=30.0, help="time budget, s")
    ap.add_argument("--scene", default=None, help="a scene file (benchmarks/scenes/*.toml)")
    ap.add_argument("--flip-j0", action="store_true", help="J0 with every column flipped")
    ap.add_argument("--params", default="{}", help='controller params, {"smc": {...}}')
    ap.add_argument("--summary", nargs="*", help="only print the table of these rows files")
    args = ap.parse_args()
    if args.summary:
        summarise([Path(p) for p in args.summary])
    else:
        run(args)


if __name__ == "__main__":
    main()
