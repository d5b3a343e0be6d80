"""What a benchmark runs: its controllers, their estimators and parameters, and
:class:`BenchConfig` (validated on construction; its ``episode_settings`` are what a resumed
run must match)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from types import MappingProxyType
from typing import Any

import shapeservo.sim  # noqa: F401  (sets MUJOCO_GL before anything imports mujoco)
from shapeservo._validate import check_positive
from shapeservo.bench.store import (
    json_safe,
)
from shapeservo.control import CONTROLLERS
from shapeservo.errors import ConfigError
from shapeservo.experiments.config import (
    DEFAULT_CONTROLLER_PARAMS,
    DEFAULT_ESTIMATOR_PARAMS,
    RunConfig,
)
from shapeservo.perception.config import PerceptionConfig

__all__ = [
    "BENCH_CONTROLLERS",
    "BENCH_CONTROLLER_PARAMS",
    "BENCH_ESTIMATORS",
    "BenchConfig",
    "parse_controllers",
    "parse_seeds",
]

#: Controllers of the benchmark, in table order: every registered one
#: (:data:`shapeservo.control.CONTROLLERS`).
BENCH_CONTROLLERS = tuple(CONTROLLERS)

#: Default controller parameters per controller: the same as ``shapeservo run``'s.
BENCH_CONTROLLER_PARAMS: Mapping[str, Mapping[str, Any]] = MappingProxyType(
    {name: dict(DEFAULT_CONTROLLER_PARAMS[name]) for name in BENCH_CONTROLLERS}
)

#: Estimator of each controller (the registry's defaults, spelled out for the record).
BENCH_ESTIMATORS: Mapping[str, str] = MappingProxyType(
    {name: CONTROLLERS[name][1] for name in BENCH_CONTROLLERS}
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
                    f"bad seed {p[:40]!r} in {str(text)[:60]!r}; expected non-negative "
                    "integers or ranges like 0-9"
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
    if max(out) > 2**63 - 1:
        raise ConfigError(f"seeds must be at most 2^63 - 1, got {str(max(out))[:30]}...")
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
        disables it.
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
        (``DIR/explore/``, see :mod:`shapeservo.episode.explore_cache`); the episodes are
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
        from shapeservo.episode.scenes import EpisodeScenes

        EpisodeScenes.check(self.run)  # a world that cannot take the scenario fails here
        check_positive(self.reset_noise, "reset_noise", allow_zero=True)
        if self.reset_noise > 0 and self.run.world is None:
            raise ConfigError(
                f"reset_noise = {self.reset_noise} perturbs the scene's start, but world "
                f"{self.run.world_factory!r} takes its own table; set it there"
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
        if r.preset != "tuned":  # idem for the parameter preset
            seen["preset"] = r.preset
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
