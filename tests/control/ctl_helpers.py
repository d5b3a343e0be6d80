"""Shared helpers for the control-core tests."""

from __future__ import annotations

import numpy as np

from shapeservo.control import IntegralSMC, SMCConfig
from shapeservo.estimation import make_estimator

DT = 1.0 / 30.0


def well_conditioned(p: int, q: int, seed: int = 0, scale: float = 10.0) -> np.ndarray:
    """A random p x q Jacobian with singular values in [scale/2, scale]."""
    rng = np.random.default_rng(seed)
    U, _ = np.linalg.qr(rng.normal(size=(p, p)))
    V, _ = np.linalg.qr(rng.normal(size=(q, q)))
    S = np.zeros((p, q))
    S[:, :p] = np.diag(np.linspace(scale, scale / 2, p))
    return U @ S @ V.T


def make_smc(
    p: int = 6,
    q: int = 6,
    lim: float = 100.0,
    estimator: str = "fixed",
    saturation: str = "clip",
    **gains: float | bool,
) -> IntegralSMC:
    cfg = SMCConfig(u_min=(-lim,) * q, u_max=(lim,) * q, dt=DT, saturation=saturation, **gains)
    return IntegralSMC(cfg, make_estimator(estimator, p, q, dt=DT))
