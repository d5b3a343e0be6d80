"""The interface between the controller and a robot arm with a camera.

The closed loop only needs what a real UR arm and a real camera can also give: the joint
positions, a way to execute a joint velocity for one control period, the velocity limits and
a colour image. :class:`World` is that contract. The simulated :class:`~shapeservo.sim.CableWorld`
implements it and adds ground truth (:class:`GroundTruthWorld`), which only tests, the
"perfect perception" mode and target generation may use. See ``docs/world.md`` for how to
implement :class:`World` on a real UR arm with a camera.

The controller never receives camera intrinsics or extrinsics: nothing in :class:`World`
exposes them.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shapeservo.errors import ConfigError


@runtime_checkable
class World(Protocol):
    """An arm executing joint velocities, watched by one or more cameras.

    Units: radians, seconds, radians per second. Joint order is base to wrist.
    """

    @property
    def q(self) -> NDArray[np.float64]:
        """Current joint positions (rad), shape (n_joints,); a copy."""
        ...

    @property
    def time(self) -> float:
        """Time (s) since the end of the last :meth:`reset`."""
        ...

    def reset(self, seed: int | None = None) -> None:
        """Bring the arm to its home configuration and wait until the cable is at rest."""
        ...

    def step(self, u: ArrayLike, dt: float | None = None) -> None:
        """Execute joint velocity ``u`` (rad/s) for ``dt`` seconds (default: control period).

        Velocities outside :meth:`velocity_limits` are clipped to them (a safety net; the
        controller is expected to respect them) and counted.
        """
        ...

    def velocity_limits(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Per-joint ``(u_min, u_max)`` (rad/s), ``u_min < 0 < u_max``."""
        ...

    def render(self, camera: int | str = 0) -> NDArray[np.uint8]:
        """Latest colour image of ``camera``, shape (H, W, 3), RGB, uint8."""
        ...

    def close(self) -> None:
        """Release the hardware or the renderer; the world cannot be used afterwards."""
        ...


@runtime_checkable
class GroundTruthWorld(World, Protocol):
    """A :class:`World` that also knows the true cable centreline (simulation only)."""

    def centreline_3d(self) -> NDArray[np.float64]:
        """Cable centreline (N x 3, m, world frame), gripper end first."""
        ...

    def centreline_px(self, camera: int | str = 0) -> NDArray[np.float64]:
        """Cable centreline projected to ``camera`` (N x 2, ``(column, row)`` px, subpixel)."""
        ...


@runtime_checkable
class SettlingWorld(World, Protocol):
    """A :class:`World` that can be sent to joint positions and left to settle.

    This is all target generation (:func:`shapeservo.sim.targets.make_targets`) needs
    besides ground truth: any number of joints, any engine.
    """

    def position_limits(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Per-joint ``(q_min, q_max)`` (rad)."""
        ...

    def set_joint_positions(self, q: ArrayLike, settle: float | None = None) -> None:
        """Bring the arm to ``q`` (rad) without tearing the cable, then rest ``settle`` s."""
        ...

    def wait_until_still(
        self, tol: float = 2e-4, chunk: float = 0.25, max_seconds: float = 10.0
    ) -> float:
        """Hold still until no centreline point moves more than ``tol`` m in ``chunk`` s;
        return the simulated seconds waited."""
        ...


def ground_truth_of(world: Any) -> Any | None:
    """The ground truth ``world`` declares (``world.ground_truth()``), or ``None``.

    The source has ``centreline_px(camera)`` and ``centreline_3d()``
    (:class:`~shapeservo.loop.runner.GroundTruth`). A world without a ``ground_truth``
    method has none, whatever else it offers: a ``centreline_px`` method alone may be a
    measurement, and scoring a world against its own measurement would prove nothing.
    """
    declare = getattr(world, "ground_truth", None)
    if declare is None:
        return None
    truth = declare()
    if truth is not None and not all(
        callable(getattr(truth, m, None)) for m in ("centreline_px", "centreline_3d")
    ):
        raise ConfigError(
            f"{type(world).__name__}.ground_truth() returned {type(truth).__name__}, which "
            "lacks centreline_px(camera) / centreline_3d()"
        )
    return truth
