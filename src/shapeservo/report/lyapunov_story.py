"""What a run's Lyapunov check says, in one verdict and one reason, for every place that
shows it (``gains_lyapunov.png``, ``summary.txt``, the console).

The numbers come from the run's data only: the summary's ``lyapunov_*`` keys (or a
``summary["lyapunov"]`` table with the same facts, whichever the loop writes) and, when
given, the :class:`~shapeservo.lyapunov.LyapunovCheck` itself (its ``V(t)``, bound, the
disturbance bound ``eta1`` the check assumed and the ``sup ||d1||`` the run met). So the
figure and the text tell the same story, and they stay right when the check changes: a fact
the check does not give is left out, never guessed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["LyapunovStory", "lyapunov_story"]


@dataclass(frozen=True)
class LyapunovStory:
    """The verdict of one run's Lyapunov check.

    Attributes
    ----------
    holds : bool
        ``V <= bound`` at every logged step.
    verdict : str
        One line: held or not, with where and by how much.
    why : str
        One line: why it did not hold (or, when it held, how loose the bound was); empty
        when the data say nothing more.
    """

    holds: bool
    verdict: str
    why: str

    def lines(self) -> list[str]:
        """``verdict`` and ``why`` (when there is one)."""
        return [self.verdict, *([self.why] if self.why else [])]


def _facts(summary: dict[str, Any]) -> dict[str, Any]:
    table = summary.get("lyapunov")
    facts: dict[str, Any] = dict(table) if isinstance(table, dict) else {}
    for key in ("holds", "parts", "rate", "d1_max", "noise", "checked"):
        flat = summary.get(f"lyapunov_{key}")
        if key not in facts and flat is not None:
            facts[key] = flat
    if "holds" not in facts and summary.get("lyapunov_bound_holds") is not None:
        facts["holds"] = summary["lyapunov_bound_holds"]
    return facts


def _finite(x: Any) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if np.isfinite(v) else None


def lyapunov_story(summary: dict[str, Any], check: Any = None) -> LyapunovStory | None:
    """The verdict of the run's check, or ``None`` when the run has none (no sliding
    variables: a baseline controller).

    Parameters
    ----------
    summary : dict
        The episode's summary (``lyapunov_bound_holds`` and the other ``lyapunov_*`` keys).
    check : LyapunovCheck, optional
        The check itself (``t``, ``V``, ``bound``, ``eta1``, ``d1_max``, ...): where and by
        how much the bound was exceeded come from its arrays.
    """
    facts = _facts(summary)
    holds = facts.get("holds")
    if holds is None and check is not None:
        holds = getattr(check, "holds", None)
    if holds is None:
        return None
    holds = bool(holds)
    parts = facts.get("parts", getattr(check, "parts", None))
    rate = _finite(facts.get("rate", getattr(check, "a", None)))
    d1 = _finite(facts.get("d1_max", getattr(check, "d1_max", None)))
    eta1 = _finite(facts.get("eta1", getattr(check, "eta1", None)))
    checked = _finite(facts.get("checked", getattr(check, "checked", None)))
    what = ", ".join(
        s
        for s in (
            f"V of {parts}" if parts else "",
            f"rate a = {rate:.3g}/s" if rate is not None else "",
            # frames not a full measurement (a bridged gap) are not checked (lyapunov.py)
            f"on the {math.floor(100 * checked)} % of the steps with measured features"
            if checked is not None and checked < 1.0
            else "",
        )
        if s
    )
    where = ""
    loose = ""
    if check is not None and len(getattr(check, "V", ())) > 0:
        t = np.asarray(check.t, dtype=float)
        V = np.asarray(check.V, dtype=float)
        bound = np.asarray(check.bound, dtype=float)
        over = V > bound + 1e-9 * np.maximum(1.0, np.abs(bound))
        if over.any():
            worst = float(np.max(V[over] / np.maximum(bound[over], 1e-300)))
            share = over.sum() / max(int(np.isfinite(bound).sum()), 1)  # of the measured
            where = (
                f": V > bound from t = {t[over][0]:.2f} s on {100 * share:.0f} % of the "
                f"steps, up to {worst:.3g} x the bound"
            )
        elif np.isfinite(bound).any():
            k = int(np.flatnonzero(np.isfinite(bound))[-1])  # the last checked step
            if V[k] > 0:
                loose = f"the bound is {bound[k] / V[k]:.3g} x V at the end (it is loose)"
    disturbance = ""
    if d1 is not None and eta1 is not None:
        rel = ">" if d1 > eta1 else "<="
        disturbance = (
            f"the disturbance the run met, sup ||d1|| = {d1:.3g} {rel} the bound the check "
            f"assumes, eta1 = {eta1:.3g} (feature units/s)"
        )
    noise = _finite(facts.get("noise", getattr(check, "noise", None)))
    if noise:
        disturbance += (
            f"{'; ' if disturbance else ''}the bound allows for white feature noise of "
            f"{noise:.3g} feature units RMS, estimated from the innovations (sup ||d1|| "
            "includes it, differenced)"
        )
    scope = f" ({what})" if what else ""
    if holds:
        verdict = f"the section-6 bound held at every step{scope}"
        why = "; ".join(s for s in (loose, disturbance) if s)
        return LyapunovStory(True, verdict, why)
    verdict = f"the section-6 bound NOT met on this run{where}{scope}"
    if d1 is not None and eta1 is not None and d1 > eta1:
        why = f"why: {disturbance}: the proof's assumption ||d1|| <= eta1 did not hold"
    elif disturbance:
        why = f"why: not the disturbance bound ({disturbance}); see docs/closed-loop.md"
    else:
        why = ""
    return LyapunovStory(False, verdict, why)
