"""The Lyapunov check's verdict: one story from the run's data, in the figure and the text."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from shapeservo.report.lyapunov_story import lyapunov_story
from shapeservo.report.run_report import format_summary


def _check(V, bound, eta1=1.0, d1=0.5, holds=None):
    t = np.arange(len(V)) * 0.5
    V, bound = np.asarray(V, float), np.asarray(bound, float)
    ok = bool(np.all(V <= bound)) if holds is None else holds
    return SimpleNamespace(
        t=t, V=V, bound=bound, holds=ok, eta1=eta1, d1_max=d1, parts="sigma1", a=0.5
    )


def _summary(check):
    return {
        "lyapunov_bound_holds": check.holds,
        "lyapunov_parts": check.parts,
        "lyapunov_rate": check.a,
        "lyapunov_d1_max": check.d1_max,
    }


def test_a_bound_that_held_says_how_loose_it_was() -> None:
    check = _check([4.0, 2.0, 1.0, 0.5], [4.0, 3.0, 2.5, 2.0])
    story = lyapunov_story(_summary(check), check)
    assert story is not None and story.holds
    assert story.verdict == "the section-6 bound held at every step (V of sigma1, rate a = 0.5/s)"
    assert "4 x V at the end" in story.why and "violated" not in story.why.lower()


def test_a_violated_bound_says_where_and_why_with_numbers() -> None:
    check = _check([1.0, 3.0, 9.0, 2.0], [1.0, 2.0, 3.0, 3.0], eta1=1.0, d1=74.0)
    story = lyapunov_story(_summary(check), check)
    assert story is not None and not story.holds
    assert "NOT met on this run: V > bound from t = 0.50 s on 50 % of the steps" in story.verdict
    assert "up to 3 x the bound" in story.verdict
    assert "sup ||d1|| = 74 > the bound the check assumes, eta1 = 1" in story.why
    assert "loose" not in story.verdict + story.why  # no contradiction


def test_a_violation_the_disturbance_does_not_explain_says_so() -> None:
    check = _check([1.0, 3.0], [1.0, 2.0], eta1=1.0, d1=0.4)
    story = lyapunov_story(_summary(check), check)
    assert story is not None and "not the disturbance bound" in story.why
    assert "sup ||d1|| = 0.4 <= the bound the check assumes, eta1 = 1" in story.why


def test_the_story_reads_a_lyapunov_table_and_a_summary_alone() -> None:
    story = lyapunov_story({"lyapunov": {"holds": False, "d1_max": 5.0, "eta1": 2.0}})
    assert story is not None and story.verdict == "the section-6 bound NOT met on this run"
    assert "sup ||d1|| = 5 > the bound the check assumes, eta1 = 2" in story.why
    assert lyapunov_story({"lyapunov_bound_holds": None}) is None  # a baseline: no check


def test_summary_text_tells_the_same_story(tmp_path) -> None:
    check = _check([1.0, 3.0, 9.0, 2.0], [1.0, 2.0, 3.0, 3.0], d1=74.0)
    summary = {
        **_summary(check),
        "converged": True,
        "stopped_by": "converged",
        "initial_rms_px": 30.0,
        "final_rms_px": 1.0,
        "final_rms_mm": 1.0,
        "saturated_fraction": 0.2,
        "max_limit_violation": 0.0,
        "step_time_us_median": 50.0,
        "sim_time_s": 4.0,
        "wall_s": 2.0,
        "explore_s": 1.0,
    }
    text = format_summary(summary, check)
    story = lyapunov_story(summary, check)
    assert story is not None and story.verdict in text and story.why in text


def test_a_run_with_measured_noise_says_what_the_bound_allowed_for() -> None:
    check = _check([1.0, 2.0], [1.0, 3.0], eta1=24.0, d1=120.0)
    summary = {**_summary(check), "lyapunov_noise": 0.8}
    story = lyapunov_story(summary, check)
    assert story is not None and story.holds
    assert "white feature noise of 0.8 feature units RMS" in story.why


def test_a_run_with_frames_not_checked_says_how_much_was_checked() -> None:
    """Bridged frames are not checked (their bound is NaN): the verdict says what share of
    the steps was, and the looseness is read at the last checked step."""
    check = _check([4.0, 2.0, 1.5, 1.0], [4.0, 3.0, 2.5, np.nan], holds=True)
    summary = {**_summary(check), "lyapunov_checked": 0.75}
    story = lyapunov_story(summary, check)
    assert story is not None and story.holds
    assert "on the 75 % of the steps with measured features" in story.verdict
    assert "1.67 x V at the end" in story.why
