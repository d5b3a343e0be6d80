"""The compiled (numba) kernels of the hot path: are they cached, and compile them up front.

Every kernel is ``@njit(cache=True)``: numba compiles it on the first call with new argument
types and keeps the machine code on disk (``__pycache__`` beside the source, or numba's user
cache when that is not writable), so it is compiled once per installation and source
version. :func:`uncached_modules` says, before any work, whether that first compilation is
still to come; :func:`shapeservo.episode.warmup.warm_up` runs a tiny workload through the
same code paths as an episode (controller + estimator on a linear plant, perception on a
drawn frame) so that the compilation happens in a visible phase of its own and not inside
the first timed steps.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import Any

__all__ = ["HOT_MODULES", "kernels", "uncached_modules"]

#: Modules whose numba kernels an episode calls (perception only with image perception).
HOT_MODULES = (
    "shapeservo._kernels",
    "shapeservo.robust",
    "shapeservo.control.smc",
    "shapeservo.estimation.paper",
    "shapeservo.perception._core",
    "shapeservo.perception._colour_core",
)


def kernels(module: str) -> list[Any]:
    """The numba dispatchers defined in ``module`` (imported if needed)."""
    from numba.core.registry import CPUDispatcher

    mod = importlib.import_module(module)
    return [
        v for v in vars(mod).values() if isinstance(v, CPUDispatcher) and v.__module__ == module
    ]


def _has_cache(dispatcher: Any) -> bool:
    try:
        return bool(dispatcher._cache._cache_file._load_index())
    except Exception:  # numba internals moved: assume nothing is cached
        return False


def uncached_modules(modules: Sequence[str] = HOT_MODULES) -> list[str]:
    """Modules none of whose kernels has compiled code in numba's on-disk cache.

    A fresh installation or an edited source file (numba keys its cache on the file's
    modification time and size) lists the module: its kernels compile on their first call.
    """
    return [m for m in modules if not any(_has_cache(d) for d in kernels(m))]
