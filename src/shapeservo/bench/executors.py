"""Executors of the benchmark: a local process pool or a Ray cluster, both streaming.

Both take the episode specs and a picklable top-level worker ``spec -> result`` and yield
``(spec, result)`` as episodes finish, in completion order. The worker is expected never to
raise (it records its own exceptions); what can still go wrong here is the worker process
dying (a segfault, the OOM killer): such an episode is reported through ``on_crash`` as an
error result, never dropped.

Local workers end with their parent, however it ends (even ``SIGKILL``): on Linux the kernel
kills them when the parent dies (``PR_SET_PDEATHSIG``), and everywhere each worker watches
its parent's pid and exits when it changes. Ray is optional (``pip install
"shapeservo[ray]"``); :func:`check_ray` says so, and checks that a cluster address answers
within a timeout, before any work.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from shapeservo.errors import ConfigError

__all__ = ["EXECUTORS", "run_local", "run_ray"]

EXECUTORS = ("local", "ray")

Spec = Mapping[str, Any]
Worker = Callable[[Spec], dict[str, Any]]
OnCrash = Callable[[Spec, str], dict[str, Any]]

#: A spec in flight when the pool broke this many times is recorded as an error.
MAX_ATTEMPTS = 2


#: Seconds to wait for a Ray cluster address to accept a TCP connection.
RAY_CONNECT_TIMEOUT_S = 10.0
#: Seconds to wait for ``ray.init(address=...)`` to connect to a cluster.
RAY_INIT_TIMEOUT_S = 30.0
RAY_MISSING = (
    '--executor ray needs Ray, which is not installed: pip install "shapeservo[ray]" '
    '(or pip install "ray[default]"); or use --executor local'
)


def _die_with_parent(parent: int, poll_s: float = 0.5) -> None:
    """Initializer of a pool worker: end this process when ``parent`` is gone; its warnings
    are shown as the CLI shows them (shapeservo's as one line, no third-party ones)."""
    from shapeservo.errors import show_own_warnings

    show_own_warnings()
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG = 1
        except (OSError, AttributeError):  # pragma: no cover - no prctl
            pass
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(poll_s)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def _ray_host_port(address: str) -> tuple[str, int] | None:
    """``host:port`` or ``ray://host:port`` -> (host, port); ``auto``/``local`` -> None."""
    a = address.strip()
    if a in ("auto", "local"):
        return None
    scheme, sep, rest = a.partition("://")
    if sep and scheme != "ray":
        raise ConfigError(
            f"Ray address {address!r}: expected host:port or ray://host:port, or auto"
        )
    hostport = rest if sep else a
    host, colon, port = hostport.rpartition(":")
    if not colon or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError(
            f"Ray address {address!r}: expected host:port (e.g. 10.0.0.5:6379) or "
            "ray://host:port, or auto"
        )
    return host.strip("[]"), int(port)


def check_ray(
    address: str | None = None, timeout_s: float = RAY_CONNECT_TIMEOUT_S, connect: bool = False
) -> None:
    """Raise :class:`~shapeservo.errors.ConfigError` unless Ray can be used: it is installed
    and the cluster at ``address`` (else ``RAY_ADDRESS``) accepts a TCP connection within
    ``timeout_s``. Without an address nothing is probed (a local instance will start).

    With ``connect``, also connect this process to the cluster (``ray.init``, given up after
    :data:`RAY_INIT_TIMEOUT_S`); :func:`run_ray` then uses that connection."""
    try:
        import ray
    except ImportError:
        raise ConfigError(RAY_MISSING) from None
    addr = address or os.environ.get("RAY_ADDRESS") or None
    if not addr:
        return
    hp = _ray_host_port(addr)
    if hp is None:
        return
    try:
        with socket.create_connection(hp, timeout=timeout_s):
            pass
    except OSError as exc:
        why = "timed out" if isinstance(exc, TimeoutError) else (exc.strerror or str(exc))
        raise ConfigError(
            f"cannot reach the Ray cluster at {addr!r} within {timeout_s:g} s: {why}; check "
            "--address (or RAY_ADDRESS) and that the head node is up"
        ) from None
    if connect:
        if not ray.is_initialized():
            _ray_connect(ray, addr)


def _ray_connect(ray: Any, address: str, timeout_s: float = RAY_INIT_TIMEOUT_S) -> None:
    """``ray.init(address=address)``, given up with a ConfigError after ``timeout_s``.

    ``ray.init`` retries for minutes when something that is not a Ray head answers at the
    address; it runs in a daemon thread so that the command can stop with a clear message.
    """
    out: dict[str, BaseException] = {}

    def target() -> None:
        try:
            ray.init(address=address, log_to_driver=False)
        except BaseException as exc:
            out["error"] = exc

    th = threading.Thread(target=target, name="ray-connect", daemon=True)
    th.start()
    th.join(timeout_s)
    if th.is_alive():
        raise ConfigError(
            f"could not connect to the Ray cluster at {address!r} within {timeout_s:g} s "
            "(something answers there, but not a Ray head node?); check --address (or "
            "RAY_ADDRESS)"
        )
    if "error" in out:
        exc = out["error"]
        raise ConfigError(f"could not connect to the Ray cluster at {address!r}: {exc}") from exc


def _n_workers(workers: int | None) -> int:
    n = (os.cpu_count() or 1) if workers is None else int(workers)
    if n < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}")
    return n


