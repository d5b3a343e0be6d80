"""Reachable target shapes: move the arm to a random nearby configuration, let the cable settle,
record its centreline.

A target is reachable by construction (it was produced by the arm), differs from the start
shape by at least ``min_rms_px`` pixels RMS on the chosen camera and lies fully inside the
image. Targets are saved to ``.npz`` or ``.json`` files, written atomically.
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo._validate import as_matrix, as_vector, check_positive
from shapeservo.errors import ConfigError, ShapeError, ShapeServoError
from shapeservo.io import atomic_write_bytes, write_json
from shapeservo.polyline import rms_distance
from shapeservo.robot.interface import SettlingWorld, ground_truth_of
from shapeservo.sim.config import WorldConfig
from shapeservo.sim.world import CableWorld

#: Default per-joint half-range (rad) of the random offsets from home.
DEFAULT_MAX_JOINT_OFFSET = (0.15, 0.12, 0.15, 0.3, 0.3, 0.4)
#: Default half-range (rad) of every joint's offset for an arm with other than six joints.
OTHER_ARM_JOINT_OFFSET = 0.2
FORMAT = "shapeservo-targets"
VERSION = 1


@dataclass(frozen=True, eq=False)
class Target:
    """A reachable target shape of the cable.

    Attributes
    ----------
    q : ndarray, shape (n_joints,)
        Joint configuration (rad) that produced the shape.
    centreline_px : ndarray, shape (N, 2)
        Centreline in ``camera`` pixels, ``(column, row)``, gripper end first.
    centreline_3d : ndarray, shape (N, 3)
        Centreline in the world frame (m), gripper end first.
    camera : str
        Name of the camera of ``centreline_px``.
    meta : dict
        Extra information (seed, index, RMS pixel distance from the start shape, ...).
    """

    q: NDArray[np.float64]
    centreline_px: NDArray[np.float64]
    centreline_3d: NDArray[np.float64]
    camera: str = "main"
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        q = as_vector(self.q, "target.q").copy()
        px = as_matrix(self.centreline_px, "target.centreline_px", shape=(None, 2)).copy()
        c3 = as_matrix(self.centreline_3d, "target.centreline_3d", shape=(px.shape[0], 3)).copy()
        for a in (q, px, c3):
            a.flags.writeable = False
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "centreline_px", px)
        object.__setattr__(self, "centreline_3d", c3)
        if not isinstance(self.camera, str):
            raise ConfigError(f"target.camera must be a string, got {self.camera!r}")
        object.__setattr__(self, "meta", dict(self.meta))

    def __repr__(self) -> str:
        return (
            f"Target(q={np.round(self.q, 3).tolist()}, n={self.centreline_px.shape[0]}, "
            f"camera={self.camera!r}, meta={self.meta})"
        )


def rms_px(a: ArrayLike, b: ArrayLike) -> float:
    """RMS Euclidean distance (px) between two corresponding point sets (N x 2)."""
    A = as_matrix(a, "a", shape=(None, 2))
    return rms_distance(A, as_matrix(b, "b", shape=A.shape))


def inside_image(px: ArrayLike, width: int, height: int, margin: float = 0.0) -> bool:
    """True if every point (N x 2, ``(column, row)``) is at least ``margin`` px inside."""
    P = as_matrix(px, "px", shape=(None, 2))
    lo = -0.5 + margin
    return bool(
        np.all(P[:, 0] >= lo)
        and np.all(P[:, 1] >= lo)
        and np.all(P[:, 0] <= width - 0.5 - margin)
        and np.all(P[:, 1] <= height - 0.5 - margin)
    )


def make_targets(
    config: WorldConfig | None,
    n: int,
    seed: int,
    min_rms_px: float = 20.0,
    max_joint_offset: float | Sequence[float] | None = None,
    camera: int | str = 0,
    margin_px: float = 10.0,
    max_rms_px: float | None = None,
    max_tries: int | None = None,
    world: SettlingWorld | None = None,
) -> list[Target]:
    """Generate ``n`` reachable targets.

    Any world with ground truth that can be sent to joint positions and left to settle
    (:class:`~shapeservo.robot.interface.SettlingWorld` and
    :class:`~shapeservo.robot.interface.GroundTruthWorld`, with ``camera_index``,
    ``image_size``, ``camera_intrinsics`` and ``camera_pose``), with any number of joints,
    can make targets; the built-in MuJoCo world is made from ``config`` when no ``world`` is
    given.

    For each candidate, the world is reset to home, the arm is moved to
    ``q0 + uniform(-max_joint_offset, max_joint_offset)`` (clipped to the position limits)
    and the cable settles (``config.settle_time``, then until it is still to 0.1 mm); the
    candidate is kept if its centreline
    differs from the start shape by at least ``min_rms_px`` (and at most ``max_rms_px``) RMS
    pixels on ``camera``, lies at least ``margin_px`` inside the image with the whole cable in
    front of the camera, and the arm reached the configuration (no limit or reach guard hit).

    Parameters
    ----------
    config : WorldConfig or None
        The scene (``WorldConfig()`` when ``None``); ignored when ``world`` is given.
    n : int
        Number of targets (>= 1).
    seed : int
        Seed; the same seed and configuration give the same targets.
    min_rms_px, max_rms_px : float
        Bounds on the RMS pixel distance from the start shape.
    max_joint_offset : float or sequence of n_joints floats
        Half-range (rad) of the random offset of each joint from home; default
        :data:`DEFAULT_MAX_JOINT_OFFSET` for a six-joint arm,
        :data:`OTHER_ARM_JOINT_OFFSET` on every joint of another.
    camera : int or str
        Camera used for the pixel criteria and ``Target.centreline_px``.
    margin_px : float
        Minimum distance (px) of every centreline point from the image border.
    max_tries : int, optional
        Candidates tried before giving up (default ``50 * n``).
    world : SettlingWorld, optional
        An existing world to use (it is reset; left open). Home is ``world.config.q0`` when
        the world has a scene, else where ``reset()`` leaves the arm.

    Returns
    -------
    list of Target

    Raises
    ------
    ShapeServoError
        If fewer than ``n`` candidates pass within ``max_tries``.
    """
    min_rms, max_rms, margin, tries = _check_counts(n, min_rms_px, max_rms_px, margin_px, max_tries)
    own = world is None
    w = CableWorld(config) if world is None else world
    try:
        truth = _check_target_world(w)
        cam_index = w.camera_index(camera)
        names = tuple(getattr(w, "camera_names", ()))
        cam_name = names[cam_index] if cam_index < len(names) else str(camera)
        size = w.image_size(cam_index)
        w.reset()
        start_px = truth.centreline_px(cam_index)
        scene = getattr(w, "config", None)
        q0 = np.array(scene.q0) if isinstance(scene, WorldConfig) else w.q
        q_min, q_max = w.position_limits()
        offset = _joint_offset(max_joint_offset, q0)
        rng = np.random.default_rng(seed)
        out: list[Target] = []
        for k in range(tries):
            if len(out) == n:
                break
            q = np.clip(q0 + rng.uniform(-offset, offset), q_min, q_max)
            px, c3, dist = _settle_and_look(w, truth, q, cam_index, start_px)
            if px is None or not (min_rms <= dist <= max_rms):
                continue
            if not inside_image(px, *size, margin):
                continue
            meta = {
                "seed": int(seed),
                "index": len(out),
                "candidate": k,
                "rms_px_from_start": dist,
                "settle_time": getattr(scene, "settle_time", None),
            }
            out.append(
                Target(q=w.q, centreline_px=px, centreline_3d=c3, camera=cam_name, meta=meta)
            )
        if len(out) < n:
            raise ShapeServoError(
                f"only {len(out)} of {n} targets met min_rms_px = {min_rms_px}, "
                f"max_rms_px = {max_rms_px}, margin_px = {margin_px} in {tries} tries; "
                "increase max_joint_offset or max_tries"
            )
        w.reset()
        return out
    finally:
        if own:
            w.close()


def _check_counts(
    n: Any, min_rms_px: float, max_rms_px: float | None, margin_px: float, max_tries: int | None
) -> tuple[float, float, float, int]:
    """``(min_rms, max_rms, margin, tries)`` of :func:`make_targets`' arguments, checked."""
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ConfigError(f"n must be a positive integer, got {n!r}")
    min_rms = check_positive(min_rms_px, "min_rms_px", allow_zero=True)
    max_rms = np.inf if max_rms_px is None else check_positive(max_rms_px, "max_rms_px")
    if max_rms <= min_rms:
        raise ConfigError(f"max_rms_px = {max_rms_px} must exceed min_rms_px = {min_rms_px}")
    margin = check_positive(margin_px, "margin_px", allow_zero=True)
    tries = 50 * int(n) if max_tries is None else int(max_tries)
    if tries < n:
        raise ConfigError(f"max_tries = {max_tries} must be >= n = {n}")
    return min_rms, max_rms, margin, tries


