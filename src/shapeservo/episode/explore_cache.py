"""Explore once per target and start state, reuse the exploration for every controller.

The exploratory moves that give the initial Jacobian do not depend on the controller, so
the benchmark runs them once per (scene, target, start state, perception, disturbance) and
starts every controller's episode from the same :class:`~shapeservo.loop.Exploration`: the
initial Jacobian, the world's state after the moves and the perceiver's state as they left
it. An episode started from the cache is bit-identical to one that explored by itself.

The key is a SHA-256 digest of everything the exploration depends on: the world's
configuration, the loop's settings (all but those that only matter after the start), the
feature map, the velocity limits, the target's hint, the start seed, the disturbance
scenario, the package version **and the package's source code**, so a changed scene or a
changed program never reads a stale entry.

Entries hold plain data only, so a results folder received from someone else runs none of
their code: one ``KEY.npz`` per key (numeric arrays, no object arrays, read with
``allow_pickle=False``) whose ``doc`` member is a JSON document of the entry's structure
(numbers, strings, lists, tables; the arrays by name; the names of ``shapeservo`` classes
whose attributes it holds). Reading an entry builds nothing but such classes, without
calling them: objects are filled in place of a *template* (the fresh perceiver an episode
builds from its configuration), so what the document cannot hold (a user's segmenter, a
compiled kernel) stays the template's. An entry that does not match its key (a file copied
or renamed by hand, a damaged or foreign file) is ignored with a warning and explored
again. Entries are written atomically under an exclusive lock per key, so that parallel
workers on one machine explore a key once.
"""

from __future__ import annotations

import collections
import contextlib
import enum
import fcntl
import functools
import hashlib
import importlib
import io
import json
import os
import warnings
from collections.abc import Iterator, Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from shapeservo.errors import ShapeServoError
from shapeservo.io import atomic_write_bytes

__all__ = ["ExploreCache", "decode_state", "encode_state", "exploration_key", "source_digest"]

#: Loop settings that only matter after the exploration (not part of the key).
_AFTER_START = frozenset({"duration", "converge_px", "hold_s", "frame_every", "watchdog_s"})

#: Version of the entries' layout (an entry of another layout is ignored).
FORMAT = 1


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


class BadEntry(ShapeServoError):
    """A cache entry that cannot be read back (damaged, foreign, or not for this template)."""


_OWN = "shapeservo."


def _class_name(cls: type) -> str:
    return f"{cls.__module__}:{cls.__qualname__}"


def _own_class(name: Any) -> type:
    """The ``shapeservo`` class named ``module:qualname`` (nothing else is ever resolved)."""
    if not isinstance(name, str) or ":" not in name:
        raise BadEntry(f"not a class name: {name!r}")
    module, qual = name.split(":", 1)
    if not module.startswith(_OWN) or "<" in qual:
        raise BadEntry(f"a class outside shapeservo: {name!r}")
    try:
        obj: Any = importlib.import_module(module)
        for part in qual.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError):
        raise BadEntry(f"no class {name!r}") from None
    if not isinstance(obj, type):
        raise BadEntry(f"{name!r} is not a class")
    return obj


