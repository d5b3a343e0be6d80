"""Disturbance scenarios for ``shapeservo run`` and ``shapeservo bench``.

A :class:`Scenario` gathers everything that can go wrong in one episode; each field is off
by default. ``name=level`` strings (``--disturbance noise=1``) build the standard ones:

==============  =========================================================================
``noise=σ``     Gaussian pixel noise of σ px on every centreline coordinate
``drop=p``      each frame lost with probability p
``delay=k``     measurements k frames late
``failure=p``   perception reports a failure with probability p
``occlusion=f`` an object in front of the cable hides about a fraction f of it (images only)
``camera=deg``  at t = 3 s the camera turns by ``deg`` degrees (pan) and shifts 2 cm; the
                target is re-expressed in the new view, the controller is not told
``drift=mm/s``  the clamped far end drifts sideways at this speed (unmodelled)
``stiffness=x`` the cable is x times as stiff as the one the initial J_hat came from
``length=x``    the cable is x times as long as the one the initial J_hat came from
``latency=k``   every command acts k control periods late (a real arm's command latency)
``accel=a``     joint speeds change at most a rad/s^2 (leading axis, as a UR ``speedj``)
``lag=tau``     the joints follow the command as a first-order lag of tau s
==============  =========================================================================

Scenarios combine with ``+``: ``latency=2+accel=1.5`` is both at once (what a UR arm does
to every controller; see :mod:`shapeservo.sim.actuator`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from shapeservo._validate import check_at_most, check_positive, short
from shapeservo.errors import ConfigError
from shapeservo.perception.disturbed import MeasurementDisturbance

__all__ = ["DISTURBANCES", "Scenario", "parse_disturbance"]


#: Bounds of the levels a scenario may ask for (larger ones are no longer a disturbance the
#: loop could meet, and would only fail after the work started).
MAX_NOISE_PX = 100.0
MAX_DELAY_FRAMES = 1000
MAX_CAMERA_SHIFT_M = 1.0
MAX_CAMERA_ROTATION_DEG = 180.0
MAX_POST_DRIFT_M_S = 0.1
MAX_TIME_S = 3600.0


def _vec3(value: Any, name: str, bound: float, unit: str) -> tuple[float, float, float]:
    """``value`` as 3 finite floats, each within ``+-bound``."""
    try:
        t = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} must be 3 numbers, got {short(value)}") from None
    if len(t) != 3:
        raise ConfigError(f"{name} must be 3 numbers, got {short(value)}")
    if not all(math.isfinite(v) and abs(v) <= bound for v in t):
        raise ConfigError(
            f"{name} must be 3 finite numbers within +-{bound:g} {unit}, got {short(value)}"
        )
    return (t[0], t[1], t[2])


@dataclass(frozen=True)
class Scenario:
    """Disturbances of one episode (all off by default).

    Attributes
    ----------
    noise_px, drop_prob, delay_frames, failure_prob : see
        :class:`~shapeservo.perception.disturbed.MeasurementDisturbance`.
    occlusion : float
        Fraction of the cable hidden by an occluder (0: none), needs image perception.
    occlusion_where : float
        Arc-length position (0 gripper .. 1 far end) of the hidden part.
    camera_move_time : float or None
        Servoing time (s) at which the camera moves; ``None``: it does not.
    camera_translation : 3 floats
        Camera shift, m, world frame.
    camera_rotation_deg : 3 floats
        Camera rotation vector, degrees, camera axes.
    post_drift : 3 floats
        Velocity of the clamped far end, m/s, world frame.
    stiffness_scale, length_scale : float
        Cable of the episode relative to the nominal one used for the initial Jacobian.
    command_latency, accel_limit, tracking_tau : int, float, float
        The arm's actuators (whole periods, rad/s^2, s; 0: ideal), see
        :class:`~shapeservo.sim.config.WorldConfig`.
    seed : int
        Seed of the random measurement disturbances.
    """

    noise_px: float = 0.0
    drop_prob: float = 0.0
    delay_frames: int = 0
    failure_prob: float = 0.0
    occlusion: float = 0.0
    occlusion_where: float = 0.5
    camera_move_time: float | None = None
    camera_translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    camera_rotation_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    post_drift: tuple[float, float, float] = (0.0, 0.0, 0.0)
    stiffness_scale: float = 1.0
    length_scale: float = 1.0
    command_latency: int = 0
    accel_limit: float = 0.0
    tracking_tau: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        _ = self.measurement  # validates the measurement part
        check_at_most(self.noise_px, MAX_NOISE_PX, "noise_px", " px")
        check_at_most(self.delay_frames, MAX_DELAY_FRAMES, "delay_frames", " frames")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"seed must be an integer >= 0, got {short(self.seed)}")
        occ = check_positive(self.occlusion, "occlusion", allow_zero=True)
        if occ >= 0.8:
            raise ConfigError(f"occlusion must be in [0, 0.8), got {occ}")
        where = float(self.occlusion_where)
        if not 0.0 <= where <= 1.0:
            raise ConfigError(f"occlusion_where must be in [0, 1], got {where}")
        if self.camera_move_time is not None:
            check_positive(self.camera_move_time, "camera_move_time", allow_zero=True)
            check_at_most(self.camera_move_time, MAX_TIME_S, "camera_move_time", " s")
        for name, bound, unit in (
            ("camera_translation", MAX_CAMERA_SHIFT_M, "m"),
            ("camera_rotation_deg", MAX_CAMERA_ROTATION_DEG, "degrees"),
            ("post_drift", MAX_POST_DRIFT_M_S, "m/s"),
        ):
            object.__setattr__(self, name, _vec3(getattr(self, name), name, bound, unit))
        for name in ("stiffness_scale", "length_scale"):
            v = check_positive(getattr(self, name), name)
            if not 0.1 <= v <= 10.0:
                raise ConfigError(f"{name} must be in [0.1, 10], got {v}")
        lat = self.command_latency
        if isinstance(lat, bool) or not isinstance(lat, int) or not 0 <= lat <= 100:
            raise ConfigError(f"command_latency must be a whole number in [0, 100], got {lat!r}")
        for name in ("accel_limit", "tracking_tau"):
            object.__setattr__(self, name, check_positive(getattr(self, name), name, True))

    @property
    def actuators(self) -> dict[str, Any]:
        """The actuator settings that differ from an ideal arm, as WorldConfig fields."""
        return {
            k: getattr(self, k)
            for k in ("command_latency", "accel_limit", "tracking_tau")
            if getattr(self, k)
        }

    @property
    def measurement(self) -> MeasurementDisturbance:
        """The measurement part."""
        return MeasurementDisturbance(
            noise_px=self.noise_px,
            drop_prob=self.drop_prob,
            delay_frames=self.delay_frames,
            failure_prob=self.failure_prob,
            seed=self.seed,
        )

    @property
    def cable_changed(self) -> bool:
        """The cable differs from the nominal one."""
        return self.stiffness_scale != 1.0 or self.length_scale != 1.0

    @property
    def active(self) -> bool:
        """Anything is disturbed."""
        return self != Scenario(seed=self.seed)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (TOML/JSON friendly)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Scenario:
        """Build from a ``[disturbance]`` table; unknown keys raise."""
        known = {f.name for f in fields(cls)}
        bad = sorted(set(d) - known)
        if bad:
            raise ConfigError(
                f"unknown key(s) in [disturbance]: {bad}; expected some of {sorted(known)}"
            )
        return cls(**d)


def _whole(level: float, name: str) -> int:
    """``level`` as an int when it is a whole number (``delay=2.7`` is an error, not 2)."""
    if not float(level).is_integer():
        raise ConfigError(f"{name}=LEVEL counts frames: a whole number, got {level:g}")
    return int(level)


def _camera(level: float) -> Scenario:
    return Scenario(
        camera_move_time=3.0,
        camera_rotation_deg=(0.0, float(level), 0.0),
        camera_translation=(0.0, 0.02, 0.0),
    )


DISTURBANCES: dict[str, Any] = {
    "none": lambda level: Scenario(),
    "noise": lambda level: Scenario(noise_px=float(level)),
    "drop": lambda level: Scenario(drop_prob=float(level)),
    "delay": lambda level: Scenario(delay_frames=_whole(level, "delay")),
    "failure": lambda level: Scenario(failure_prob=float(level)),
    "occlusion": lambda level: Scenario(occlusion=float(level)),
    "camera": _camera,
    "drift": lambda level: Scenario(post_drift=(0.0, float(level) / 1000.0, 0.0)),
    "stiffness": lambda level: Scenario(stiffness_scale=float(level)),
    "length": lambda level: Scenario(length_scale=float(level)),
    "latency": lambda level: Scenario(command_latency=_whole(level, "latency")),
    "accel": lambda level: Scenario(accel_limit=float(level)),
    "lag": lambda level: Scenario(tracking_tau=float(level)),
}


def parse_disturbance(text: str, seed: int = 0) -> tuple[str, Scenario]:
    """``"noise=1"`` -> (``"noise=1"``, Scenario); ``"none"`` is the undisturbed case;
    ``"latency=2+accel=1.5"`` combines scenarios (each part sets its own fields)."""
    parts = [p for p in text.split("+")]
    if len(parts) > 1:
        merged: dict[str, Any] = {}
        base = asdict(Scenario())
        for part in parts:
            if not part.strip():
                raise ConfigError(
                    f"empty part in the disturbance {text!r}; expected NAME=LEVEL+..."
                )
            changed = {k: v for k, v in asdict(parse_disturbance(part)[1]).items() if v != base[k]}
            twice = sorted(set(changed) & set(merged))
            if twice:
                raise ConfigError(f"disturbance {text!r} sets {twice} twice")
            merged.update(changed)
        return text.strip(), replace(Scenario(**merged), seed=seed)
    name, _, level = text.strip().partition("=")
    if name not in DISTURBANCES:
        raise ConfigError(f"unknown disturbance {name!r}; expected one of {sorted(DISTURBANCES)}")
    if name != "none" and not level:
        raise ConfigError(f"disturbance {name!r} needs a level, e.g. {name}=1")
    try:
        scenario = DISTURBANCES[name](float(level) if level else 0.0)
    except ValueError as exc:
        raise ConfigError(f"bad level {level!r} for disturbance {name!r}: {exc}") from None
    return text.strip(), replace(scenario, seed=seed)
