"""Results on disk: checked output paths, a folder lock, atomic writes, plain-text tables.

Shared by the CLI, the benchmarks and the reports. Output paths are checked *before* any work
(:func:`prepare_out_dir`, :func:`check_out_file`) so that a bad ``--out`` fails at once with
one clear line instead of a traceback after the whole run.
"""

from __future__ import annotations

import json
import os
import socket
import tempfile
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from shapeservo.errors import ConfigError, ShapeServoError

_UMASK = os.umask(0)  # read the process umask once (setting it back at once)
os.umask(_UMASK)


def _why(exc: OSError) -> str:
    return exc.strerror or str(exc)


def check_path_text(path: str | os.PathLike[str], what: str) -> None:
    """Refuse a path no file system can hold (a NUL byte) with a ConfigError naming it."""
    if "\x00" in str(path):
        raise ConfigError(f"{what} {str(path)[:60]!r} holds a NUL byte; name a real path")


def check_out_dir_name(path: str | os.PathLike[str], what: str = "--out") -> Path:
    """The checks of :func:`prepare_out_dir` that write nothing: ``path`` is not empty, holds
    no NUL byte, and is a folder if it exists. Raises :class:`~shapeservo.errors.ConfigError`."""
    if not str(path).strip():
        raise ConfigError(f"{what} is empty; name a results folder, e.g. {what} results/run")
    check_path_text(path, what)
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ConfigError(f"{what} {str(p)!r} exists and is not a folder")
    return p


def prepare_out_dir(path: str | os.PathLike[str], what: str = "--out") -> Path:
    """Make sure ``path`` is a folder this process can write into; create it if missing.

    Raises :class:`~shapeservo.errors.ConfigError` (naming ``what`` and the path) when the
    path is empty, exists and is not a folder, cannot be created, or is not writable (a
    read-only or immutable folder, ``/proc``, ...). Nothing else is written.
    """
    p = check_out_dir_name(path, what)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"{what} {str(p)!r}: cannot create the folder: {_why(exc)}") from None
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-test-", dir=p)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ConfigError(f"{what} {str(p)!r} is not writable: {_why(exc)}") from None
    return p


def check_out_file(path: str | os.PathLike[str], what: str = "--json") -> Path:
    """Make sure the file ``path`` can be written (its folder is made if missing).

    Raises :class:`~shapeservo.errors.ConfigError` when the path is empty or a folder, or
    when its folder cannot be made or written into. The file itself is not touched.
    """
    if not str(path).strip():
        raise ConfigError(f"{what} is empty; name a file, e.g. {what} out.json")
    check_path_text(path, what)
    p = Path(path)
    if p.is_dir() or str(path).endswith(os.sep):
        raise ConfigError(f"{what} {str(p)!r} is a folder; name a file in it")
    prepare_out_dir(p.parent, what=f"{what} {str(p)!r}: the folder")
    return p


#: Name of the lock file of a results folder (see :func:`folder_lock`).
LOCK_NAME = ".shapeservo.lock"


@contextmanager
def folder_lock(folder: str | os.PathLike[str], purpose: str = "shapeservo") -> Iterator[Path]:
    """Hold an exclusive lock on a results folder for the duration of the ``with`` block.

    A second holder (another process, on this host or, on a file system with working
    ``flock``, another one) is refused at once with a
    :class:`~shapeservo.errors.ShapeServoError` naming the current holder (pid, host, start
    time, purpose). The lock is the kernel's (``fcntl.flock`` on ``FOLDER/.shapeservo.lock``):
    it goes away with its process, however that process ends, so there are no stale locks.
    Without ``fcntl`` (not POSIX) the folder is not locked.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield Path(folder) / LOCK_NAME
        return
    path = Path(folder) / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 4096, 0).decode("utf-8", "replace").strip() or "unknown"
            raise ShapeServoError(
                f"{folder} is in use by {holder}; wait for it to finish or use another --out"
            ) from None
        stamp = time.strftime("%Y-%m-%d %H:%M:%S %Z")
        info = f"{purpose}, pid {os.getpid()} on host {socket.gethostname()} since {stamp}"
        os.ftruncate(fd, 0)
        os.pwrite(fd, info.encode("utf-8"), 0)
        try:
            yield path
        finally:
            os.ftruncate(fd, 0)
    finally:
        os.close(fd)  # releases the lock


def _default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"cannot write {type(obj).__name__} as JSON")


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temp file in the same folder, fsync, rename).

    A failure (a full disk, a file-size limit, a folder that went away) raises an
    :class:`OSError` that names ``path``, never the temporary file, which is removed.
    """
    path = Path(path)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        # mkstemp makes the file 0600; give it the mode a plain open() would (umask applies)
        os.fchmod(fd, 0o666 & ~_UMASK)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError) and not isinstance(exc, BrokenPipeError):
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
        raise
    return path


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def figure_bytes(fig: Any, fmt: str = "png", dpi: int = 120, **savefig_kw: Any) -> bytes:
    """A matplotlib figure encoded in memory (``fmt``: png, pdf, svg, ...)."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=dpi, **savefig_kw)
    return buf.getvalue()


def to_json(obj: Any) -> str:
    """Serialise ``obj`` to JSON, converting numpy scalars and arrays."""
    return json.dumps(obj, indent=2, default=_default, allow_nan=True)


def write_json(path: str | os.PathLike[str], obj: Any) -> Path:
    """Write ``obj`` as JSON to ``path`` atomically."""
    return atomic_write_text(path, to_json(obj) + "\n")


def format_table(rows: Sequence[Mapping[str, Any]], floatfmt: str = ".4g") -> str:
    """Format a list of dicts (same keys) as a GitHub-markdown table."""
    if not rows:
        return "(no rows)"
    keys = list(rows[0].keys())

    def cell(v: Any) -> str:
        if isinstance(v, float | np.floating):
            return format(float(v), floatfmt)
        return str(v)

    body = [[cell(r.get(k, "")) for k in keys] for r in rows]
    widths = [max(len(k), *(len(b[i]) for b in body)) for i, k in enumerate(keys)]
    line = "| " + " | ".join(k.ljust(w) for k, w in zip(keys, widths, strict=True)) + " |"
    sep = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    out = [line, sep]
    out += [
        "| " + " | ".join(c.ljust(w) for c, w in zip(b, widths, strict=True)) + " |" for b in body
    ]
    return "\n".join(out)