def encode_state(obj: Any) -> tuple[Any, dict[str, np.ndarray]]:
    """``(doc, arrays)``: ``obj`` as a JSON-able document and numeric arrays.

    Numbers, strings, ``None``, lists, tuples, deques and tables are kept as such; numeric
    arrays and numpy scalars go to ``arrays``; numpy random generators as their state;
    enumerations and other objects of ``shapeservo`` classes as their class name and
    attributes. Anything else (functions, third-party objects, a user's callables) is
    recorded as ``{"fresh": type}``: :func:`decode_state` takes it from the template.
    """
    arrays: dict[str, np.ndarray] = {}

    def enc(x: Any) -> Any:
        if x is None or isinstance(x, bool | str):
            return x
        if isinstance(x, np.ndarray | np.generic):
            a = np.asarray(x)
            if a.dtype.kind not in "biufc":
                return {"fresh": f"ndarray[{a.dtype}]"}
            name = f"a{len(arrays)}"
            arrays[name] = a
            return {"array": name, "scalar": isinstance(x, np.generic)}
        if isinstance(x, int):
            return x if type(x) is int else {"fresh": type(x).__qualname__}
        if isinstance(x, float):
            if type(x) is not float:
                return {"fresh": type(x).__qualname__}
            return x if np.isfinite(x) else {"float": repr(x)}
        if isinstance(x, list):
            return [enc(v) for v in x]
        if isinstance(x, tuple) and type(x) is tuple:
            return {"tuple": [enc(v) for v in x]}
        if isinstance(x, collections.deque):
            return {"deque": [enc(v) for v in x], "maxlen": x.maxlen}
        if isinstance(x, dict) and type(x) is dict:
            if all(isinstance(k, str) for k in x):
                return {"dict": {k: enc(v) for k, v in x.items()}}
            return {"items": [[enc(k), enc(v)] for k, v in x.items()]}
        if isinstance(x, np.random.Generator):
            return {"rng": _class_name(type(x.bit_generator)), "state": enc(x.bit_generator.state)}
        cls = type(x)
        if cls.__module__.startswith(_OWN):
            if isinstance(x, enum.Enum):
                return {"enum": _class_name(cls), "name": x.name}
            attrs = getattr(x, "__dict__", None)
            if attrs is not None and not hasattr(cls, "__slots__"):
                return {"object": _class_name(cls), "attrs": {k: enc(v) for k, v in attrs.items()}}
        return {"fresh": cls.__qualname__}

    return enc(obj), arrays


def decode_state(doc: Any, arrays: Mapping[str, np.ndarray], template: Any = None) -> Any:
    """The object :func:`encode_state` encoded, filled into ``template`` where it can.

    An object of the template's class starts as a shallow copy of it (attributes the
    document does not hold, e.g. a user's segmenter, stay the template's; the template
    itself is not changed); ``{"fresh": ...}`` parts are taken from the template. Raises
    :class:`BadEntry` when the document is malformed, names a class outside
    ``shapeservo``, or needs a part the template lacks.
    """

    def sub(t: Any, k: Any) -> Any:
        if isinstance(t, Mapping):
            return t.get(k)
        return getattr(t, k, None) if isinstance(k, str) else None

    def dec(node: Any, t: Any) -> Any:
        if node is None or isinstance(node, bool | int | float | str):
            return node
        if isinstance(node, list):
            tl = t if isinstance(t, list | tuple) else []
            return [dec(v, tl[i] if i < len(tl) else None) for i, v in enumerate(node)]
        if not isinstance(node, dict) or len(node) == 0:
            raise BadEntry(f"malformed node {str(node)[:60]!r}")
        tag = next(iter(node))
        if tag == "fresh":
            if t is None:
                raise BadEntry(f"needs a {node['fresh']} the template does not have")
            return t
        if tag == "float":
            v = float(node["float"])
            if np.isfinite(v):
                raise BadEntry(f"malformed float {node['float']!r}")
            return v
        if tag == "array":
            name = node["array"]
            if name not in arrays:
                raise BadEntry(f"missing array {name!r}")
            a = np.array(arrays[name])
            return a[()] if node.get("scalar") else a
        if tag == "tuple":
            tt = t if isinstance(t, tuple) else ()
            items = node["tuple"]
            if not isinstance(items, list):
                raise BadEntry("malformed tuple")
            return tuple(dec(v, tt[i] if i < len(tt) else None) for i, v in enumerate(items))
        if tag == "deque":
            td = list(t) if isinstance(t, collections.deque) else []
            items = node["deque"]
            if not isinstance(items, list):
                raise BadEntry("malformed deque")
            vals = [dec(v, td[i] if i < len(td) else None) for i, v in enumerate(items)]
            return collections.deque(vals, maxlen=node.get("maxlen"))
        if tag == "dict":
            d = node["dict"]
            if not isinstance(d, dict):
                raise BadEntry("malformed table")
            return {k: dec(v, sub(t, k)) for k, v in d.items()}
        if tag == "items":
            return {dec(k, None): dec(v, None) for k, v in node["items"]}
        if tag == "rng":
            bits_cls = _own_or_numpy_bitgen(node["rng"])
            state = dec(node["state"], None)
            gen = np.random.Generator(bits_cls())
            try:
                gen.bit_generator.state = state
            except (TypeError, ValueError, KeyError) as exc:
                raise BadEntry(f"bad random generator state: {exc}") from None
            return gen
        if tag == "enum":
            cls = _own_class(node["enum"])
            if not issubclass(cls, enum.Enum) or node.get("name") not in cls.__members__:
                raise BadEntry(f"no member {node.get('name')!r} of {node['enum']!r}")
            return cls[node["name"]]
        if tag == "object":
            cls = _own_class(node["object"])
            attrs = node.get("attrs")
            if not isinstance(attrs, dict) or issubclass(cls, enum.Enum):
                raise BadEntry(f"malformed object of {node['object']!r}")
            like = t if type(t) is cls else None
            new = {k: dec(v, sub(like, k)) for k, v in attrs.items()}
            obj = object.__new__(cls)  # no constructor runs; frozen dataclasses too
            obj.__dict__.update({} if like is None else vars(like))
            obj.__dict__.update(new)
            return obj
        raise BadEntry(f"unknown node {tag!r}")

    try:
        return dec(doc, template)
    except (KeyError, TypeError, ValueError, RecursionError) as exc:
        raise BadEntry(f"malformed entry: {type(exc).__name__}: {exc}") from None


