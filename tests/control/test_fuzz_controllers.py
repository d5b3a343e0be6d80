"""Fuzz the public step functions: no exception escapes, limits hold, no NaN in a command."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from shapeservo.control import CONTROLLERS, make_controller

U_MIN = (-0.2, -0.3, -0.1, -0.5, -0.4, -0.25)
U_MAX = (0.3, 0.2, 0.15, 0.4, 0.6, 0.35)
wild = st.floats(allow_nan=True, allow_infinity=True, width=64)
values = st.one_of(
    arrays(np.float64, 6, elements=wild),
    arrays(np.float64, st.integers(0, 9), elements=wild),
    arrays(np.float64, 6, elements=st.floats(-1e300, 1e300)),
    st.just(None),
    st.text(max_size=3),
)


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
@settings(max_examples=40, deadline=None)
@given(
    J0=arrays(np.float64, (6, 6), elements=st.floats(-1e6, 1e6)),
    seq=st.lists(st.tuples(values, values), min_size=1, max_size=25),
)
@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_step_is_total(name: str, J0: np.ndarray, seq: list) -> None:
    assume(np.any(J0))  # an all-zero J0 is refused by reset() (test_smc)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ctl = make_controller(name, n_features=6, n_joints=6, dt=1 / 30, u_min=U_MIN, u_max=U_MAX)
    ctl.reset(np.zeros(6), np.ones(6), J0)
    lo, hi = np.array(U_MIN), np.array(U_MAX)
    for s, u_applied in seq:
        out = ctl.step(s, u_applied=u_applied)  # type: ignore[arg-type]
        assert out.u.shape == (6,)
        assert np.all(np.isfinite(out.u))
        assert np.all(out.u >= lo) and np.all(out.u <= hi)
        assert np.all(np.isfinite(ctl.estimator.J))
