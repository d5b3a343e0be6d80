"""The benchmark's episode log: one JSON record per line, appended atomically, resumable.

Each finished episode is appended as one line with a single ``os.write`` on an ``O_APPEND``
descriptor, then ``fsync``: after a kill the file holds whole records plus, at worst, one
partial last line. :meth:`EpisodeStore.load` ignores such a line (and any line that is not a
JSON object with the episode key) and repairs the file atomically (temp file + rename) so that
later appends start on a fresh line. A key that appears twice keeps its last record (a failed
episode re-run with ``retry_failed`` supersedes its error record).
"""

from __future__ import annotations

import json
import math
import os
import warnings
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from shapeservo.errors import ConfigError
from shapeservo.io import atomic_write_bytes

__all__ = ["KEY_FIELDS", "EpisodeKey", "EpisodeStore", "episode_key", "json_safe"]

#: Fields that identify an episode.
KEY_FIELDS = ("controller", "target_id", "seed")

EpisodeKey = tuple[str, int, int]


def episode_key(record: Mapping[str, Any]) -> EpisodeKey:
    """``(controller, target_id, seed)`` of a record or a spec."""
    return (str(record["controller"]), int(record["target_id"]), int(record["seed"]))


def json_safe(obj: Any) -> Any:
    """Plain JSON types: numpy scalars -> Python, non-finite floats -> ``None``."""
    if isinstance(obj, Mapping):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, str | bytes):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


class EpisodeStore:
    """Append-only JSON-lines file of episode records.

    Parameters
    ----------
    path : path-like
        The ``episodes.jsonl`` file (created on the first append).
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.n_repaired = 0

    def load(self) -> dict[EpisodeKey, dict[str, Any]]:
        """Read every whole record; drop a partial or corrupt line and repair the file.

        Returns
        -------
        dict
            ``(controller, target_id, seed) -> record``, in file order (last record wins).
        """
        if not self.path.exists():
            return {}
        raw = self.path.read_bytes()
        good: list[bytes] = []
        bad = 0
        records: dict[EpisodeKey, dict[str, Any]] = {}
        for line in raw.split(b"\n"):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
                key = episode_key(rec)
            except (ValueError, KeyError, TypeError):
                bad += 1
                continue
            records.pop(key, None)
            records[key] = rec
            good.append(line)
        repaired = b"".join(g + b"\n" for g in good)
        if repaired != raw:
            atomic_write_bytes(self.path, repaired)
            self.n_repaired = bad
            if bad:
                warnings.warn(
                    f"{self.path}: dropped {bad} partial or corrupt line(s) (an interrupted "
                    "write); those episodes will run again",
                    RuntimeWarning,
                    stacklevel=2,
                )
        return records

    def append(self, record: Mapping[str, Any]) -> None:
        """Append one record as one line, atomically (single write + fsync)."""
        episode_key(record)  # must carry its key
        try:
            text = json.dumps(json_safe(dict(record)), allow_nan=False, separators=(",", ":"))
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"episode record is not JSON-serialisable: {exc}") from exc
        data = (text + "\n").encode("utf-8")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            view = memoryview(data)
            while view:  # one write in practice; loop only on a short write
                n = os.write(fd, view)
                view = view[n:]
            os.fsync(fd)
        finally:
            os.close(fd)

    def extend(self, records: Iterable[Mapping[str, Any]]) -> None:
        """Append several records (each atomically)."""
        for r in records:
            self.append(r)
