"""Shared fixtures: one default world per test module (building + settling costs ~0.2 s)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from shapeservo.sim import CableWorld


@pytest.fixture(scope="module")
def world() -> Iterator[CableWorld]:
    w = CableWorld()
    yield w
    w.close()


@pytest.fixture
def fresh(world: CableWorld) -> CableWorld:
    """The module's world, reset to the settled home state."""
    world.reset()
    return world
