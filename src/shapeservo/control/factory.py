"""Build the named controller variants used by the CLI and the benchmark."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from shapeservo.control.base import JacobianController
from shapeservo.control.classic import ClassicConfig, JacobianPController
from shapeservo.control.smc import IntegralSMC, SMCConfig
from shapeservo.errors import ConfigError
from shapeservo.estimation import make_estimator

__all__ = ["CONTROLLERS", "PRESETS", "make_controller"]

#: Parameter presets: name -> (controller parameters for the SMC variants, estimator
#: parameters per estimator). ``tuned`` (the default) is the library's own defaults, the
#: settings tuned on the default scene (features in px, 30 Hz); ``paper`` the paper's literal
#: gains (k1 = lambda1 = k2 = lambda2 = 1, eps = 0.05, gamma = 0.5) and saturation (the
#: saturation model, no box allocation, no innovation gate) with the frame-to-frame
#: pairing and a small dead-zone (the cap eta_max = 1 keeps the discrete chattering
#: condition; docs/paper-notes.md).
PRESETS: dict[str, tuple[dict[str, Any], dict[str, dict[str, Any]]]] = {
    "tuned": ({}, {}),
    "paper": (
        {
            "k1": 1.0,
            "lambda1": 1.0,
            "eps1": 0.05,
            "gamma1": 0.5,
            "eta1_max": 1.0,
            "robust": "fixed",
            "innovation_gate": 0.0,
            "allocation": "saturation",
            "allocation_damping": 0.0,
        },
        {
            "paper": {
                "lambda2": 1.0,
                "k2": 1.0,
                "eps2": 0.05,
                "gamma2": 0.5,
                "eta2_max": 1.0,
                "deadzone": 1e-3,
                "window": 1,
            },
            "paper-literal": {
                "lambda2": 1.0,
                "k2": 1.0,
                "eps2": 0.05,
                "gamma2": 0.5,
                "eta2_max": 1.0,
                "deadzone": 1e-3,
            },
        },
    ),
}

#: The default ``smc``'s law on the real loop (docs/paper-notes.md, issue 22): the designed
#: feature rate allocated by box-constrained least squares inside the velocity and position
#: limits (ridge 0.03 ``||J_hat||_F``), ``lambda1 = 2`` (the paper's 1 leaves an exponential
#: tail of about 3 s once the limits stop binding; 3 lost targets under ur-sim), ``k1 = 1``
#: (with anti-windup ``sigma1`` integrates the model error, and ``k1`` is how hard it is fed
#: back through ``J_hat``: 2 lost 2 of 10 tight-limit targets, where the box goes bang-bang),
#: the robust term sized from the noise and ``J0`` measured before the servoing, the
#: innovation gate for changes ``J_hat`` cannot explain.
SMC_LAW: dict[str, Any] = {
    "lambda1": 2.0,
    "k1": 1.0,
    "robust": "measured",
    "innovation_gate": 10.0,
    "allocation": "box-lsq",
    "allocation_damping": 0.03,
}

#: The registry of controllers: name -> (description, default estimator, config overrides).
#: Everything that lists controller names (the CLI's choices, the run's validation, the
#: benchmark's default set, the configuration reference) reads it; :func:`make_controller`
#: builds every entry (``mpc``'s module, which needs OSQP, is imported only when built).
#: The ``smc-*`` variants other than the default keep the law of before issue 22 (gains 1,
#: a fixed robust term, no innovation gate) and differ in how ``v`` reaches the joints.
CONTROLLERS: dict[str, tuple[str, str, dict[str, Any]]] = {
    "smc": (
        "the paper's integral SMC on the real loop (default): the designed feature rate "
        "allocated by box-constrained least squares inside the velocity and position limits, "
        "anti-windup, lambda1 = 2, k1 = 1, the robust term sized from measured quantities, the "
        "innovation gate",
        "paper",
        dict(SMC_LAW),
    ),
    "smc-vector": (
        "the default before issue 22: gains 1, a fixed robust term, eq. 23 applied to the "
        "whole vector (direction-preserving erf saturation)",
        "paper",
        {},
    ),
    "smc-erf-joint": (
        "the same with the paper's per-joint erf saturation (eq. 23 per joint)",
        "paper",
        {"saturation": "erf"},
    ),
    "smc-clip": ("the same with hard clipping", "paper", {"saturation": "clip"}),
    "smc-paper": (
        "the paper's form: per-joint erf saturation, no anti-windup",
        "paper",
        {"saturation": "erf", "anti_windup": False},
    ),
    "smc-scaled": (
        "the law of smc-vector with direction-preserving scaling instead of erf (not in the paper)",
        "paper",
        {"saturation": "scaled"},
    ),
    "classic": ("v = -lambda J^+ e with Broyden and hard clip", "broyden", {}),
    "mpc": ("model-predictive baseline over the estimated Jacobian (OSQP)", "broyden", {}),
}


def make_controller(
    name: str,
    *,
    n_features: int,
    n_joints: int,
    dt: float,
    u_min: tuple[float, ...],
    u_max: tuple[float, ...],
    estimator: str | None = None,
    controller_params: Mapping[str, Any] | None = None,
    estimator_params: Mapping[str, Any] | None = None,
    preset: str = "tuned",
) -> JacobianController:
    """Build controller ``name`` (see :data:`CONTROLLERS`) with its estimator.

    Parameters
    ----------
    name : str
        A key of :data:`CONTROLLERS`: ``smc``, ``smc-vector``, ``smc-erf-joint``,
        ``smc-clip``, ``smc-paper``, ``smc-scaled``, ``classic``, ``mpc``
        (:mod:`shapeservo.control.mpc`).
    n_features, n_joints : int
        ``p`` and ``q``.
    dt : float
        Control period, s.
    u_min, u_max : tuple of float
        Joint velocity limits, rad/s.
    estimator : str, optional
        Estimator name; the variant's default when ``None``.
    controller_params, estimator_params : mapping, optional
        Extra keyword arguments of the config / the estimator, on top of the preset. Keys
        that do not apply to the chosen controller raise :class:`ConfigError`.
    preset : str
        ``tuned`` (the library defaults) or ``paper`` (see :data:`PRESETS`); it sets the SMC
        gains and the paper law's gains, other controllers and estimators keep theirs.
    """
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; expected one of {sorted(PRESETS)}")
    if name not in CONTROLLERS:
        raise ConfigError(f"unknown controller {name!r}; expected one of {sorted(CONTROLLERS)}")
    p_ctl, p_est = PRESETS[preset]
    est_name = estimator or CONTROLLERS[name][1]
    is_smc = name.startswith("smc")
    cparams = {**(p_ctl if is_smc else {}), **dict(controller_params or {})}
    eparams = {**p_est.get(est_name, {}), **dict(estimator_params or {})}
    if name == "mpc":
        from shapeservo.control.mpc import MPCConfig, MPCController

        est = make_estimator(estimator or "broyden", n_features, n_joints, dt=dt, **eparams)
        try:
            mcfg = MPCConfig(u_min=tuple(u_min), u_max=tuple(u_max), dt=dt, **cparams)
        except TypeError as exc:
            raise ConfigError(f"bad parameters for controller 'mpc': {exc}") from None
        ctl: JacobianController = MPCController(mcfg, est)
        ctl.label = name
        return ctl
    _, default_est, overrides = CONTROLLERS[name]
    est = make_estimator(estimator or default_est, n_features, n_joints, dt=dt, **eparams)
    kwargs = {"u_min": tuple(u_min), "u_max": tuple(u_max), "dt": dt, **overrides, **cparams}
    try:
        if name == "classic":
            ctl = JacobianPController(ClassicConfig(**kwargs), est)
        else:
            ctl = IntegralSMC(SMCConfig(**kwargs), est)
    except TypeError as exc:
        raise ConfigError(f"bad parameters for controller {name!r}: {exc}") from None
    ctl.label = name
    return ctl
