"""The converged-and-held rule shared by the run summary and the benchmark."""

from __future__ import annotations

import math

import pytest

from shapeservo.convergence import held, hold_start


def test_hold_start_is_the_final_stretch_under_the_threshold() -> None:
    assert hold_start([5.0, 1.0, 3.0, 1.0, 0.5], 2.0) == 3
    assert hold_start([1.0, 1.0], 2.0) == 0
    assert hold_start([1.0, 3.0], 2.0) is None
    assert hold_start([1.0, math.nan], 2.0) is None
    assert hold_start([], 2.0) is None


def test_a_last_step_under_after_an_excursion_is_not_converged() -> None:
    err = [40.0, 1.0, 1.0, 91.0, 1.5]  # dips under 2 px at the very end
    assert held(err, 2.0, 0.1, 1.0) == (False, None)
    assert held(err, 2.0, 0.1, 0.0) == (True, 4)  # hold_s = 0: the last step decides


@pytest.mark.parametrize(("n_under", "ok"), [(9, False), (10, True), (11, True)])
def test_the_hold_counts_control_periods(n_under: int, ok: bool) -> None:
    err = [9.0] + [1.0] * n_under
    assert held(err, 2.0, 0.1, 1.0)[0] is ok
