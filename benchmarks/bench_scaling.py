"""How the benchmark scales: episodes per second with 1 and 2 workers, local pool and Ray.

Runs the same small image benchmark (``--targets`` targets x one controller, ``--duration``
s of servoing, the exploration cache off so that every episode does the same work) four
times: local process pool and a local Ray instance, each with 1 and 2 workers, into fresh
folders. Prints a table and writes it to ``OUT/scaling.md`` and ``OUT/scaling.json``:

- ``episodes_per_s``: episodes / wall time of the whole ``run_bench`` call (start-up of the
  pool or of Ray included);
- ``s_per_episode``: the mean wall time of one episode inside a worker;
- ``startup_s``: wall time not explained by the episodes,
  ``wall - episodes x s_per_episode / workers``;
- ``efficiency``: ``episodes_per_s`` relative to 1 local worker, divided by ``workers``.

Cost model of a benchmark: ``wall ~= startup + episodes x s_per_episode / workers``.

    python benchmarks/bench_scaling.py --targets 6 --duration 8 --out results/scaling
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import time
from pathlib import Path

from shapeservo.bench.driver import BenchConfig, run_bench
from shapeservo.experiments.config import RunConfig
from shapeservo.io import atomic_write_text, format_table, write_json


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", type=int, default=6)
    ap.add_argument("--duration", type=float, default=8.0, help="servoing budget, s")
    ap.add_argument("--controller", default="classic")
    ap.add_argument("--out", default="results/scaling")
    ap.add_argument("--executors", default="local,ray")
    args = ap.parse_args()
    out = Path(args.out)
    run = RunConfig().with_overrides(loop_duration=args.duration, loop_frame_every=0)
    cfg = BenchConfig(
        n_targets=args.targets,
        controllers=(args.controller,),
        run=run,
        timing_steps=0,
        episode_logs="none",
        explore_cache=False,
    )
    rows = []
    for executor in args.executors.split(","):
        for workers in (1, 2):
            folder = out / f"{executor}-{workers}"
            shutil.rmtree(folder, ignore_errors=True)
            t0 = time.perf_counter()
            res = run_bench(cfg, folder, executor=executor, workers=workers, verbose=False)
            wall = time.perf_counter() - t0
            n = len(res.records)
            per_ep = statistics.mean(r["wall_s"] for r in res.records)
            rows.append(
                {
                    "executor": executor,
                    "workers": workers,
                    "episodes": n,
                    "wall_s": wall,
                    "episodes_per_s": n / wall,
                    "s_per_episode": per_ep,
                    "startup_s": wall - n * per_ep / workers,
                }
            )
            print(f"{executor} x{workers}: {n} episodes in {wall:.1f} s")
    base = next((r["episodes_per_s"] for r in rows if r["workers"] == 1), None)
    for r in rows:
        r["efficiency"] = r["episodes_per_s"] / base / r["workers"] if base else float("nan")
    table = format_table(rows, floatfmt=".3g")
    print(table)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "scaling.md", table + "\n")
    write_json(out / "scaling.json", {"rows": rows, "args": vars(args)})


if __name__ == "__main__":
    main()