def run_local(
    specs: Sequence[Spec],
    worker: Worker,
    on_crash: OnCrash,
    workers: int | None = None,
    start_method: str = "spawn",
) -> Iterator[tuple[Spec, dict[str, Any]]]:
    """Run ``worker`` on every spec in a local process pool; yield results as they finish.

    Parameters
    ----------
    specs : sequence of mapping
        Episode specs (picklable).
    worker : callable
        Top-level function ``spec -> result``.
    on_crash : callable
        ``(spec, message) -> result`` for an episode whose worker process died.
    workers : int, optional
        Pool size (default ``os.cpu_count()``).
    start_method : str
        ``spawn`` (default, safe with MuJoCo's GL and numba) or ``forkserver``.
    """
    n = _n_workers(workers)
    if start_method not in ("spawn", "forkserver"):
        raise ConfigError(f"start_method must be 'spawn' or 'forkserver', got {start_method!r}")
    todo = list(specs)
    if not todo:
        return
    attempts = [0] * len(todo)
    pending = list(range(len(todo)))
    ctx = multiprocessing.get_context(start_method)
    while pending:
        pool = ProcessPoolExecutor(
            max_workers=min(n, len(pending)),
            mp_context=ctx,
            initializer=_die_with_parent,
            initargs=(os.getpid(),),
        )
        futs: dict[Future[dict[str, Any]], int] = {}
        broken = False
        try:
            for i in pending:
                futs[pool.submit(worker, todo[i])] = i
            left = set(futs)
            while left:
                done, left = wait(left, return_when=FIRST_COMPLETED)
                for f in done:
                    i = futs[f]
                    try:
                        res = f.result()
                    except BrokenProcessPool:
                        broken = True
                        continue
                    except Exception as exc:  # e.g. an unpicklable result
                        res = on_crash(todo[i], f"{type(exc).__name__}: {exc}")
                    pending.remove(i)
                    yield todo[i], res
                if broken:
                    break
        finally:
            pool.shutdown(wait=not broken, cancel_futures=True)
        if broken:
            for i in list(pending):
                attempts[i] += 1
                if attempts[i] >= MAX_ATTEMPTS:
                    pending.remove(i)
                    yield todo[i], on_crash(todo[i], "worker process died (BrokenProcessPool)")


def run_ray(
    specs: Sequence[Spec],
    worker: Worker,
    on_crash: OnCrash,
    workers: int | None = None,
    address: str | None = None,
) -> Iterator[tuple[Spec, dict[str, Any]]]:
    """Run ``worker`` on every spec as Ray tasks; yield results as they finish.

    Connects to the cluster at ``address`` (or ``RAY_ADDRESS``); without either, starts a
    local Ray instance with ``workers`` CPUs (default ``os.cpu_count()``) and shuts it down
    afterwards. A Ray instance already initialised in this process is used as it is.
    """
    check_ray(address)
    import ray

    todo = list(specs)
    started = False
    if not ray.is_initialized():
        addr = address or os.environ.get("RAY_ADDRESS") or None
        if addr:
            _ray_connect(ray, addr)
        else:
            ray.init(num_cpus=_n_workers(workers), include_dashboard=False)
        started = True
    try:
        if not todo:
            return
        remote = ray.remote(num_cpus=1)(worker)
        refs = {remote.remote(s): s for s in todo}
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                spec = refs.pop(ref)
                try:
                    res = ray.get(ref)
                except Exception as exc:  # worker died, task failed in Ray itself
                    msg = str(exc).strip().splitlines()
                    res = on_crash(spec, f"{type(exc).__name__}: {msg[-1] if msg else ''}")
                yield spec, res
    finally:
        if started:
            ray.shutdown()
