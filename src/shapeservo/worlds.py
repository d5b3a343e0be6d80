"""Where a run's world comes from: a factory named in the run configuration.

The ``[world]`` table of a run configuration names its factory and holds its settings::

    [world]
    factory = "mujoco"                  # the built-in MuJoCo cable (default)
    # factory = "elastica"              # the built-in PyElastica Cosserat rod
    # factory = "ur"                    # a real UR arm through ur-rtde (docs/lab.md)
    # factory = "ur-sim"                # the UR adapter on a simulated controller
    # factory = "mylab.sim:make_world"  # your own: "package.module:callable"
    u_max = [0.06, 0.06, 0.08, 0.12, 0.12, 0.15]

There are two kinds of factory:

- A **scene factory** (the built-ins, or any callable with the attribute
  ``takes_scene = True``) is called ``factory(scene, **params)``: the table's
  :class:`~shapeservo.sim.config.WorldConfig` keys (cameras, limits, cable, control period, ...)
  form ``scene``, the other keys are ``params``. The disturbance scenarios that change the
  scene (another cable, an occluder, a drifting clamp), the stereo side camera and the
  frame-memory check work on ``scene``, so they carry over to every scene factory.
- Any other callable is called ``factory(**table)`` with the table as written (without
  ``factory``). It must return a :class:`~shapeservo.robot.interface.World`; the run needs
  ground truth (:class:`~shapeservo.robot.interface.GroundTruthWorld`) to draw targets and
  score episodes, and :class:`~shapeservo.robot.interface.SettlingWorld` to draw targets.
  Scenarios that edit the scene are refused for it (the run cannot know how to edit it).

Ground truth is stated, never guessed: a world that knows the true cable says so with a
``ground_truth()`` method returning the source (itself for a simulator, a motion-capture
system for a real rig, ``None`` when what it reports is itself a measurement, e.g. tracked
points); :func:`ground_truth_of` reads it. It scores episodes and draws targets; it never
reaches the controller.

Every world made here is checked against :class:`~shapeservo.robot.interface.World` on
creation, so a factory returning the wrong thing fails with a message naming it.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from shapeservo.errors import ConfigError, ShapeServoError
from shapeservo.robot.interface import World, ground_truth_of

__all__ = ["WORLDS", "WorldFactory", "ground_truth_of", "load_factory"]

#: Built-in world factories by name, each a scene factory.
WORLDS: dict[str, str] = {
    "mujoco": "shapeservo.sim.world:make_world",
    "elastica": "shapeservo.sim.elastica_world:make_world",
    "ur": "shapeservo.ur.world:make_world",
    "ur-sim": "shapeservo.ur.sim:make_world",
}


@dataclass(frozen=True)
class WorldFactory:
    """A resolved world factory.

    Attributes
    ----------
    spec : str
        As named in the configuration: a key of :data:`WORLDS` or ``"module:callable"``.
    make : callable
        The factory itself.
    takes_scene : bool
        Whether it is called ``make(scene, **params)`` (a scene factory) rather than
        ``make(**params)``.
    """

    spec: str
    make: Callable[..., Any]
    takes_scene: bool

    def check(self, scene: Any) -> None:
        """Refuse ``scene`` before any world is built if the factory cannot honour it.

        A scene factory may say what it cannot do with an attribute ``check_scene``: a
        callable ``(scene) -> list of str`` (empty: fine).
        """
        check = getattr(self.make, "check_scene", None)
        problems = check(scene) if check is not None and scene is not None else []
        if problems:
            raise ConfigError(f"world {self.spec!r} does not support: " + "; ".join(problems))

    def refusal(self, scene: Any, params: Mapping[str, Any]) -> str | None:
        """Why the factory's signature refuses ``scene`` (scene factories) and ``params``,
        or ``None`` when it takes them (or has no signature to check: the call will tell)."""
        args = (scene,) if self.takes_scene else ()
        try:
            inspect.signature(self.make).bind(*args, **dict(params))
        except TypeError as exc:
            return str(exc)
        except ValueError:
            return None
        return None

    def __call__(self, scene: Any = None, params: Mapping[str, Any] | None = None) -> World:
        """A new world from ``scene`` (scene factories only) and ``params``."""
        kw = dict(params or {})
        why = self.refusal(scene, kw)
        if why is not None:
            raise ConfigError(f"world factory {self.spec!r} does not take its [world] table: {why}")
        try:
            world = self.make(*(scene,) if self.takes_scene else (), **kw)
        except ShapeServoError:
            raise
        except Exception as exc:  # a user's factory: one line naming it, not a traceback
            raise ConfigError(
                f"world factory {self.spec!r} failed: {type(exc).__name__}: {exc}"
            ) from exc
        if not isinstance(world, World):
            need = ("q", "time", "reset", "step", "velocity_limits", "render", "close")
            missing = [m for m in need if not hasattr(world, m)]
            raise ConfigError(
                f"world factory {self.spec!r} returned {type(world).__name__}, not a "
                f"shapeservo.robot.interface.World (missing {missing})"
            )
        return world


def load_factory(spec: str) -> WorldFactory:
    """Resolve ``spec`` (a name in :data:`WORLDS` or ``"package.module:callable"``).

    Raises
    ------
    ConfigError
        If the name is unknown, the module cannot be imported (with the reason, e.g. a
        missing optional extra) or the attribute is not callable.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise ConfigError(
            f"world factory must be a name in {sorted(WORLDS)} or 'package.module:callable', "
            f"got {spec!r}"
        )
    path = WORLDS.get(spec, spec)
    module_name, sep, attr = path.partition(":")
    if not sep or not module_name or not attr:
        raise ConfigError(
            f"unknown world {spec!r}; expected one of {sorted(WORLDS)} or 'package.module:callable'"
        )
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # a missing extra, or a bug in the user's module
        raise ConfigError(
            f"cannot import world factory {spec!r}: {type(exc).__name__}: {exc}"
        ) from None
    make = module
    for part in attr.split("."):
        make = getattr(make, part, None)
        if make is None:
            raise ConfigError(f"world factory {spec!r}: {module_name} has no {attr!r}")
    if not callable(make):
        raise ConfigError(f"world factory {spec!r} is not callable")
    return WorldFactory(spec, make, bool(getattr(make, "takes_scene", False)))
