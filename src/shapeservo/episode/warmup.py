"""Compile (or load from numba's cache) every kernel an episode calls, before it starts.

:func:`warm_up` runs a tiny workload through the same code paths as an episode of a run
configuration (its controller and estimator, built by :mod:`shapeservo.episode.parts`, on a
linear plant; its image perception on a drawn frame), so that the compilation happens in a
visible phase of its own and not inside the first timed steps. Whether that compilation is
still to come is :func:`shapeservo._jit.uncached_modules`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from shapeservo.episode import parts
from shapeservo.experiments.config import RunConfig

__all__ = ["warm_up", "warm_up_controller", "warm_up_perception"]

_WARM: set[tuple[Any, ...]] = set()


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


def warm_up_perception(config: RunConfig, width: int = 640, height: int = 480) -> None:
    """Run the image perception of an episode of ``config`` (its ``[perception]`` settings
    and number of points) on a drawn ``width`` x ``height`` frame (px), an orange-red cable on
    grey, once per process, so that the perception kernels are compiled (or loaded), and the
    colour checks along the drawn cable (a first frame runs them only on a usable path).
    What it finds does not matter."""
    import cv2

    from shapeservo.perception.colour_path import colour_doubts

    key = ("perception", width, height, config.loop.n_points, repr(config.perception))
    if key in _WARM:
        return
    frame = np.full((height, width, 3), 110, dtype=np.uint8)
    t = np.linspace(0.0, 1.0, 60)
    x = width * (0.2 + 0.6 * t)
    y = height * (0.3 + 0.35 * t + 0.1 * np.sin(3.0 * t))
    pts = np.round(np.stack([x, y], axis=1)).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(frame, [pts], False, (242, 89, 25), max(3, height // 40), cv2.LINE_AA)
    perceive = parts.image_perceiver(config, (x[0], y[0]))
    for _ in range(2):
        perceive(frame, None)
    colour_doubts(frame, np.stack([x, y], axis=1), max(3, height // 40))
    _WARM.add(key)


def warm_up(config: RunConfig, image_perception: bool | None = None) -> None:
    """Compile (or load) every kernel an episode of ``config`` (a RunConfig) calls.

    Nothing for a world without a scene (``config.world is None``): its sizes are known
    only once it exists, so its first episode compiles what it calls.
    """
    w = config.world
    if w is None:  # a world of its own: its sizes are known once it exists
        return
    fmap = parts.features(config)
    q = len(w.u_min)
    p = min(fmap.dim, q)  # a run projects more features than joints on p = q (features.reduce)

    def make() -> Any:
        return parts.controller(config, p, w.u_min, w.u_max, w.dt)

    warm_up_controller(config.controller, make, p, q, w.dt)
    from shapeservo.robust import phi

    phi(1.0, 1.0)  # the Lyapunov monitor's scalar kernel, called after the episode
    if image_perception is None:
        # depth and two-view sensing track the centreline in colour images too
        image_perception = not config.loop.perfect_perception
    if image_perception:
        cams = {i: c for i, c in enumerate(w.cameras)} | {c.name: c for c in w.cameras}
        cam = cams.get(config.loop.camera, w.cameras[0])
        warm_up_perception(config, cam.width, cam.height)
