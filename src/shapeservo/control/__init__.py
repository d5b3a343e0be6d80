"""Shape controllers acting through an estimated deformation Jacobian.

==============  ===================================================================
``smc``         the paper's integral SMC on the real loop: the designed feature rate
                allocated by box-constrained least squares, anti-windup, measured
                robust sizing, innovation gate (``smc-vector``: the law before issue 22,
                eq. 23 on the whole vector)
``classic``     proportional baseline ``v = -lambda J_hat^+ e`` (hard clip)
==============  ===================================================================

:func:`make_controller` builds the named variants used by the CLI and the benchmark
(:data:`CONTROLLERS`), with the library's tuned defaults or the ``paper`` preset
(:data:`PRESETS`).
"""

from __future__ import annotations

from shapeservo.control.base import ControllerConfig, ControlOutput, JacobianController
from shapeservo.control.classic import ClassicConfig, JacobianPController
from shapeservo.control.factory import CONTROLLERS, PRESETS, make_controller
from shapeservo.control.smc import ChatteringWarning, IntegralSMC, SMCConfig

__all__ = [
    "CONTROLLERS",
    "PRESETS",
    "ChatteringWarning",
    "ClassicConfig",
    "ControlOutput",
    "ControllerConfig",
    "IntegralSMC",
    "JacobianController",
    "JacobianPController",
    "SMCConfig",
    "make_controller",
]
