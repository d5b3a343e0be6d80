"""A controller's step is its two stages, estimate then command (the loop times them apart)."""

from __future__ import annotations

import numpy as np
import pytest

from shapeservo.control import make_controller


def _pair(name: str):  # type: ignore[no-untyped-def]
    kw = {"n_features": 3, "n_joints": 3, "dt": 0.05, "u_min": (-0.5,) * 3, "u_max": (0.5,) * 3}
    ctls = [make_controller(name, **kw) for _ in range(2)]
    J0 = np.array([[1.0, 0.2, 0.0], [0.0, 1.0, 0.3], [0.1, 0.0, 1.0]])
    for c in ctls:
        c.reset(np.zeros(3), np.ones(3), J0)
    return ctls


@pytest.mark.parametrize("name", ["smc", "classic", "mpc"])
def test_estimate_then_command_is_step(name: str) -> None:
    a, b = _pair(name)
    rng = np.random.default_rng(0)
    s, u = np.zeros(3), np.zeros(3)
    for _ in range(30):
        s = s + 0.05 * rng.normal(size=3)
        q = rng.uniform(-1, 1, 3)
        out_a = a.step(s, u_applied=u, q=q)
        assert b.estimate(s, u_applied=u) is None
        out_b = b.command(q)
        for x, y in zip(out_a, out_b, strict=True):
            np.testing.assert_array_equal(x, y)
        u = 0.9 * out_a.u  # as if a safety rule had slowed it down


def test_command_needs_a_successful_estimate() -> None:
    ctl, _ = _pair("smc")
    out = ctl.command()
    assert out.fault and "estimate" in out.reason and not np.any(out.u)
    bad = ctl.estimate(np.array([np.nan, 0.0, 0.0]))
    assert bad is not None and bad.fault and bad.reason == "non-finite features"
    assert ctl.command().fault  # the refused features leave nothing to command on
    assert ctl.estimate(np.zeros(3)) is None and not ctl.command().fault
