"""``shapeservo bench``: controllers side by side over many seeded reachable targets.

The benchmark is the product ``targets x seeds x controllers``; each cell is one closed-loop
episode (:func:`shapeservo.loop.run_episode`), run by the top-level worker
:func:`run_bench_episode` in a local process pool or on Ray, and streamed to
``DIR/episodes.jsonl`` one record per episode (see :mod:`.bench_store`). A killed run resumes
where it stopped: finished episodes are read back and skipped. At the end the per-controller
summary (``summary.csv``, ``summary.md``, ``summary.json``) and the plots are written
atomically. See docs/benchmark.md for every metric and file.

Reproducibility: the targets are drawn once (``make_targets`` with the run's ``seed``) and
saved to ``DIR/targets.npz``; the target itself travels inside each episode spec, so workers
need no shared file system. An episode is exactly the episode ``shapeservo run`` would run
with the same configuration and target
(:func:`~shapeservo.experiments.episode.run_configured`), including the run's disturbance
scenario. The episode ``seed`` seeds the scenario's random measurement disturbances (noise,
drops, failures) and, with ``reset_noise > 0``, the start configuration (``q0`` plus a uniform
perturbation of that half-width, rad); without either it only labels the episode. The same
spec gives bit-identical results (apart from wall-clock timings) in any process.
"""

from __future__ import annotations

import gzip
import math
import os
import sys
import time
import traceback
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

import shapeservo.sim  # noqa: F401  (sets MUJOCO_GL before anything imports mujoco)
from shapeservo import _jit
from shapeservo._validate import check_positive
from shapeservo.errors import ConfigError, ShapeServoError
from shapeservo.experiments.bench_exec import EXECUTORS, run_local, run_ray
from shapeservo.experiments.bench_metrics import (
    episode_metrics,
    plot_error_distributions,
    plot_success_vs_time,
    summarise,
    table_rows,
)
from shapeservo.experiments.bench_store import (
    EpisodeKey,
    EpisodeStore,
    episode_key,
    json_safe,
)
from shapeservo.experiments.config import (
    DEFAULT_CONTROLLER_PARAMS,
    DEFAULT_ESTIMATOR_PARAMS,
    RunConfig,
)
from shapeservo.experiments.explore_cache import ExploreCache
from shapeservo.io import atomic_write_bytes, atomic_write_text, format_table, write_json
from shapeservo.perception.config import PerceptionConfig

__all__ = [
    "BENCH_CONTROLLERS",
    "BENCH_CONTROLLER_PARAMS",
    "TIMING_FIELDS",
    "BenchConfig",
    "BenchResult",
    "make_specs",
    "parse_controllers",
    "parse_seeds",
    "run_bench",
    "run_bench_episode",
    "time_step_micro",
]

#: Controllers of the benchmark, in table order.
BENCH_CONTROLLERS = (
    "smc",
    "smc-erf-joint",
    "smc-clip",
    "smc-paper",
    "smc-scaled",
    "classic",
    "mpc",
)

#: Default controller parameters per controller: the same as ``shapeservo run``'s.
BENCH_CONTROLLER_PARAMS: Mapping[str, Mapping[str, Any]] = MappingProxyType(
    {name: dict(DEFAULT_CONTROLLER_PARAMS[name]) for name in BENCH_CONTROLLERS}
)

#: Estimator of each controller (the factory's defaults, spelled out for the record).
BENCH_ESTIMATORS: Mapping[str, str] = MappingProxyType(
    {
        "smc": "paper",
        "smc-erf-joint": "paper",
        "smc-clip": "paper",
        "smc-paper": "paper",
        "smc-scaled": "paper",
        "classic": "broyden",
        "mpc": "broyden",
    }
)

#: Record fields that are wall-clock measurements (differ between identical runs).
TIMING_FIELDS = (
    "wall_s",
    "explore_wall_s",
    "explore_cached",
    "step_time_us_median",
    "step_time_us_p99",
    "ms_per_step_median",
    "pid",
)

