"""The classic baseline: a proportional Jacobian controller ``v = -lambda J_hat^+ e``."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from shapeservo._validate import check_positive
from shapeservo.control.base import ControllerConfig, JacobianController
from shapeservo.estimation.base import JacobianEstimator

__all__ = ["ClassicConfig", "JacobianPController"]


@dataclass(frozen=True)
class ClassicConfig(ControllerConfig):
    """Settings of the proportional baseline (hard clip by default).

    Attributes
    ----------
    gain : float
        ``lambda``, 1/s: the error decays at this rate while unsaturated.
    """

    saturation: str = "clip"
    gain: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        check_positive(self.gain, "gain")


class JacobianPController(JacobianController):
    """``v = J_hat^+ (s_d_dot - lambda e)``, saturated (hard clip); Broyden is its usual mate.

    Works for any ``p`` (least squares when ``p > q``).
    """

    name: ClassVar[str] = "classic"
    config: ClassicConfig

    def __init__(self, config: ClassicConfig, estimator: JacobianEstimator) -> None:
        super().__init__(config, estimator)

    def _reset_law(self, s0: NDArray[np.float64]) -> None:
        pass

    def _command(
        self,
        e1: NDArray[np.float64],
        s_d_dot: NDArray[np.float64],
        pinv: NDArray[np.float64],
    ) -> NDArray[np.float64]:
        return pinv @ (s_d_dot - self.config.gain * e1)
