"""Explore once per target and start state, reuse the exploration for every controller.

The exploratory moves that give the initial Jacobian do not depend on the controller, so
the benchmark runs them once per (scene, target, start state, perception, disturbance) and
starts every controller's episode from the same :class:`~shapeservo.loop.Exploration`: the
initial Jacobian, the world's state after the moves and the perceiver as they left it. An
episode started from the cache is bit-identical to one that explored by itself.

The key is a SHA-256 digest of everything the exploration depends on: the world's
configuration, the loop's settings (all but those that only matter after the start), the
feature map, the velocity limits, the target's hint, the start seed, the disturbance
scenario, the package version **and the package's source code**, so a changed scene or a
changed program never reads a stale entry. Entries are pickles written atomically, one file
per key, under an exclusive lock so that parallel workers on one machine explore a key once.
Only read caches you wrote yourself: unpickling runs code.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import hashlib
import json
import os
import pickle
from collections.abc import Iterator, Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from shapeservo.io import atomic_write_bytes

__all__ = ["ExploreCache", "exploration_key", "source_digest"]

#: Loop settings that only matter after the exploration (not part of the key).
_AFTER_START = frozenset({"duration", "converge_px", "hold_s", "frame_every", "watchdog_s"})


@functools.cache
def source_digest() -> str:
    """SHA-256 of the package's Python source (any code change changes it)."""
    import shapeservo

    root = Path(shapeservo.__file__).parent
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def _plain(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    return x


def exploration_key(
    *,
    world: Mapping[str, Any],
    loop: Any,
    features: str,
    feature_params: Mapping[str, Any],
    u_min: Any,
    u_max: Any,
    target_px: Any,
    reset_seed: int | None,
    disturbance: Mapping[str, Any],
    perception: Mapping[str, Any] | None = None,
) -> str:
    """Digest (hex) of everything an exploration depends on (see the module docstring).

    Parameters
    ----------
    world : mapping
        ``WorldConfig.to_dict()`` of the world the exploration runs in.
    loop : LoopConfig
        The episode's loop settings.
    features, feature_params
        Feature map name and parameters.
    u_min, u_max : array_like
        The velocity limits the exploration moves within (rad/s).
    target_px : array_like (N, 2)
        Target centreline (px); its first point orients perception's first frame.
    reset_seed : int or None
        Seed of the start perturbation.
    disturbance : mapping
        The episode's disturbance scenario (``Scenario.to_dict()``, with its seed).
    perception : mapping, optional
        The run's ``[perception]`` section (``PerceptionConfig.to_dict()``): segmenter and
        thresholds the exploration's measurements went through.
    """
    import shapeservo

    loop_d = {k: v for k, v in asdict(loop).items() if k not in _AFTER_START}
    doc = {
        "version": shapeservo.__version__,
        "source": source_digest(),
        "world": world,
        "loop": loop_d,
        "features": features,
        "feature_params": dict(feature_params),
        "u_min": np.asarray(u_min, dtype=float),
        "u_max": np.asarray(u_max, dtype=float),
        "target_px": np.asarray(target_px, dtype=float),
        "reset_seed": reset_seed,
        "disturbance": dict(disturbance),
    }
    if perception is not None:
        doc["perception"] = dict(perception)
    text = json.dumps(_plain(doc), sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()


class ExploreCache:
    """Explorations on disk under ``folder`` (one pickle per key), remembered in memory too.

    Parameters
    ----------
    folder : path-like
        Where the entries live (made when needed).
    """

    def __init__(self, folder: str | os.PathLike[str]) -> None:
        self.folder = Path(folder)
        self._mem: dict[str, bytes] = {}
        self.hits = 0
        self.misses = 0

    def _path(self, key: str) -> Path:
        return self.folder / f"{key}.pkl"

    def get(self, key: str) -> Any | None:
        """The entry of ``key`` (a fresh copy every call), or ``None``."""
        data = self._mem.get(key)
        if data is None:
            try:
                data = self._path(key).read_bytes()
            except FileNotFoundError:
                self.misses += 1
                return None
            self._mem[key] = data
        self.hits += 1
        return pickle.loads(data)

    def put(self, key: str, value: Any) -> None:
        """Store ``value`` under ``key`` (atomically; a later ``get`` returns a copy)."""
        data = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
        self._mem[key] = data
        self.folder.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(self._path(key), data)

    @contextlib.contextmanager
    def locked(self, key: str) -> Iterator[None]:
        """Hold an exclusive lock on ``key`` (other processes wait): explore it once."""
        self.folder.mkdir(parents=True, exist_ok=True)
        with open(self.folder / f"{key}.lock", "a+b") as fh:
            fcntl.flock(fh, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)