#: Bounds of one benchmark (a mistyped size fails at once instead of after hours).
MAX_TARGETS = 10_000
MAX_SEEDS = 10_000
MAX_EPISODES = 200_000

FORMAT = "shapeservo-bench"
VERSION = 1
EPISODE_LOGS = ("csv", "none")


def parse_controllers(text: str | Sequence[str]) -> tuple[str, ...]:
    """``"smc,mpc"`` (or a sequence) -> validated tuple of controller names, order kept."""
    names = [s.strip() for s in (text.split(",") if isinstance(text, str) else text)]
    names = [n for n in names if n]
    if not names:
        raise ConfigError(f"no controller named in {text!r}; expected some of {BENCH_CONTROLLERS}")
    bad = [n for n in names if n not in BENCH_CONTROLLERS]
    if bad:
        raise ConfigError(
            f"unknown controller(s) {bad}; expected some of {list(BENCH_CONTROLLERS)}"
        )
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f"controller(s) {dup} named twice in {text!r}")
    return tuple(names)


def parse_seeds(text: str | int | Sequence[int]) -> tuple[int, ...]:
    """``"0,1,5-7"`` -> ``(0, 1, 5, 6, 7)`` (ranges inclusive); an int or a sequence passes.

    Seeds are non-negative integers, each named once, at most :data:`MAX_SEEDS` of them
    (a range is sized before it is expanded).
    """
    parts: list[Any] = (
        [text]
        if isinstance(text, int)
        else (text.split(",") if isinstance(text, str) else list(text))
    )
    out: list[int] = []
    for part in parts:
        if isinstance(part, bool):
            raise ConfigError(f"seeds must be integers, got {part!r}")
        if isinstance(part, int):
            lo = hi = part
        else:
            p = str(part).strip()
            if not p:
                continue
            try:
                a, _, b = p.partition("-")
                lo, hi = (int(a), int(b)) if "-" in p else (int(p), int(p))
            except ValueError:
                raise ConfigError(
                    f"bad seed {p!r} in {text!r}; expected non-negative integers or ranges like 0-9"
                ) from None
            if hi < lo:
                raise ConfigError(f"empty seed range {p!r} in {text!r}")
        if len(out) + (hi - lo + 1) > MAX_SEEDS:
            raise ConfigError(
                f"too many seeds in {str(text)[:60]!r}: at most {MAX_SEEDS} per benchmark "
                f"(got at least {len(out) + hi - lo + 1})"
            )
        out.extend(range(lo, hi + 1))
    if not out:
        raise ConfigError(f"no seed in {text!r}")
    neg = [s for s in out if s < 0]
    if neg:
        raise ConfigError(f"seeds must be >= 0, got {neg[:10]}")
    dup = sorted(s for s, k in Counter(out).items() if k > 1)
    if dup:
        raise ConfigError(f"seed(s) {dup[:10]} named twice in {text!r}")
    return tuple(out)


