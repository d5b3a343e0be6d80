"""Shared fixtures of the perception tests."""

from __future__ import annotations

import numpy as np
import pytest

from shapeservo.perception import extract_centreline, synth


@pytest.fixture(scope="session", autouse=True)
def _warm_jit() -> None:
    """Compile (or load from cache) the numba kernels once, before any timing-free test."""
    rng = np.random.default_rng(0)
    extract_centreline(synth.make_case(rng, "loop", 8.0).mask)
