"""Fuzzing the entry point: any mask gives a well-formed result, never a deep exception."""

from __future__ import annotations

import cv2
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from shapeservo.perception import WITH_POINTS, Status, extract_centreline


def _check(r, n: int) -> None:
    assert isinstance(r.status, Status)
    assert r.points.shape == (n, 2)
    assert 0.0 <= r.confidence <= 1.0
    if r.status in WITH_POINTS:
        assert np.all(np.isfinite(r.points))
        assert np.isfinite(r.length_px) and r.length_px >= 0
    else:
        assert np.isnan(r.points).all() and r.confidence == 0.0
    assert isinstance(r.message, str) and r.message


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    arrays(
        dtype=st.sampled_from([np.bool_, np.uint8]),
        shape=st.tuples(st.integers(3, 48), st.integers(3, 48)),
    ),
    st.integers(2, 40),
)
def test_random_small_masks(mask: np.ndarray, n: int) -> None:
    _check(extract_centreline(mask, n), n)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(
        st.tuples(
            st.sampled_from(["line", "circle", "ellipse", "rect"]),
            st.integers(0, 639),
            st.integers(0, 479),
            st.integers(0, 639),
            st.integers(0, 479),
            st.integers(1, 25),
        ),
        min_size=0,
        max_size=6,
    ),
    st.booleans(),
)
def test_random_strokes(strokes: list, with_hint: bool) -> None:
    m = np.zeros((480, 640), np.uint8)
    for kind, x0, y0, x1, y1, t in strokes:
        if kind == "line":
            cv2.line(m, (x0, y0), (x1, y1), 1, t)
        elif kind == "circle":
            cv2.circle(m, (x0, y0), abs(x1 - x0) // 4 + 1, 1, t)
        elif kind == "ellipse":
            cv2.ellipse(
                m, (x0, y0), (abs(x1 - x0) // 3 + 1, abs(y1 - y0) // 3 + 1), 0, 0, 300, 1, t
            )
        else:
            cv2.rectangle(m, (x0, y0), (x1, y1), 1, t)
    hint = np.array([10.0, 10.0]) if with_hint else None
    _check(extract_centreline(m, 16, start_hint=hint), 16)


@settings(max_examples=40, deadline=None)
@given(st.floats(0.0, 1.0), st.integers(0, 2**31 - 1))
def test_random_noise_fields(p: float, seed: int) -> None:
    m = np.random.default_rng(seed).random((120, 160)) < p
    _check(extract_centreline(m, 8), 8)