@dataclass(frozen=True)
class BenchConfig:
    """What to benchmark (validated on construction).

    Attributes
    ----------
    n_targets : int
        Number of seeded reachable targets (>= 1).
    controllers : tuple of str
        Subset of :data:`BENCH_CONTROLLERS`, in table order.
    seeds : tuple of int
        Episode seeds (each seeds the world's start perturbation).
    run : RunConfig
        Scene, loop settings (duration, success threshold ``converge_px``, perception,
        exploration), features, disturbance scenario and the target draw (``seed``, RMS
        range). Its ``controller``, ``estimator`` and their parameters are not used (see
        ``controller_params``); the scenario's ``seed`` is replaced by each episode's.
    reset_noise : float
        Half-width (rad) of the seeded start perturbation of each joint; 0 (default)
        disables it. Needs :func:`~shapeservo.experiments.episode.run_configured` to take
        ``reset_seed`` (:func:`supports_reset_seed`).
    controller_params : mapping
        Per controller, parameters that replace the defaults of
        :data:`BENCH_CONTROLLER_PARAMS` (e.g. ``{"mpc": {"horizon": 15}}``).
    episode_logs : str
        ``csv``: write each episode's step log to ``DIR/episodes/<controller>/...csv.gz``;
        ``none``: records only.
    timing_steps : int
        Steps of the side-by-side SMC / MPC micro-benchmark (0 skips it).
    explore_cache : bool
        Explore once per target and seed and start every controller's episode from it
        (``DIR/explore/``, see :mod:`shapeservo.experiments.explore_cache`); the episodes are
        bit-identical to exploring in each.
    """

    n_targets: int = 100
    controllers: tuple[str, ...] = BENCH_CONTROLLERS
    seeds: tuple[int, ...] = (0,)
    run: RunConfig = field(default_factory=RunConfig)
    reset_noise: float = 0.0
    controller_params: Mapping[str, Mapping[str, Any]] = field(
        default_factory=lambda: MappingProxyType({})
    )
    episode_logs: str = "csv"
    timing_steps: int = 2000
    explore_cache: bool = True

    def __post_init__(self) -> None:
        n = self.n_targets
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_TARGETS:
            raise ConfigError(f"n_targets must be an integer in [1, {MAX_TARGETS}], got {n!r}")
        object.__setattr__(self, "controllers", parse_controllers(self.controllers))
        object.__setattr__(self, "seeds", parse_seeds(self.seeds))
        total = n * len(self.seeds) * len(self.controllers)
        if total > MAX_EPISODES:
            raise ConfigError(
                f"{n} targets x {len(self.seeds)} seeds x {len(self.controllers)} controllers = "
                f"{total} episodes; at most {MAX_EPISODES} per benchmark"
            )
        if not isinstance(self.run, RunConfig):
            raise ConfigError(f"run must be a RunConfig, got {type(self.run).__name__}")
        check_positive(self.reset_noise, "reset_noise", allow_zero=True)
        if self.reset_noise > 0 and self.run.world is None:
            raise ConfigError(
                f"reset_noise = {self.reset_noise} perturbs the scene's start, but world "
                f"{self.run.world_factory!r} takes its own table; set it there"
            )
        if self.reset_noise > 0 and not supports_reset_seed():
            raise ConfigError(
                f"reset_noise = {self.reset_noise} needs a seeded reset, which "
                "shapeservo.experiments.episode.run_configured does not offer yet "
                "(no reset_seed argument); use reset_noise = 0"
            )
        bad = sorted(set(self.controller_params) - set(BENCH_CONTROLLERS))
        if bad:
            raise ConfigError(
                f"controller_params names unknown controller(s) {bad}; "
                f"expected some of {list(BENCH_CONTROLLERS)}"
            )
        object.__setattr__(
            self,
            "controller_params",
            MappingProxyType({k: dict(v) for k, v in self.controller_params.items()}),
        )
        if self.episode_logs not in EPISODE_LOGS:
            raise ConfigError(
                f"episode_logs must be one of {list(EPISODE_LOGS)}, got {self.episode_logs!r}"
            )
        if isinstance(self.timing_steps, bool) or int(self.timing_steps) < 0:
            raise ConfigError(f"timing_steps must be >= 0, got {self.timing_steps!r}")
        if not self.run.loop.perfect_perception:
            try:
                from shapeservo.perception import CentrelineTracker  # noqa: F401
            except ImportError:
                raise ConfigError(
                    "image perception needs shapeservo.perception.CentrelineTracker, which "
                    "is not available; use perfect perception (--perfect-perception)"
                ) from None

    def params_of(self, controller: str) -> dict[str, Any]:
        """Controller parameters actually used for ``controller``."""
        p = dict(BENCH_CONTROLLER_PARAMS[controller])
        p.update(self.controller_params.get(controller, {}))
        return p

    def episode_settings(self) -> dict[str, Any]:
        """Everything that determines an episode's result, except its key (JSON-able).

        A resumed run must match these; controllers, seeds and the target count may change.
        """
        r = self.run
        world = None if r.world is None else replace(r.world, reset_noise=float(self.reset_noise))
        # sensing and perception settings only where they differ from the defaults, so
        # manifests of earlier default benchmarks stay valid
        seen: dict[str, Any] = {}
        if r.sensing != "auto":
            seen["sensing"] = r.sensing
        if r.sensing_kind == "depth":
            seen["depth_sensor"] = r.depth_sensor.to_dict()
        if r.perception != PerceptionConfig():
            seen["perception"] = r.perception.to_dict()
        if r.world_factory != "mujoco" or r.world_params:  # idem for the world's source
            seen["world_factory"] = r.world_factory
            seen["world_params"] = dict(r.world_params)
        return json_safe(
            {
                **seen,
                "world": None if world is None else world.to_dict(),
                "loop": asdict(replace(r.loop, frame_every=0)),
                "features": r.features,
                "feature_params": dict(r.feature_params),
                "target_seed": r.seed,
                "target_min_rms_px": r.target_min_rms_px,
                "target_max_rms_px": r.target_max_rms_px,
                "disturbance": {k: v for k, v in r.disturbance.to_dict().items() if k != "seed"},
                "controller_params": {c: self.params_of(c) for c in BENCH_CONTROLLERS},
                "estimators": {
                    c: {
                        "name": BENCH_ESTIMATORS[c],
                        "params": dict(DEFAULT_ESTIMATOR_PARAMS.get(BENCH_ESTIMATORS[c], {})),
                    }
                    for c in BENCH_CONTROLLERS
                },
            }
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain dict of the whole benchmark (written to ``DIR/bench.json``)."""
        return {
            "n_targets": self.n_targets,
            "controllers": list(self.controllers),
            "seeds": list(self.seeds),
            "reset_noise": self.reset_noise,
            "timing_steps": int(self.timing_steps),
            "episode_logs": self.episode_logs,
            "episode_settings": self.episode_settings(),
        }


# ------------------------------------------------------------------------------ worker
def _base_record(spec: Mapping[str, Any]) -> dict[str, Any]:
    return {
        "controller": spec["controller"],
        "target_id": int(spec["target_id"]),
        "seed": int(spec["seed"]),
        "error": None,
    }


#: Metric fields of a record (null in an error record).
METRIC_FIELDS = (
    "success",
    "success_metric",
    "success_px",
    "success_mm",
    "initial_rms_px",
    "final_rms_px",
    "initial_rms_mm",
    "final_rms_mm",
    "time_to_converge_s",
    "overshoot_px",
    "overshoot_pct",
    "saturated_fraction",
    "chattering",
    "limit_violations",
    "max_limit_violation",
    "step_time_us_median",
    "step_time_us_p99",
    "steps",
    "sim_time_s",
)


def error_record(spec: Mapping[str, Any], message: str) -> dict[str, Any]:
    """The record of an episode that did not run: its key, ``error`` and null metrics."""
    rec = _base_record(spec)
    rec.update(dict.fromkeys(METRIC_FIELDS))
    rec["error"] = message or "unknown error"
    return {"record": rec, "files": {}}


def _log_path(spec: Mapping[str, Any]) -> str:
    return (
        f"episodes/{spec['controller']}/t{int(spec['target_id']):04d}_s{int(spec['seed'])}.csv.gz"
    )


def run_bench_episode(spec: Mapping[str, Any]) -> dict[str, Any]:
    """Run one benchmark episode from its spec; never raises.

    Parameters
    ----------
    spec : mapping
        Made by :func:`make_specs`: ``controller``, ``target_id``, ``seed``, ``target``
        (arrays as lists), ``settings`` (:meth:`BenchConfig.episode_settings`) and
        ``episode_logs`` (``csv`` or ``none``).

    Returns
    -------
    dict
        ``record``: the flat JSON-able episode record (``error`` is null when it ran, else
        the last line of the traceback and the metrics are null); ``files``: relative path
        -> bytes to write under the results folder (the step log).
    """
    try:
        return _run_episode(spec)
    except BaseException as exc:  # recorded, never raised
        if isinstance(exc, KeyboardInterrupt | SystemExit):
            raise
        lines = traceback.format_exception_only(type(exc), exc)
        msg = lines[-1].strip() if lines else type(exc).__name__
        return error_record(spec, msg)


#: One exploration cache per folder and worker process (its memory outlives an episode).
_CACHES: dict[str, ExploreCache] = {}


def supports_reset_seed() -> bool:
    """Whether :func:`~shapeservo.experiments.episode.run_configured` takes ``reset_seed``
    (needed for a seeded start perturbation, ``reset_noise > 0``)."""
    import inspect

    from shapeservo.experiments.episode import run_configured

    return "reset_seed" in inspect.signature(run_configured).parameters


def episode_run_config(spec: Mapping[str, Any]) -> RunConfig:
    """The :class:`RunConfig` of one benchmark episode (what ``shapeservo run`` would use)."""
    from shapeservo.experiments.scenario import Scenario
    from shapeservo.loop import LoopConfig
    from shapeservo.sim.config import WorldConfig
    from shapeservo.sim.depth_sensor import DepthSensorConfig

    st = spec["settings"]
    name = spec["controller"]
    est = st["estimators"][name]
    return RunConfig(
        world=None if st["world"] is None else WorldConfig.from_dict(st["world"]),
        world_factory=st.get("world_factory", "mujoco"),
        world_params=st.get("world_params", {}),
        loop=LoopConfig(**st["loop"]),
        controller=name,
        estimator=est["name"],
        features=st["features"],
        controller_params=st["controller_params"][name],
        estimator_params=est["params"],
        feature_params=st["feature_params"],
        seed=int(st["target_seed"]),
        target_min_rms_px=float(st["target_min_rms_px"]),
        target_max_rms_px=float(st["target_max_rms_px"]),
        disturbance=Scenario.from_dict({**st["disturbance"], "seed": int(spec["seed"])}),
        sensing=st.get("sensing", "auto"),
        depth_sensor=DepthSensorConfig.from_dict(st.get("depth_sensor", {})),
        perception=PerceptionConfig.from_dict(st.get("perception")),
    )


def _run_episode(spec: Mapping[str, Any]) -> dict[str, Any]:
    from shapeservo.experiments.episode import run_configured
    from shapeservo.geometry import rms_distance
    from shapeservo.sim.targets import Target

    t_wall = time.perf_counter()
    cfg = episode_run_config(spec)
    tgt = spec["target"]
    target = Target(
        q=tgt["q"],
        centreline_px=tgt["centreline_px"],
        centreline_3d=tgt["centreline_3d"],
        camera=tgt["camera"],
        meta=tgt["meta"],
    )
    _jit.warm_up(cfg)  # compile before the clock of the episode starts
    kw: dict[str, Any] = {}
    if cfg.world is not None and cfg.world.reset_noise > 0:
        if not supports_reset_seed():
            raise ConfigError(
                "reset_noise > 0 needs run_configured(reset_seed=...); use reset_noise = 0"
            )
        kw["reset_seed"] = int(spec["seed"])
    folder = spec.get("explore_cache")
    if folder:
        kw["explore_cache"] = _CACHES.setdefault(folder, ExploreCache(folder))
    ep, _ = run_configured(cfg, target=target, **kw)
    start_err = rms_distance(ep.start_px, ep.target_px)
    loop = cfg.loop
    s = ep.summary
    m = episode_metrics(
        ep.log,
        start_err,
        float(s["dt"]),
        float(loop.converge_px),
        hold_s=float(loop.hold_s),
        converge_mm=float(loop.converge_mm),
        metric=s.get("success_metric", "px"),
    )
    rec = _base_record(spec)
    rec.update(m)
    rec.update(
        {
            "estimator": s["estimator_name"],
            "features": s["features"],
            "perfect_perception": bool(s["perfect_perception"]),
            "disturbance": s.get("disturbance"),
            "stopped_by": s["stopped_by"],
            "perception_failures": int(s["perception_failures"]),
            "controller_faults": int(s["controller_faults"]),
            "explore_s": float(s["explore_s"]),
            "target_rms_px_from_start": float(tgt["meta"].get("rms_px_from_start", math.nan)),
            "duration_s": float(loop.duration),
            "converge_px": float(loop.converge_px),
            "wall_s": time.perf_counter() - t_wall,
            "explore_wall_s": float(s["explore_wall_s"]),
            "explore_cached": bool(s.get("explore_cached", False)),
            "ms_per_step_median": dict(s["ms_per_step_median"]),
            "pid": os.getpid(),
            "log": None,
        }
    )
    files: dict[str, bytes] = {}
    if spec.get("episode_logs", "csv") == "csv":
        rel = _log_path(spec)
        files[rel] = gzip.compress(ep.log.to_csv(index=False).encode("utf-8"), mtime=0)
        rec["log"] = rel
    return {"record": json_safe(rec), "files": files}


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


# -------------------------------------------------------------------------- micro timing
def time_step_micro(
    config: BenchConfig, n_steps: int = 2000, controllers: Sequence[str] = ("smc", "mpc")
) -> dict[str, Any]:
    """Per-step time of ``controllers`` on a linear plant (p = q = 6), the bench's limits.

    Each controller (with the bench's parameters and estimator) servoes a
    :class:`~shapeservo.plants.LinearPlant` with a fixed well-conditioned ``J`` from random
    starts (a new one every 300 steps, large enough to saturate); only ``step()`` is timed.
    The controllers alternate in blocks of 100 steps so that both see the same machine load.

    Returns
    -------
    dict
        Per controller ``median_us`` and ``p99_us``, and ``mpc_over_smc`` (ratio of medians)
        when both are timed.
    """
    import numpy as np

    from shapeservo.control import make_controller
    from shapeservo.plants import LinearPlant

    r = config.run
    lo, hi = (np.array(r.world.u_min), np.array(r.world.u_max))
    dt = r.world.dt
    rng = np.random.default_rng(0)
    Uq, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    Vq, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    J = Uq @ np.diag(np.linspace(200.0, 50.0, 6)) @ Vq.T
    times: dict[str, list[float]] = {c: [] for c in controllers}
    ctls = {}
    plants = {}
    for c in controllers:
        est = BENCH_ESTIMATORS[c]
        ctls[c] = make_controller(
            c,
            n_features=6,
            n_joints=6,
            dt=dt,
            u_min=tuple(lo),
            u_max=tuple(hi),
            estimator=est,
            controller_params=config.params_of(c),
            estimator_params=DEFAULT_ESTIMATOR_PARAMS.get(est, {}),
        )
    starts = [rng.normal(size=6) * 20.0 for _ in range(n_steps // 300 + 2)]
    state: dict[str, Any] = {c: None for c in controllers}
    clock = time.perf_counter_ns
    block = 100
    for b0 in range(0, n_steps, block):
        for c in controllers:
            ctl = ctls[c]
            for k in range(b0, min(b0 + block, n_steps)):
                if k % 300 == 0:
                    plants[c] = LinearPlant(J, starts[k // 300], dt)
                    state[c] = plants[c].reset()
                    ctl.reset(state[c], np.zeros(6), J * 0.8)
                t0 = clock()
                out = ctl.step(state[c])
                times[c].append((clock() - t0) / 1000.0)
                state[c] = plants[c].step(out.u)
    res: dict[str, Any] = {
        "what": "controller.step() on a LinearPlant, p = q = 6, bench limits, parameters and "
        "estimators",
        "n_steps": int(n_steps),
    }
    for c in controllers:
        t = np.asarray(times[c][50:])
        res[c] = {"median_us": float(np.median(t)), "p99_us": float(np.quantile(t, 0.99))}
    if "smc" in res and "mpc" in res:
        res["mpc_over_smc"] = res["mpc"]["median_us"] / res["smc"]["median_us"]
    return res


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
    outp.mkdir(parents=True, exist_ok=True)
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
    if int(config.timing_steps) > 0 and {"smc", "mpc"} & set(config.controllers):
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
        est = BENCH_ESTIMATORS[c]
        run = replace(
            config.run,
            controller=c,
            estimator=est,
            controller_params=config.params_of(c),
            estimator_params=DEFAULT_ESTIMATOR_PARAMS.get(est, {}),
        )
        _jit.warm_up(run)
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
