"""``shapeservo bench``: controllers side by side over many seeded reachable targets.

The benchmark is the product ``targets x seeds x controllers``; each cell is one closed-loop
episode (:func:`shapeservo.loop.run_episode`), run by the top-level worker
:func:`run_bench_episode` in a local process pool or on Ray, and streamed to
``DIR/episodes.jsonl`` one record per episode (see :mod:`.store`). A killed run resumes
where it stopped: finished episodes are read back and skipped. At the end the per-controller
summary (``summary.csv``, ``summary.md``, ``summary.json``) and the plots are written
atomically. See docs/benchmark.md for every metric and file.

Reproducibility: the targets are drawn once (``make_targets`` with the run's ``seed``) and
saved to ``DIR/targets.npz``; the target itself travels inside each episode spec, so workers
need no shared file system. An episode is exactly the episode ``shapeservo run`` would run
with the same configuration and target
(:func:`~shapeservo.episode.assemble.run_configured`), including the run's disturbance
scenario. The episode ``seed`` seeds the scenario's random measurement disturbances (noise,
drops, failures) and, with ``reset_noise > 0``, the start configuration (``q0`` plus a uniform
perturbation of that half-width, rad); without either it only labels the episode. The same
spec gives bit-identical results (apart from wall-clock timings) in any process.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import shapeservo.sim  # noqa: F401  (sets MUJOCO_GL before anything imports mujoco)
from shapeservo import _jit
from shapeservo.bench.config import (
    BENCH_CONTROLLER_PARAMS,
    BENCH_CONTROLLERS,
    FORMAT,
    TIMING_FIELDS,
    VERSION,
    BenchConfig,
    parse_controllers,
    parse_seeds,
)
from shapeservo.bench.executors import EXECUTORS, run_local, run_ray
from shapeservo.bench.metrics import (
    plot_error_distributions,
    plot_success_vs_time,
    summarise,
    table_rows,
)
from shapeservo.bench.store import (
    EpisodeKey,
    EpisodeStore,
    episode_key,
    json_safe,
)
from shapeservo.bench.timing import time_step_micro
from shapeservo.bench.worker import (
    controller_run_config,
    episode_run_config,
    error_record,
    run_bench_episode,
)
from shapeservo.episode.warmup import warm_up
from shapeservo.errors import ConfigError, ShapeServoError
from shapeservo.io import atomic_write_bytes, atomic_write_text, format_table, write_json

__all__ = [
    "BENCH_CONTROLLERS",
    "BENCH_CONTROLLER_PARAMS",
    "TIMING_FIELDS",
    "BenchConfig",
    "BenchResult",
    "episode_run_config",
    "error_record",
    "make_specs",
    "parse_controllers",
    "parse_seeds",
    "run_bench",
    "run_bench_episode",
    "time_step_micro",
]


# ------------------------------------------------------------------------------- specs
def _target_dict(t: Any) -> dict[str, Any]:
    return {
        "q": t.q.tolist(),
        "centreline_px": t.centreline_px.tolist(),
        "centreline_3d": t.centreline_3d.tolist(),
        "camera": t.camera,
        "meta": json_safe(dict(t.meta)),
    }


def make_specs(config: BenchConfig, targets: Sequence[Any]) -> list[dict[str, Any]]:
    """Episode specs of the whole benchmark, target-major, controllers interleaved.

    Interleaving the controllers of one target and seed makes them run side by side, so
    their step times are measured under the same machine load.
    """
    if len(targets) < config.n_targets:
        raise ConfigError(f"need {config.n_targets} targets, got {len(targets)}")
    settings = config.episode_settings()
    specs = []
    for tid in range(config.n_targets):
        tgt = _target_dict(targets[tid])
        for seed in config.seeds:
            for c in config.controllers:
                specs.append(
                    {
                        "controller": c,
                        "target_id": tid,
                        "seed": int(seed),
                        "target": tgt,
                        "settings": settings,
                        "episode_logs": config.episode_logs,
                    }
                )
    return specs


# ---------------------------------------------------------------------------- targets
def _targets(config: BenchConfig, out: Path, say: Callable[[str], None]) -> list[Any]:
    import numpy as np

    from shapeservo.sim.targets import load_targets, make_targets, save_targets

    path = out / "targets.npz"
    r = config.run
    old = load_targets(path) if path.exists() else []
    if len(old) >= config.n_targets:
        return old[: config.n_targets]
    say(f"drawing {config.n_targets} reachable targets (seed {r.seed}) ...")
    t0 = time.perf_counter()
    world = r.factory(r.world, r.world_params)
    try:
        new = make_targets(
            None,
            config.n_targets,
            seed=r.seed,
            min_rms_px=r.target_min_rms_px,
            max_rms_px=r.target_max_rms_px,
            camera=r.loop.camera,
            world=world,
        )
    finally:
        world.close()
    for a, b in zip(old, new, strict=False):
        if not np.array_equal(a.centreline_px, b.centreline_px):
            raise ShapeServoError(
                f"{path} holds targets that the current settings do not reproduce; "
                "use another results folder"
            )
    save_targets(path, new)
    say(f"  {len(new)} targets in {time.perf_counter() - t0:.1f} s -> {path}")
    return new


def _check_manifest(config: BenchConfig, out: Path) -> None:
    import json

    path = out / "bench.json"
    if path.exists():
        try:
            old = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ShapeServoError(f"cannot read {path}: {exc}") from exc
        if old.get("format") != FORMAT:
            raise ShapeServoError(f"{path} is not a {FORMAT} manifest")
        a, b = old.get("episode_settings", {}), config.episode_settings()
        diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
        if diff:
            raise ConfigError(
                f"{out} holds a benchmark with different episode settings ({', '.join(diff)}); "
                "resume with the same settings or use another --out"
            )
    write_json(path, {"format": FORMAT, "version": VERSION, **config.to_dict()})


# ------------------------------------------------------------------------------ driver
@dataclass
class BenchResult:
    """What :func:`run_bench` did.

    Attributes
    ----------
    out : Path
        Results folder.
    records : list of dict
        The records of the benchmark's episodes (finished earlier or now), in key order.
    summary : dict
        Contents of ``summary.json``.
    n_skipped : int
        Episodes already in ``episodes.jsonl`` (not run again).
    n_run : int
        Episodes run now.
    wall_s : float
        Wall time of this call, s.
    """

    out: Path
    records: list[dict[str, Any]]
    summary: dict[str, Any]
    n_skipped: int
    n_run: int
    wall_s: float


def run_bench(
    config: BenchConfig,
    out: str | os.PathLike[str],
    *,
    executor: str = "local",
    workers: int | None = None,
    address: str | None = None,
    retry_failed: bool = False,
    verbose: bool = True,
    summary_every: int = 25,
    on_record: Callable[[dict[str, Any]], None] | None = None,
) -> BenchResult:
    """Run (or resume) the benchmark into ``out``; return the records and the summary.

    Parameters
    ----------
    config : BenchConfig
        What to run.
    out : path-like
        Results folder; an existing one with the same episode settings is resumed. Checked
        (it can be made and written) and locked before any work: a second benchmark on the
        same folder is refused at once, naming the process that holds it.
    executor : str
        ``local`` (process pool) or ``ray``.
    workers : int, optional
        Parallel episodes (default ``os.cpu_count()``; for Ray, the CPUs of a local
        instance).
    address : str, optional
        Ray cluster address (else ``RAY_ADDRESS``; else a local instance is started).
    retry_failed : bool
        Run again the episodes whose record holds an error.
    verbose : bool
        Print progress lines.
    summary_every : int
        Rewrite the summary files after this many new records (0: only at the end).
    on_record : callable, optional
        Called with each new record after it is on disk.
    """
    from shapeservo.io import folder_lock, prepare_out_dir

    outp = prepare_out_dir(out, "the results folder")
    with folder_lock(outp, "shapeservo bench"):
        return _run_bench(
            config,
            outp,
            executor=executor,
            workers=workers,
            address=address,
            retry_failed=retry_failed,
            verbose=verbose,
            summary_every=summary_every,
            on_record=on_record,
        )


def _run_bench(
    config: BenchConfig,
    out: str | os.PathLike[str],
    *,
    executor: str = "local",
    workers: int | None = None,
    address: str | None = None,
    retry_failed: bool = False,
    verbose: bool = True,
    summary_every: int = 25,
    on_record: Callable[[dict[str, Any]], None] | None = None,
) -> BenchResult:
    """:func:`run_bench` in a checked and locked folder."""
    if executor not in EXECUTORS:
        raise ConfigError(f"executor must be one of {list(EXECUTORS)}, got {executor!r}")
    if workers is not None and (isinstance(workers, bool) or int(workers) < 1):
        raise ConfigError(f"workers must be a positive integer, got {workers!r}")
    say: Callable[[str], None] = print if verbose else (lambda _m: None)
    wall0 = time.perf_counter()
    outp = Path(out)
    _check_manifest(config, outp)
    targets = _targets(config, outp, say)
    store = EpisodeStore(outp / "episodes.jsonl")
    existing = store.load()
    specs = make_specs(config, targets)
    if config.explore_cache:
        for sp in specs:
            sp["explore_cache"] = str((outp / "explore").resolve())
    wanted = [episode_key(s) for s in specs]

    def done(k: EpisodeKey) -> bool:
        rec = existing.get(k)
        return rec is not None and not (retry_failed and rec.get("error") is not None)

    todo = [s for s, k in zip(specs, wanted, strict=True) if not done(k)]
    n_skipped = len(specs) - len(todo)
    say(
        f"benchmark: {config.n_targets} targets x {len(config.seeds)} seed(s) x "
        f"{len(config.controllers)} controller(s) = {len(specs)} episodes; {n_skipped} already "
        f"in {store.path.name}, {len(todo)} to run ({executor})"
    )
    if todo:
        _compile_phase(config, say)
    if executor == "local":
        stream = run_local(todo, run_bench_episode, error_record, workers=workers)
    else:
        stream = run_ray(todo, run_bench_episode, error_record, workers=workers, address=address)
    n_run = 0
    t_last = time.perf_counter()
    for _spec, res in stream:
        rec = res["record"]
        for rel, data in res.get("files", {}).items():
            atomic_write_bytes(outp / rel, data)
        store.append(rec)
        existing.pop(episode_key(rec), None)
        existing[episode_key(rec)] = rec
        n_run += 1
        if on_record is not None:
            on_record(rec)
        status = (
            f"error: {rec['error']}"
            if rec.get("error")
            else f"{'ok ' if rec['success'] else 'FAIL'} {rec['final_rms_px']:.2f} px"
        )
        say(
            f"  [{n_skipped + n_run}/{len(specs)}] {rec['controller']:<9} target "
            f"{rec['target_id']:>3} seed {rec['seed']}: {status}"
        )
        if summary_every and n_run % summary_every == 0 and time.perf_counter() - t_last > 1.0:
            recs = [existing[k] for k in wanted if k in existing]
            _write_summary(config, outp, recs, None, partial=True)
            t_last = time.perf_counter()
    records = [existing[k] for k in wanted if k in existing]
    micro = None
    if config.run.world is None and int(config.timing_steps) > 0:
        say("no smc/mpc micro timing: it uses a scene's limits, and this world has no scene")
    elif int(config.timing_steps) > 0 and {"smc", "mpc"} & set(config.controllers):
        say(f"timing smc and mpc side by side ({config.timing_steps} steps each) ...")
        micro = time_step_micro(config, int(config.timing_steps))
    summary = _write_summary(config, outp, records, micro, partial=False)
    wall = time.perf_counter() - wall0
    say(summary["table_md"])
    ratio = summary.get("mpc_over_smc_step_time")
    if ratio is not None:
        say(f"mpc_over_smc_step_time = {ratio:.2f} ({summary['mpc_over_smc_step_time_source']})")
    say(
        f"results in {outp}/ ({wall:.1f} s); open: summary.md, success_vs_time.png, "
        "error_distributions.png (episodes.jsonl: one record per episode)"
    )
    return BenchResult(outp, records, summary, n_skipped, n_run, wall)


def _compile_phase(config: BenchConfig, say: Callable[[str], None]) -> None:
    """Compile (or load) the kernels of every benchmarked controller in this process, so
    that the workers load them from numba's cache instead of each compiling them, silently,
    on a first run."""

    t0 = time.perf_counter()
    cold = _jit.uncached_modules()
    if cold:
        say("compiling the numba kernels (first run only: cached on disk afterwards) ...")
    for c in config.controllers:
        warm_up(controller_run_config(config, c))
    if cold:
        say(f"  compiled in {time.perf_counter() - t0:.1f} s")


def _write_summary(
    config: BenchConfig,
    out: Path,
    records: list[dict[str, Any]],
    micro: dict[str, Any] | None,
    partial: bool,
) -> dict[str, Any]:
    import pandas as pd

    rows = summarise(records, config.controllers)
    by = {r["controller"]: r for r in rows}
    ratio = source = None
    smc_t = by.get("smc", {}).get("step_time_us_median")
    mpc_t = by.get("mpc", {}).get("step_time_us_median")
    if smc_t and mpc_t:
        ratio, source = mpc_t / smc_t, "episodes"
    elif micro is not None and "mpc_over_smc" in micro:
        ratio, source = micro["mpc_over_smc"], "micro-benchmark"
    table = format_table(table_rows(rows))
    loop = config.run.loop
    summary: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "partial": partial,
        "n_episodes": len(records),
        "n_expected": config.n_targets * len(config.seeds) * len(config.controllers),
        "n_errors": sum(1 for r in records if r.get("error") is not None),
        "converge_px": loop.converge_px,
        "duration_s": loop.duration,
        "perfect_perception": loop.perfect_perception,
        "controllers": rows,
        "mpc_over_smc_step_time": ratio,
        "mpc_over_smc_step_time_source": source,
        "mpc_over_smc_step_time_micro": None if micro is None else micro.get("mpc_over_smc"),
        "step_time_micro": micro,
        "table_md": table,
        "config": config.to_dict(),
        "python": sys.version.split()[0],
    }
    pd_rows = pd.DataFrame(rows)
    atomic_write_text(out / "summary.csv", pd_rows.to_csv(index=False))
    kind = {"image": "one camera", "depth": "depth", "stereo": "two views"}[config.run.sensing_kind]
    head = (
        f"# Benchmark summary{' (partial)' if partial else ''}\n\n"
        f"{len(records)} of {summary['n_expected']} episodes, {summary['n_errors']} error(s); "
        f"success = RMS error <= {loop.converge_px} px (2-D runs) or <= {loop.converge_mm} mm "
        f"in 3-D (3-D runs), held for the last {loop.hold_s} s of a {loop.duration} s budget; "
        f"'within mm' = <= {loop.converge_mm} mm held, for every run; "
        f"{'perfect' if loop.perfect_perception else 'image'} perception ({kind}).\n\n"
    )
    foot = ""
    if ratio is not None:
        foot = f"\nmpc_over_smc_step_time = {ratio:.2f} (median step time ratio, {source})\n"
    if micro is not None:
        parts = [
            f"{c}: median {micro[c]['median_us']:.0f} us, p99 {micro[c]['p99_us']:.0f} us"
            for c in ("smc", "mpc")
            if c in micro
        ]
        foot += f"\nmicro-benchmark ({micro['what']}, {micro['n_steps']} steps): " + (
            "; ".join(parts) + "\n"
        )
    atomic_write_text(out / "summary.md", head + table + "\n" + foot)
    write_json(out / "summary.json", json_safe(summary))
    ok = records
    if ok:
        atomic_write_bytes(
            out / "success_vs_time.png",
            plot_success_vs_time(ok, config.controllers, float(loop.duration)),
        )
        atomic_write_bytes(
            out / "error_distributions.png",
            plot_error_distributions(ok, config.controllers, float(loop.converge_px)),
        )
    return summary
