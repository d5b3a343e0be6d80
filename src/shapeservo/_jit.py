"""The compiled (numba) kernels of the hot path: are they cached, and compile them up front.

Every kernel is ``@njit(cache=True)``: numba compiles it on the first call with new argument
types and keeps the machine code on disk (``__pycache__`` beside the source, or numba's user
cache when that is not writable), so it is compiled once per installation and source
version. :func:`uncached_modules` says, before any work, whether that first compilation is
still to come; :func:`warm_up` runs a tiny workload through the same code paths as an
episode (controller + estimator on a linear plant, perception on a drawn frame) so that the
compilation happens in a visible phase of its own and not inside the first timed steps.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["HOT_MODULES", "kernels", "uncached_modules", "warm_up", "warm_up_controller"]

#: Modules whose numba kernels an episode calls (perception only with image perception).
HOT_MODULES = (
    "shapeservo._kernels",
    "shapeservo.robust",
    "shapeservo.control.smc",
    "shapeservo.estimation.paper",
    "shapeservo.perception._core",
)

_WARM: set[tuple[Any, ...]] = set()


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


def warm_up_controller(name: str, make: Any, p: int, q: int, dt: float) -> None:
    """Step a throw-away controller ``make()`` (named ``name``) 30 times on a linear plant
    (p features, q joints), once per process, controller name and estimator, so that its
    kernels are compiled (or loaded from the cache) before the first timed step. Touches no
    state a later episode uses."""
    from shapeservo.plants import LinearPlant

    ctl = make()
    key = ("controller", name, type(ctl.estimator).__name__, p, q)
    if key in _WARM:
        return
    J = np.eye(p, q) * 50.0
    plant = LinearPlant(J, np.linspace(-5.0, 5.0, p), dt)
    s = plant.reset()
    ctl.reset(s, np.zeros(p), J)
    for _ in range(30):
        s = plant.step(ctl.step(s).u)
    _WARM.add(key)


def warm_up_perception(
    width: int = 640, height: int = 480, n_points: int = 32, perception: Any = None
) -> None:
    """Run the image perception of the loop (with the ``[perception]`` settings
    ``perception``) on a drawn frame, an orange-red cable on grey, once per process, so that
    the perception kernels are compiled (or loaded). What it finds does not matter."""
    import cv2

    from shapeservo.perception.perceivers import ImagePerception

    key = ("perception", width, height, n_points, repr(perception))
    if key in _WARM:
        return
    frame = np.full((height, width, 3), 110, dtype=np.uint8)
    t = np.linspace(0.0, 1.0, 60)
    x = width * (0.2 + 0.6 * t)
    y = height * (0.3 + 0.35 * t + 0.1 * np.sin(3.0 * t))
    pts = np.round(np.stack([x, y], axis=1)).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(frame, [pts], False, (242, 89, 25), max(3, height // 40), cv2.LINE_AA)
    perceive = ImagePerception(n_points, start_hint=np.array([x[0], y[0]]), perception=perception)
    for _ in range(2):
        perceive(frame, None)
    _WARM.add(key)


def warm_up(config: Any, image_perception: bool | None = None) -> None:
    """Compile (or load) every kernel an episode of ``config`` (a RunConfig) calls.

    Nothing for a world without a scene (``config.world is None``): its sizes are known
    only once it exists, so its first episode compiles what it calls.
    """
    from shapeservo.control import make_controller
    from shapeservo.features import make_features

    w = config.world
    if w is None:  # a world of its own: its sizes are known once it exists
        return
    fmap = make_features(config.features, **dict(config.feature_params))
    q = len(w.u_min)
    p = min(fmap.dim, q)  # a run projects more features than joints on p = q (features.reduce)

    def make() -> Any:
        return make_controller(
            config.controller,
            n_features=p,
            n_joints=q,
            dt=w.dt,
            u_min=tuple(w.u_min),
            u_max=tuple(w.u_max),
            estimator=config.estimator_name,
            controller_params=config.resolved_controller_params,
            estimator_params=config.resolved_estimator_params,
        )

    warm_up_controller(config.controller, make, p, q, w.dt)
    from shapeservo.robust import phi

    phi(1.0, 1.0)  # the Lyapunov monitor's scalar kernel, called after the episode
    if image_perception is None:
        # depth and two-view sensing track the centreline in colour images too
        image_perception = not config.loop.perfect_perception
    if image_perception:
        cams = {i: c for i, c in enumerate(w.cameras)} | {c.name: c for c in w.cameras}
        cam = cams.get(config.loop.camera, w.cameras[0])
        warm_up_perception(
            cam.width, cam.height, config.loop.n_points, getattr(config, "perception", None)
        )
