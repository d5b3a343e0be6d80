"""The configuration of a run: world, loop, controller, estimator, features, target.

Loaded from TOML (or YAML when PyYAML is installed) and overridable from the command line.
Every section is validated when the file is read, with a message that names the bad key.

Example file::

    seed = 0
    controller = "smc"          # smc, smc-erf-joint, smc-clip, smc-paper, smc-scaled, ...
    preset = "tuned"            # or "paper": the paper's literal gains
    estimator = "paper"         # paper, paper-literal, broyden, rls, kalman, sliding-ls, fixed
    features = "bezier3"

    [controller_params]
    eps1 = 2.0

    [world]                     # see shapeservo.worlds
    factory = "mujoco"          # or "elastica", or "package.module:callable"
    u_max = [0.08, 0.08, 0.1, 0.15, 0.15, 0.2]

    [loop]
    duration = 25.0

    [disturbance]               # see shapeservo.experiments.scenario
    noise_px = 1.0

    [perception]                # see shapeservo.perception.config
    segmenter = "hsv"
    lower = [170, 110, 50]
    upper = [22, 255, 255]

A 3-D run (``features = "points3d"``) sees the cable through an RGB-D sensor model
(``[depth_sensor]``, see :mod:`shapeservo.sim.depth_sensor`), or through two colour cameras
with ``sensing = "stereo"`` (``--perception stereo`` on the command line).
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

from shapeservo._validate import (
    MAX_JOINT_SPEED,
    check_at_most,
    check_call_args,
    check_limits,
    check_positive,
    check_table,
    short,
)
from shapeservo.control import CONTROLLERS, PRESETS
from shapeservo.errors import ConfigError
from shapeservo.estimation import ESTIMATORS
from shapeservo.experiments.scenario import Scenario
from shapeservo.loop import LoopConfig
from shapeservo.perception.config import PerceptionConfig
from shapeservo.sim.config import WorldConfig
from shapeservo.sim.depth_sensor import DepthSensorConfig
from shapeservo.worlds import WorldFactory, load_factory

__all__ = ["DEFAULT_WORLD", "SENSING", "RunConfig", "load_config"]

#: How the cable is seen: ``auto`` = ``image`` for 2-D features, ``depth`` for 3-D ones;
#: ``stereo`` = two colour cameras (the second is added to a one-camera world).
SENSING = ("auto", "image", "depth", "stereo")

#: The default scene of ``shapeservo run``: the world's defaults with tight, asymmetric
#: velocity limits so that saturation is active for a good part of the motion.
DEFAULT_WORLD = {
    "u_max": [0.06, 0.06, 0.08, 0.12, 0.12, 0.15],
    "u_min": [-0.05, -0.07, -0.06, -0.1, -0.14, -0.12],
}
#: Controller parameters of the default scene, per controller: none beyond the library's
#: own defaults (the tuned settings live in ``SMCConfig`` and the estimators; the paper's
#: literal gains are ``preset = "paper"``). Kept as the place to add scene-specific ones.
DEFAULT_CONTROLLER_PARAMS: dict[str, dict[str, Any]] = {name: {} for name in CONTROLLERS}
#: Estimator parameters of the default scene: the library defaults (see
#: :class:`~shapeservo.estimation.JacobianEstimator`: a 5-frame window for the learning laws;
#: ``window = "auto"`` chooses it from the measured noise).
DEFAULT_ESTIMATOR_PARAMS: dict[str, dict[str, Any]] = {name: {} for name in ESTIMATORS}


#: Largest memory the frames kept for a run's animation may take, bytes.
MAX_FRAME_BYTES = 2 * 2**30
#: Longest episode a configuration may ask for, s (simulated).
MAX_DURATION_S = 3600.0
#: Largest start perturbation of the joints (``[world] reset_noise``, half-width), rad.
MAX_RESET_NOISE = 0.5
#: Upper bounds of the settings whose large values would hang a run (a time spent before
#: the servoing starts) or take the machine's memory (a kernel or filter size), checked with
#: the rest before any work: ``key -> (largest value, unit)``. The other sizes have bounds
#: of their own classes; every number of a file is at most ``MAX_CONFIG_NUMBER``.
BOUNDS: dict[str, tuple[float, str]] = {
    "loop.duration": (MAX_DURATION_S, "s"),
    "loop.explore_duration": (60.0, "s"),
    "loop.explore_settle": (60.0, "s"),
    "loop.feature_tau": (60.0, "s"),
    "loop.hold_s": (MAX_DURATION_S, "s"),
    "loop.stall_s": (MAX_DURATION_S, "s"),
    "world.dt": (1.0, "s"),
    "world.reset_noise": (MAX_RESET_NOISE, "rad"),
    "world.settle_time": (60.0, "s"),
    "world.post_drift_start": (MAX_DURATION_S, "s"),
    "perception.open_px": (50, "px"),
    "perception.extractor.max_components": (1000, ""),
    "depth_sensor.noise_corr_px": (50, "px"),
    "depth_sensor.edge_px": (50, "px"),
}


def _frozen(d: Mapping[str, Any] | None) -> Mapping[str, Any]:
    return MappingProxyType(dict(d or {}))


@dataclass(frozen=True)
class RunConfig:
    """Everything one ``shapeservo run`` episode needs (validated on construction).

    Attributes
    ----------
    world : WorldConfig or None
        The scene given to a scene factory (see :mod:`shapeservo.worlds`); ``None`` for a
        factory that takes its own table (``world_params``).
    world_factory : str
        Where the world comes from: ``mujoco`` (default), ``elastica`` or
        ``"package.module:callable"`` (``factory`` in ``[world]``; ``--world``).
    world_params : mapping
        The ``[world]`` keys that are not scene fields, passed to the factory.
    loop : LoopConfig
        Episode settings.
    controller : str
        The controller: smc (default), smc-vector, smc-erf-joint, smc-clip, smc-paper,
        smc-scaled, classic or mpc (see ``shapeservo.control.CONTROLLERS``).
    estimator : str or None
        The Jacobian estimator: paper, paper-literal, broyden, rls, kalman or fixed (see
        ``shapeservo.estimation.ESTIMATORS``); ``None`` takes the controller's.
    features : str
        The feature map, e.g. bezier3 or points3 (see ``shapeservo.features.FEATURES``).
    controller_params, estimator_params, feature_params : mapping
        Keyword arguments of each part. Controller parameters are added to the defaults of
        the chosen controller (:data:`DEFAULT_CONTROLLER_PARAMS`); estimator parameters,
        when given, replace the estimator's defaults.
    preset : str
        ``tuned`` (the library defaults) or ``paper`` (the paper's literal gains), see
        :data:`shapeservo.control.PRESETS`.
    seed : int
        Seed of the target draw.
    target_min_rms_px : float
        Smallest RMS distance of the drawn target from the start shape, px.
    target_max_rms_px : float
        Largest RMS distance of the drawn target from the start shape, px.
    disturbance : Scenario
        What goes wrong in the episode (nothing by default); see
        :mod:`shapeservo.experiments.scenario`.
    perception : PerceptionConfig
        Segmentation, extraction and tracking of the camera image (``[perception]``); see
        :mod:`shapeservo.perception.config`.
    sensing : str
        How the cable is seen, one of :data:`SENSING`: ``image`` (one colour camera),
        ``depth`` (an RGB-D camera), ``stereo`` (two colour cameras); ``auto`` is ``image``
        for 2-D features and ``depth`` for 3-D ones. ``loop.perfect_perception`` replaces
        the images by the simulator's ground truth of the same kind. On the command line:
        ``--perception``.
    depth_sensor : DepthSensorConfig
        The RGB-D sensor model of ``depth`` sensing (seeded by its ``seed`` and the
        episode's).
    """

    world: WorldConfig | None = field(default_factory=lambda: WorldConfig.from_dict(DEFAULT_WORLD))
    world_factory: str = "mujoco"
    world_params: Mapping[str, Any] = field(default_factory=lambda: _frozen({}))
    loop: LoopConfig = field(default_factory=LoopConfig)
    controller: str = "smc"
    estimator: str | None = None
    features: str = "bezier3"
    controller_params: Mapping[str, Any] = field(default_factory=lambda: _frozen({}))
    estimator_params: Mapping[str, Any] | None = None
    feature_params: Mapping[str, Any] = field(default_factory=lambda: _frozen({}))
    preset: str = "tuned"
    seed: int = 0
    target_min_rms_px: float = 20.0
    target_max_rms_px: float = 60.0
    disturbance: Scenario = field(default_factory=Scenario)
    perception: PerceptionConfig = field(default_factory=PerceptionConfig)
    sensing: str = "auto"
    depth_sensor: DepthSensorConfig = field(default_factory=DepthSensorConfig)

    def __post_init__(self) -> None:
        from shapeservo.features import FEATURES

        if self.controller not in CONTROLLERS:
            raise ConfigError(
                f"unknown controller {self.controller!r}; expected one of {sorted(CONTROLLERS)}"
            )
        if self.estimator is not None and self.estimator not in ESTIMATORS:
            raise ConfigError(
                f"unknown estimator {self.estimator!r}; expected one of {sorted(ESTIMATORS)}"
            )
        if self.features not in FEATURES:
            raise ConfigError(
                f"unknown feature map {self.features!r}; expected one of {sorted(FEATURES)}"
            )
        if self.preset not in PRESETS:
            raise ConfigError(f"unknown preset {self.preset!r}; expected one of {sorted(PRESETS)}")
        if self.sensing not in SENSING:
            raise ConfigError(f"unknown sensing {self.sensing!r}; expected one of {list(SENSING)}")
        if not isinstance(self.loop, LoopConfig):
            raise ConfigError(f"loop must be a LoopConfig, got {type(self.loop).__name__}")
        self._check_world()
        self._check_bounds()
        if self.world is not None:
            check_limits(self.world.u_min, self.world.u_max, max_speed=MAX_JOINT_SPEED)
        if isinstance(self.depth_sensor, Mapping):
            object.__setattr__(self, "depth_sensor", DepthSensorConfig.from_dict(self.depth_sensor))
        if not isinstance(self.depth_sensor, DepthSensorConfig):
            raise ConfigError(
                f"depth_sensor must be a DepthSensorConfig, got {type(self.depth_sensor).__name__}"
            )
        three_d = self.features_3d
        kind = self.sensing_kind
        if kind == "image" and three_d:
            raise ConfigError("sensing 'image' sees 2-D only; points3d needs depth or stereo")
        if kind == "depth" and not three_d:
            raise ConfigError(
                f"sensing 'depth' lifts to 3-D features; got 2-D features {self.features!r} "
                "(use features = 'points3d')"
            )
        if kind == "depth" and self.disturbance.noise_px > 0:
            raise ConfigError(
                f"noise_px = {self.disturbance.noise_px} is image noise in px and "
                "would be added to 3-D points in m; depth noise is the [depth_sensor] model's "
                "noise_at_1m"
            )
        if kind == "stereo" and self.world is not None:
            from shapeservo.sim.config import with_side_camera

            object.__setattr__(self, "world", with_side_camera(self.world))
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"seed must be an integer >= 0, got {self.seed!r}")
        check_positive(self.target_min_rms_px, "target_min_rms_px", allow_zero=True)
        check_positive(self.target_max_rms_px, "target_max_rms_px")
        if self.target_max_rms_px <= self.target_min_rms_px:
            raise ConfigError("target_max_rms_px must exceed target_min_rms_px")
        if not isinstance(self.perception, PerceptionConfig):
            raise ConfigError(f"perception must be a PerceptionConfig, got {self.perception!r}")
        self._check_camera()
        self._check_frames_fit()
        self._check_controller()
        object.__setattr__(self, "controller_params", _frozen(self.controller_params))
        object.__setattr__(self, "feature_params", _frozen(self.feature_params))
        if self.estimator_params is not None:
            object.__setattr__(self, "estimator_params", _frozen(self.estimator_params))

    @property
    def factory(self) -> WorldFactory:
        """The resolved :attr:`world_factory`."""
        return load_factory(self.world_factory)

    def _check_world(self) -> None:
        """A scene for scene factories; no scene edits for the others."""
        takes_scene = self.factory.takes_scene
        object.__setattr__(self, "world_params", _frozen(_plain_params(self.world_params)))
        if takes_scene and self.world is None:  # e.g. --world mujoco over a factory's table
            object.__setattr__(self, "world", WorldConfig.from_dict(DEFAULT_WORLD))
        if takes_scene and not isinstance(self.world, WorldConfig):
            raise ConfigError(
                f"world factory {self.world_factory!r} takes a scene; world must be a "
                f"WorldConfig, got {type(self.world).__name__}"
            )
        self._check_world_params()
        if takes_scene:
            return
        if self.world is not None and self.world != WorldConfig.from_dict(DEFAULT_WORLD):
            raise ConfigError(
                f"world factory {self.world_factory!r} takes its own table, so the scene "
                "settings of [world] (WorldConfig keys) would be lost; name the factory in "
                "[world] (factory = ...) and give its own keys there"
            )
        object.__setattr__(self, "world", None)  # the factory's own table describes it
        sc = self.disturbance
        edits = [
            name
            for name, on in (
                ("another cable (stiffness_scale/length_scale)", sc.cable_changed),
                ("an occluder (occlusion)", sc.occlusion > 0),
                ("a drifting clamp (post_drift)", any(sc.post_drift)),
                ("a second camera (sensing = 'stereo')", self.sensing == "stereo"),
            )
            if on
        ]
        if edits:
            raise ConfigError(
                f"world factory {self.world_factory!r} takes its own table, so the run cannot "
                f"add {', '.join(edits)} to its scene; make it a scene factory "
                "(takes_scene = True, see shapeservo.worlds) or drop those settings"
            )

    def _check_world_params(self) -> None:
        """The factory must take the ``[world]`` keys that are not scene fields, so a
        mistyped key is refused when the file is read, not when the world is built."""
        import inspect

        factory = self.factory
        why = factory.refusal(self.world, self.world_params)
        if why is None:
            return
        if not factory.takes_scene:
            raise ConfigError(f"[world] of world {self.world_factory!r}: {why}")
        scene_keys = sorted(f.name for f in fields(WorldConfig))
        takes = [
            p.name
            for p in list(inspect.signature(factory.make).parameters.values())[1:]
            if p.kind is not p.VAR_KEYWORD
        ]
        raise ConfigError(
            f"unknown key(s) in [world]: {sorted(self.world_params)}; world "
            f"{self.world_factory!r} takes the scene keys {scene_keys}"
            + (f" and {takes}" if takes else "")
        )

    def build_controller(
        self, n_features: int, u_min: Sequence[float], u_max: Sequence[float], dt: float
    ) -> Any:
        """The configured controller with its estimator for ``n_features`` features and the
        arm's limits ``u_min``, ``u_max`` (rad/s, one per joint) at control period ``dt``
        (s): the one builder the episode, the warm-up, the bench timing and this config's
        own check use."""
        from shapeservo.control import make_controller

        lo, hi = tuple(float(x) for x in u_min), tuple(float(x) for x in u_max)
        return make_controller(
            self.controller,
            n_features=n_features,
            n_joints=len(lo),
            dt=dt,
            u_min=lo,
            u_max=hi,
            estimator=self.estimator_name,
            controller_params=self.resolved_controller_params,
            estimator_params=self.resolved_estimator_params,
            preset=self.preset,
        )

    def _check_controller(self) -> None:
        """The controller and estimator parameters are built once, so an unknown, mistyped
        or out-of-range parameter is refused when the file is read, not when the episode
        starts (the limits are the scene's, or placeholders for a world of its own)."""
        import warnings

        from shapeservo.features import make_features

        n = make_features(self.features, **dict(self.feature_params)).dim
        if self.world is not None:
            lo, hi, dt = self.world.u_min, self.world.u_max, self.world.dt
        else:
            lo, hi, dt = (-0.1,) * 6, (0.1,) * 6, 1.0 / 30.0
        check_table(_Params, {"controller_params": self.controller_params})
        with warnings.catch_warnings():  # the episode warns (chattering) when it is built
            warnings.simplefilter("ignore")
            # a larger map is reduced to the arm's range
            ctl = self.build_controller(min(n, len(lo)), lo, hi, dt)
        cfg = getattr(ctl, "config", None)
        if dataclasses.is_dataclass(cfg):
            check_table(type(cfg), dict(self.controller_params), "controller_params")
        est = getattr(ctl, "estimator", None)
        if est is not None and self.estimator_params:
            check_call_args(type(est).__init__, dict(self.estimator_params), "estimator_params")

    def _check_bounds(self) -> None:
        """Every setting of :data:`BOUNDS` within its bound."""
        for key, (limit, unit) in BOUNDS.items():
            obj: Any = self
            for part in key.split("."):
                obj = getattr(obj, part, None)
            if isinstance(obj, numbers.Real) and not isinstance(obj, bool):
                shown = key.replace("extractor.", "")
                check_at_most(obj, limit, shown, f" {unit}" if unit else "")

    def _check_camera(self) -> None:
        """``loop.camera`` names a camera of the scene (an index or a name)."""
        if self.world is None:
            return
        names = [c.name for c in self.world.cameras]
        cam = self.loop.camera
        ok = (
            cam in names
            if isinstance(cam, str)
            else not isinstance(cam, bool) and isinstance(cam, int) and 0 <= cam < len(names)
        )
        if not ok:
            raise ConfigError(
                f"loop.camera = {short(cam)} is not a camera of the scene; expected an index "
                f"0..{len(names) - 1} or one of {names}"
            )

    def _check_frames_fit(self) -> None:
        """The frames kept for the animation must fit in memory (:data:`MAX_FRAME_BYTES`)."""
        every = int(self.loop.frame_every)
        if every == 0 or self.world is None:
            return
        cams = {i: c for i, c in enumerate(self.world.cameras)}
        cams.update({c.name: c for c in self.world.cameras})
        cam = cams.get(self.loop.camera, self.world.cameras[0])
        n = math.ceil(self.loop.duration / (self.world.dt * every)) + 1
        size = n * cam.width * cam.height * 3
        if size > MAX_FRAME_BYTES:
            need = math.ceil(every * size / MAX_FRAME_BYTES)
            raise ConfigError(
                f"loop.duration = {self.loop.duration:g} s keeps {n} camera frames of "
                f"{cam.width}x{cam.height} for the animation ({size / 2**30:.1f} GiB, more "
                f"than {MAX_FRAME_BYTES / 2**30:.0f} GiB); set loop.frame_every >= {need} "
                "(or 0: no animation), or a shorter duration"
            )

    @property
    def sensing_kind(self) -> str:
        """``image``, ``depth`` or ``stereo``: :attr:`sensing` with ``auto`` resolved."""
        if self.sensing != "auto":
            return self.sensing
        return "depth" if self.features_3d else "image"

    @property
    def features_3d(self) -> bool:
        """Whether :attr:`features` describe the 3-D shape (``points3d``)."""
        from shapeservo.features import make_features

        return make_features(self.features, **dict(self.feature_params)).three_d

    @property
    def estimator_name(self) -> str:
        """The estimator actually used (the controller's default when not set)."""
        if self.estimator is not None:
            return self.estimator
        return CONTROLLERS[self.controller][1]

    @property
    def resolved_controller_params(self) -> dict[str, Any]:
        """The chosen controller's defaults updated with ``controller_params``."""
        return {**DEFAULT_CONTROLLER_PARAMS.get(self.controller, {}), **self.controller_params}

    @property
    def resolved_estimator_params(self) -> dict[str, Any]:
        """Estimator parameters: the file's, or the defaults for this estimator."""
        if self.estimator_params is not None:
            return dict(self.estimator_params)
        return dict(DEFAULT_ESTIMATOR_PARAMS.get(self.estimator_name, {}))

    def with_overrides(self, **kw: Any) -> RunConfig:
        """A copy with top-level fields replaced; ``loop_*`` keys replace loop fields."""
        loop_kw = {k[5:]: v for k, v in kw.items() if k.startswith("loop_") and v is not None}
        top = {k: v for k, v in kw.items() if not k.startswith("loop_") and v is not None}
        cfg = replace(self, **top) if top else self
        if loop_kw:
            cfg = replace(cfg, loop=replace(cfg.loop, **loop_kw))
        return cfg

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (JSON/TOML-friendly)."""
        return {
            "seed": self.seed,
            "controller": self.controller,
            "estimator": self.estimator_name,
            "features": self.features,
            "preset": self.preset,
            "controller_params": self.resolved_controller_params,
            "estimator_params": self.resolved_estimator_params,
            "feature_params": dict(self.feature_params),
            "target_min_rms_px": self.target_min_rms_px,
            "target_max_rms_px": self.target_max_rms_px,
            "loop": asdict(self.loop),
            "disturbance": self.disturbance.to_dict(),
            "perception": self.perception.to_dict(),
            "sensing": self.sensing,
            "depth_sensor": self.depth_sensor.to_dict(),
            "world": self.world_table(),
        }

    def world_table(self) -> dict[str, Any]:
        """The ``[world]`` table that rebuilds this world (``factory`` when not the default)."""
        table: dict[str, Any] = {} if self.world is None else self.world.to_dict()
        table.update(dict(self.world_params))
        if self.world_factory != "mujoco":
            table["factory"] = self.world_factory
        return table

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> RunConfig:
        """Build from a nested mapping (a parsed TOML/YAML file); unknown keys raise."""
        if not isinstance(d, Mapping):
            raise ConfigError(f"a run configuration must be a table, got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ConfigError(f"unknown key(s) {unknown}; expected some of {sorted(known)}")
        tables = ("world", "loop", "disturbance", "perception", "depth_sensor")
        for name in tables:
            if name in d and not isinstance(d[name], Mapping):
                raise ConfigError(
                    f"{name} must be a table ([{name}] in TOML), got {short(d[name])}"
                )
        check_table(cls, {k: v for k, v in d.items() if k not in tables})
        kw = dict(d)
        kw.update(_split_world(kw.pop("world", {}) or {}))
        loop = kw.pop("loop", {}) or {}
        loop_known = {f.name for f in fields(LoopConfig)}
        bad = sorted(set(loop) - loop_known)
        if bad:
            raise ConfigError(
                f"unknown key(s) in [loop]: {bad}; expected some of {sorted(loop_known)}"
            )
        check_table(LoopConfig, loop, "loop")
        kw["loop"] = LoopConfig(**loop)
        disturbance = dict(kw.pop("disturbance", {}) or {})
        check_table(Scenario, disturbance, "disturbance")
        kw["disturbance"] = Scenario.from_dict(disturbance)
        perception = kw.pop("perception", None)
        if perception is not None:
            from shapeservo.perception.centreline import ExtractorConfig

            check_table(PerceptionConfig, perception, "perception")
            check_table(ExtractorConfig, perception, "perception")
        kw["perception"] = PerceptionConfig.from_dict(perception)
        depth = dict(kw.pop("depth_sensor", {}) or {})
        check_table(DepthSensorConfig, depth, "depth_sensor")
        kw["depth_sensor"] = DepthSensorConfig.from_dict(depth)
        try:
            return cls(**kw)
        except TypeError as exc:
            raise ConfigError(f"bad run configuration: {exc}") from None


@dataclass(frozen=True)
class _Params:
    """The parameter tables' shape (a table of keyword arguments)."""

    controller_params: Mapping[str, Any]


def _plain_params(params: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of a factory's ``[world]`` keys as plain TOML/JSON values (a config
    object with ``to_dict()`` becomes its table), so the run's config.json and the bench's
    manifest can hold them."""

    def plain(v: Any, where: str) -> Any:
        if hasattr(v, "to_dict") and callable(v.to_dict):
            return plain(v.to_dict(), where)
        if isinstance(v, Mapping):
            return {str(k): plain(x, f"{where}.{k}") for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [plain(x, f"{where}[{i}]") for i, x in enumerate(v)]
        if v is None or isinstance(v, str | bool | int | float):
            return v
        raise ConfigError(
            f"[world] {where} = {v!r} is not a plain value (a table, list, string, number or "
            "boolean, or an object with to_dict())"
        )

    return {str(k): plain(v, str(k)) for k, v in params.items()}


def _split_world(table: Mapping[str, Any]) -> dict[str, Any]:
    """``world``, ``world_factory`` and ``world_params`` of a ``[world]`` table."""
    if not isinstance(table, Mapping):
        raise ConfigError(f"[world] must be a table, got {type(table).__name__}")
    rest = dict(table)
    spec = rest.pop("factory", "mujoco")
    if not isinstance(spec, str):
        raise ConfigError(f"world.factory must be a string, got {short(spec)}")
    if not load_factory(spec).takes_scene:
        return {"world": None, "world_factory": spec, "world_params": rest}
    scene_keys = {f.name for f in fields(WorldConfig)}
    params = {k: rest.pop(k) for k in sorted(set(rest) - scene_keys)}
    check_table(WorldConfig, rest, "world")
    scene = {**DEFAULT_WORLD, **rest}
    return {
        "world": WorldConfig.from_dict(scene),
        "world_factory": spec,
        "world_params": params,
    }


def _yaml_loader() -> Any:
    """PyYAML's SafeLoader with YAML 1.2 booleans: only true/false (``yes``, ``no``, ``on``
    and ``off`` stay strings, which a boolean key then refuses)."""
    import re

    import yaml

    class Loader(yaml.SafeLoader):
        pass

    bool_tag = "tag:yaml.org,2002:bool"
    Loader.yaml_implicit_resolvers = {
        ch: [(tag, rx) for tag, rx in rs if tag != bool_tag]
        for ch, rs in yaml.SafeLoader.yaml_implicit_resolvers.items()
    }
    Loader.add_implicit_resolver(
        bool_tag, re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"), list("tTfF")
    )
    return Loader


#: Suffixes of configuration files and their formats.
CONFIG_SUFFIXES = {".toml": "TOML", ".yaml": "YAML", ".yml": "YAML", ".json": "JSON"}


def load_config(path: str | Path | None, world_factory: str | None = None) -> RunConfig:
    """Read a run configuration; ``None`` gives the defaults.

    ``world_factory`` (``--world``) replaces ``factory`` in the file's ``[world]`` table
    before the table is read, so the table's keys are taken as the new factory's.

    TOML (``.toml``), YAML (``.yaml``/``.yml``, needs PyYAML) or JSON (``.json``; the
    ``config.json`` that ``shapeservo run`` writes replays that run). Every problem (a
    missing, unreadable or binary file, a syntax error, a bad key or value) is a
    :class:`~shapeservo.errors.ConfigError` naming the file.
    """
    if path is None:
        if world_factory is None:
            return RunConfig()
        return RunConfig.from_dict({"world": {"factory": world_factory}})
    if not str(path).strip():
        raise ConfigError("--config is empty; name a .toml, .yaml or .json file")
    from shapeservo.io import check_path_text

    check_path_text(path, "--config")
    p = Path(path)
    kind = CONFIG_SUFFIXES.get(p.suffix.lower())
    if kind is None:
        raise ConfigError(
            f"configuration file must end in .toml, .yaml, .yml or .json, got {p.name!r}"
        )
    if not p.exists():
        raise ConfigError(f"configuration file {str(p)!r} does not exist")
    if not p.is_file():
        raise ConfigError(f"configuration file {str(p)!r} is not a file")
    try:
        text = p.read_bytes().decode("utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read {str(p)!r}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{p}: not a text file (not UTF-8); expected {kind}") from None
    if "\x00" in text:
        raise ConfigError(f"{p}: not a text file (holds NUL bytes); expected {kind}")
    data: Any
    if kind == "YAML":
        try:
            import yaml  # type: ignore[import-untyped]
        except ImportError:
            raise ConfigError("YAML configuration needs PyYAML: pip install pyyaml") from None
        try:
            data = yaml.load(text, Loader=_yaml_loader())  # a SafeLoader subclass
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
            why = getattr(exc, "problem", None) or " ".join(str(exc).split())
            raise ConfigError(f"{p}: invalid YAML: {where}{why}") from None
        data = {} if data is None else data
    elif kind == "JSON":
        import json

        try:
            data = json.loads(text)
        except ValueError as exc:
            raise ConfigError(f"{p}: invalid JSON: {exc}") from None
    else:
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"{p}: invalid TOML: {exc}") from None
    if world_factory is not None and isinstance(data, Mapping):
        world = data.get("world") or {}
        if isinstance(world, Mapping):
            data = {**data, "world": {**world, "factory": world_factory}}
    try:
        return RunConfig.from_dict(data)
    except ConfigError as exc:
        raise ConfigError(f"{p}: {exc}") from None
