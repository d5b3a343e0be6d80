"""A fake arm and camera for fast closed-loop tests and examples: no simulator, no renderer.

:class:`FakeWorld` implements :class:`~shapeservo.robot.interface.World` with ground truth
(``centreline_px``, ``centreline_3d``); the "cable" is an analytic curve of the joint
positions, so an episode runs in milliseconds and its Jacobian is known in closed form.
"""

from __future__ import annotations

import numpy as np

__all__ = ["FakeWorld"]


class FakeWorld:
    """Implements the World interface with ground truth; the 'cable' is an analytic curve.

    centreline(q) = base(t) + sum_j modes_j(t) * g(q_j) (px), with a mild nonlinearity g;
    six joints (rad), asymmetric velocity limits (rad/s), control period 1/30 s. A command
    outside the limits raises AssertionError: the loop must never send one.
    """

    def __init__(self, n: int = 40, seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        t = np.linspace(0, 1, n)[:, None]
        self.base = np.hstack([100 + 400 * t, 240 + 60 * np.sin(np.pi * t)])
        # smooth modes vanishing at the clamped far end (t = 1)
        self.modes = [
            (1 - t) * np.hstack([rng.normal(0, 60), rng.normal(0, 60)]) * np.cos(k * t)
            + (1 - t) * t * np.hstack([rng.normal(0, 80), rng.normal(0, 80)])
            for k in range(6)
        ]
        self.u_min = -np.array([0.2, 0.25, 0.2, 0.3, 0.3, 0.3])
        self.u_max = np.array([0.25, 0.2, 0.3, 0.3, 0.35, 0.3])
        self.qpos = np.zeros(6)
        self._t = 0.0
        self.applied: list[np.ndarray] = []

    @property
    def q(self) -> np.ndarray:
        return self.qpos.copy()

    @property
    def time(self) -> float:
        return self._t

    def reset(self, seed: int | None = None) -> None:
        self.qpos = np.zeros(6)
        self._t = 0.0

    def shape(self, q: np.ndarray) -> np.ndarray:
        g = q + 0.2 * np.sin(2 * q)
        return self.base + sum(m * gj for m, gj in zip(self.modes, g, strict=True))

    def step(self, u: np.ndarray, dt: float | None = None) -> None:
        u = np.asarray(u, dtype=float)
        if not (np.all(u >= self.u_min) and np.all(u <= self.u_max)):
            raise AssertionError(f"command outside the velocity limits: {u}")
        self.applied.append(u.copy())
        self.qpos = self.qpos + u * (dt or 1 / 30)
        self._t += dt or 1 / 30

    def velocity_limits(self) -> tuple[np.ndarray, np.ndarray]:
        return self.u_min.copy(), self.u_max.copy()

    def render(self, camera: int | str = 0) -> np.ndarray:
        return np.zeros((48, 64, 3), np.uint8)

    def centreline_px(self, camera: int | str = 0) -> np.ndarray:
        return self.shape(self.qpos)

    def centreline_3d(self) -> np.ndarray:
        c = self.shape(self.qpos) / 1000.0
        return np.hstack([c, np.zeros((c.shape[0], 1))])

    def close(self) -> None:
        pass