def _joint_offset(
    max_joint_offset: float | Sequence[float] | None, q0: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The half-range (rad) of the random offset of each joint: the default for the arm's
    number of joints, or the one value / one per joint given; checked."""
    if max_joint_offset is None:
        max_joint_offset = DEFAULT_MAX_JOINT_OFFSET if q0.size == 6 else OTHER_ARM_JOINT_OFFSET
    try:
        offset = np.broadcast_to(np.asarray(max_joint_offset, dtype=float), q0.shape).copy()
    except ValueError:
        raise ConfigError(
            f"max_joint_offset must be one value or {q0.size} (one per joint), got "
            f"{np.size(max_joint_offset)}"
        ) from None
    if not np.all(np.isfinite(offset)) or np.any(offset < 0) or not np.any(offset > 0):
        raise ConfigError(f"max_joint_offset must be >= 0 and not all zero, got {offset}")
    return offset


def _settle_and_look(
    w: Any, truth: Any, q: NDArray[np.float64], cam_index: int, start_px: NDArray[np.float64]
) -> tuple[Any, Any, float]:
    """Send the arm from home to ``q`` (rad) and let the cable settle; ``(px, c3, rms_px
    from the start shape)`` of the true cable, or ``(None, None, nan)`` when the arm did not
    get there or part of the cable is behind the camera."""
    w.reset()
    w.set_joint_positions(q)
    w.wait_until_still(tol=1e-4, max_seconds=5.0)
    if _held_back(w) or not np.allclose(w.q, q, rtol=0.0, atol=1e-6):
        return None, None, float("nan")
    px = truth.centreline_px(cam_index)
    c3 = truth.centreline_3d()
    _, depth = _project_depth(w, c3, cam_index)
    if np.any(depth <= 0.0):
        return None, None, float("nan")
    return px, c3, rms_px(px, start_px)


def _check_target_world(w: Any) -> Any:
    """``w``'s ground truth; ``w`` must be able to settle at joint positions."""
    need = (
        "reset",
        "q",
        "position_limits",
        "set_joint_positions",
        "wait_until_still",
        "camera_index",
        "image_size",
        "camera_intrinsics",
        "camera_pose",
    )
    missing = [m for m in need if not hasattr(w, m)]
    if missing:
        raise ConfigError(
            f"targets are made in a world with ground truth that can settle at joint "
            f"positions; {type(w).__name__} lacks {missing}"
        )
    truth = ground_truth_of(w)
    if truth is None:
        raise ConfigError(
            f"targets are scored on the true cable, and {type(w).__name__} declares no ground "
            "truth (a ground_truth() method, see shapeservo.worlds); give the targets instead"
        )
    return truth


def _held_back(w: Any) -> bool:
    """Whether a world's guards (position limits, reach) stopped the arm on the way."""
    return bool(getattr(w, "n_reach_limited", 0) or getattr(w, "n_position_limited", 0))


def _project_depth(
    w: Any, points: NDArray[np.float64], camera: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    from shapeservo.sim.camera import project

    return project(points, w.camera_intrinsics(camera), w.camera_pose(camera))


def _to_arrays(targets: Sequence[Target]) -> dict[str, Any]:
    if len(targets) == 0:
        raise ConfigError("targets must not be empty")
    n_pts = {t.centreline_px.shape[0] for t in targets}
    if len(n_pts) != 1:
        raise ShapeError(f"all targets must have the same number of points, got {sorted(n_pts)}")
    return {
        "q": np.stack([t.q for t in targets]),
        "centreline_px": np.stack([t.centreline_px for t in targets]),
        "centreline_3d": np.stack([t.centreline_3d for t in targets]),
        "camera": [t.camera for t in targets],
        "meta": [dict(t.meta) for t in targets],
    }


def save_targets(path: str | os.PathLike[str], targets: Sequence[Target]) -> Path:
    """Write ``targets`` atomically to ``path`` (``.npz`` or ``.json``); returns the path."""
    p = Path(path)
    for t in targets:
        if not isinstance(t, Target):
            raise ConfigError(f"targets must be Target instances, got {type(t).__name__}")
    arr = _to_arrays(targets)
    if p.suffix == ".json":
        doc = {"format": FORMAT, "version": VERSION, **arr}
        return write_json(p, doc)
    if p.suffix != ".npz":
        raise ConfigError(f"targets file must end in .npz or .json, got {str(p)!r}")
    buf = io.BytesIO()
    np.savez(
        buf,
        format=np.array(FORMAT),
        version=np.array(VERSION),
        q=arr["q"],
        centreline_px=arr["centreline_px"],
        centreline_3d=arr["centreline_3d"],
        camera=np.array(arr["camera"]),
        meta=np.array(json.dumps(arr["meta"])),
    )
    return atomic_write_bytes(p, buf.getvalue())


def load_targets(path: str | os.PathLike[str]) -> list[Target]:
    """Read targets written by :func:`save_targets`.

    Raises
    ------
    ShapeServoError
        If the file is missing, not a targets file, or its arrays are inconsistent.
    """
    p = Path(path)
    if not p.is_file():
        raise ShapeServoError(f"targets file {str(p)!r} does not exist")
    try:
        if p.suffix == ".json":
            doc = json.loads(p.read_text(encoding="utf-8"))
            fmt, version = doc.get("format"), doc.get("version")
            q, px, c3 = (
                np.asarray(doc[k], dtype=float) for k in ("q", "centreline_px", "centreline_3d")
            )
            cams, metas = list(doc["camera"]), list(doc["meta"])
        else:
            with np.load(p, allow_pickle=False) as z:
                fmt, version = str(z["format"]), int(z["version"])
                q, px, c3 = z["q"], z["centreline_px"], z["centreline_3d"]
                cams = [str(c) for c in z["camera"]]
                metas = json.loads(str(z["meta"]))
    except (OSError, ValueError, KeyError, TypeError, json.JSONDecodeError) as exc:
        raise ShapeServoError(f"cannot read targets from {str(p)!r}: {exc}") from exc
    if fmt != FORMAT or version != VERSION:
        raise ShapeServoError(
            f"{str(p)!r} is not a {FORMAT} v{VERSION} file (format={fmt!r}, version={version!r})"
        )
    m = q.shape[0] if q.ndim == 2 else -1
    if (
        q.ndim != 2
        or px.ndim != 3
        or c3.ndim != 3
        or px.shape[0] != m
        or c3.shape[0] != m
        or len(cams) != m
        or len(metas) != m
    ):
        raise ShapeError(
            f"inconsistent targets in {str(p)!r}: q {q.shape}, centreline_px {px.shape}, "
            f"centreline_3d {c3.shape}, {len(cams)} cameras, {len(metas)} meta"
        )
    return [
        Target(q=q[i], centreline_px=px[i], centreline_3d=c3[i], camera=cams[i], meta=metas[i])
        for i in range(m)
    ]