def _own_or_numpy_bitgen(name: Any) -> type:
    """A numpy bit generator class by name (``numpy.random...:PCG64``); nothing else."""
    allowed = {
        _class_name(c): c
        for c in (
            np.random.PCG64,
            np.random.PCG64DXSM,
            np.random.MT19937,
            np.random.Philox,
            np.random.SFC64,
        )
    }
    if name not in allowed:
        raise BadEntry(f"not a numpy bit generator: {name!r}")
    return allowed[name]


def _entry_bytes(key: str, value: Any) -> bytes:
    doc, arrays = encode_state(value)
    head = {"format": FORMAT, "key": key, "value": doc}
    text = json.dumps(head, allow_nan=False, separators=(",", ":"))
    buf = io.BytesIO()
    np.savez(buf, doc=np.frombuffer(text.encode("utf-8"), dtype=np.uint8), **arrays)
    return buf.getvalue()


def _read_entry(key: str, data: bytes) -> tuple[Any, dict[str, np.ndarray]]:
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            arrays = {n: z[n] for n in z.files}
        head = json.loads(arrays.pop("doc").tobytes().decode("utf-8"))
    except Exception as exc:  # any damage: a zip error, a missing member, bad JSON
        raise BadEntry(f"not a readable entry ({type(exc).__name__})") from None
    if not isinstance(head, dict) or head.get("format") != FORMAT:
        raise BadEntry("an entry of another format")
    if head.get("key") != key:
        raise BadEntry("its key does not match its file name (copied or renamed?)")
    return head.get("value"), arrays


class ExploreCache:
    """Explorations on disk under ``folder`` (one ``KEY.npz`` per key), remembered in memory.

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
        self.ignored = 0

    def _path(self, key: str) -> Path:
        return self.folder / f"{key}.npz"

    def get(self, key: str, template: Any = None) -> Any | None:
        """The entry of ``key`` (a fresh copy every call, filled into ``template``, see
        :func:`decode_state`), or ``None`` when there is none or it cannot be used (a
        warning says why)."""
        data = self._mem.get(key)
        if data is None:
            try:
                data = self._path(key).read_bytes()
            except FileNotFoundError:
                self.misses += 1
                return None
        try:
            value = decode_state(*_read_entry(key, data), template)
        except BadEntry as exc:
            self._mem.pop(key, None)
            self.ignored += 1
            self.misses += 1
            warnings.warn(
                f"exploration cache {self._path(key).name[:16]}... in {self.folder}: ignored "
                f"({exc}); exploring again",
                RuntimeWarning,
                stacklevel=2,
            )
            return None
        self._mem[key] = data
        self.hits += 1
        return value

    def put(self, key: str, value: Any, template: Any = None) -> bool:
        """Store ``value`` under ``key`` (atomically; a later ``get`` returns a copy).

        Returns whether it was stored: a value that cannot be read back with ``template``
        (it holds parts only a template has, and ``template`` lacks them) is not.
        """
        data = _entry_bytes(key, value)
        try:
            decode_state(*_read_entry(key, data), template)
        except BadEntry:
            return False
        self._mem[key] = data
        self.folder.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(self._path(key), data)
        return True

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
