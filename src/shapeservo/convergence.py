"""When an episode counts as converged: under a threshold, and held there.

One definition for the run summary (:func:`shapeservo.loop.run_episode`) and the benchmark
metrics (:mod:`shapeservo.bench.metrics`): an error series ``E_k`` (one value per
control step, period ``dt``) has converged when its final stretch at or under the threshold
lasts at least ``hold_s``, whether the episode stopped early after holding or its budget ran
out. A last step that dips under the threshold after an excursion does not count.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["held", "hold_start"]


def hold_start(err: ArrayLike, threshold: float) -> int | None:
    """Index of the first sample of the final stretch with ``err <= threshold``.

    ``None`` when the last sample is above the threshold or not finite (NaN never counts as
    under it).
    """
    e = np.asarray(err, dtype=np.float64).ravel()
    under = e <= threshold  # NaN compares False
    if e.size == 0 or not under[-1]:
        return None
    above = np.flatnonzero(~under)
    return 0 if above.size == 0 else int(above[-1]) + 1


def held(err: ArrayLike, threshold: float, dt: float, hold_s: float) -> tuple[bool, int | None]:
    """Whether ``err`` ends under ``threshold`` for at least ``hold_s`` s; and since which step.

    Each sample stands for one control period ``dt`` (s). With ``hold_s = 0`` the last
    sample alone decides. Returns ``(converged, index of the start of the final stretch)``;
    the index is ``None`` when not converged.
    """
    e = np.asarray(err, dtype=np.float64).ravel()
    k = hold_start(e, threshold)
    if k is None:
        return False, None
    ok = (e.size - k) * float(dt) >= float(hold_s) - 1e-9 * max(1.0, abs(hold_s))
    return (True, k) if ok and math.isfinite(dt) else (False, None)
