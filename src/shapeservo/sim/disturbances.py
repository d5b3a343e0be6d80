"""Helpers for robustness experiments: a cable different from nominal, and occluder placement.

The disturbances themselves are world settings or methods (see ``docs/world.md``):

* ``WorldConfig.post_drift`` / ``post_drift_start``: the clamped end drifts slowly;
* :meth:`CableWorld.move_camera` or ``WorldConfig.camera_moves``: the camera is bumped;
* ``WorldConfig.occluders``: an object hides part of the cable;
* :func:`perturbed`: the cable is stiffer/softer, longer/shorter than the nominal one;
* :func:`occluder_hiding`: an occluder hiding a given fraction of the cable.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from shapeservo._validate import check_positive
from shapeservo.errors import ConfigError
from shapeservo.sim.config import OCCLUDER_RGBA, OccluderConfig, WorldConfig
from shapeservo.sim.rotations import matrix_to_euler_xyz_deg
from shapeservo.sim.scene import resample_polyline
from shapeservo.sim.world import CableWorld

#: Allowed range of the scale factors of :func:`perturbed`.
SCALE_RANGE = (0.1, 10.0)


def _scale(value: float, name: str) -> float:
    v = check_positive(value, name)
    lo, hi = SCALE_RANGE
    if not lo <= v <= hi:
        raise ConfigError(f"{name} must be in [{lo}, {hi}], got {value!r}")
    return v


def perturbed(
    config: WorldConfig | None = None,
    stiffness_scale: float = 1.0,
    length_scale: float = 1.0,
    *,
    scale_post_offset: bool = True,
    scale_mass: bool = True,
) -> WorldConfig:
    """A copy of ``config`` whose cable differs from the nominal one.

    Typical use: estimate the initial Jacobian on ``config`` (nominal), then servo in
    ``perturbed(config, ...)``.

    Parameters
    ----------
    config : WorldConfig, optional
        The nominal world (``WorldConfig()`` when omitted); not modified.
    stiffness_scale : float
        Factor on the Young's and shear moduli (so on the bending and twist stiffness),
        in [0.1, 10].
    length_scale : float
        Factor on the cable length, in [0.1, 10]; the number of segments is unchanged (so the
        segments are ``length_scale`` times longer).
    scale_post_offset : bool
        If True (default), ``cable.post_offset`` is scaled by ``length_scale`` too: the
        clamped end moves so the slack ratio ``|post_offset| / length`` is unchanged and the
        configuration stays valid. If False the post stays where it is; a much shorter cable
        may then be rejected (ConfigError: the post offset must be below ``max_stretch``
        times the length) and a much longer one folds.
    scale_mass : bool
        If True (default), the mass scales with the length (same linear density).

    Returns
    -------
    WorldConfig
        The perturbed configuration. The cable's joint armature and damping (numerical
        regularisers, see ``CableConfig``) are scaled by ``stiffness_scale / length_scale``,
        the factor on the per-segment bending stiffness, so the stiffest mode keeps the same
        ``omega h`` and damping ratio: the perturbed cable is as stable as the nominal one
        and settles as fast. They do not change equilibrium shapes.

    Raises
    ------
    ConfigError
        If a factor is out of range or the perturbed cable is not a valid ``CableConfig``
        (the message names the factor and the violated constraint).
    """
    cfg = WorldConfig() if config is None else config
    if not isinstance(cfg, WorldConfig):
        raise ConfigError(f"config must be a WorldConfig, got {type(cfg).__name__}")
    ks = _scale(stiffness_scale, "stiffness_scale")
    ls = _scale(length_scale, "length_scale")
    c = cfg.cable
    reg = ks / ls
    offset = tuple(v * ls for v in c.post_offset) if scale_post_offset else c.post_offset
    try:
        cable = dataclasses.replace(
            c,
            young_modulus=c.young_modulus * ks,
            shear_modulus=c.shear_modulus * ks,
            length=c.length * ls,
            mass=c.mass * ls if scale_mass else c.mass,
            post_offset=offset,
            armature=c.armature * reg,
            damping=c.damping * reg,
        )
    except ConfigError as exc:
        raise ConfigError(
            f"perturbed(stiffness_scale={stiffness_scale}, length_scale={length_scale}, "
            f"scale_post_offset={scale_post_offset}) gives an invalid cable: {exc}"
        ) from exc
    return dataclasses.replace(cfg, cable=cable)


def occluder_hiding(
    world_or_config: CableWorld | WorldConfig | None = None,
    fraction: float = 0.2,
    where: float = 0.5,
    camera: int | str = 0,
    *,
    depth_fraction: float = 0.5,
    margin_px: float = 3.0,
    thickness: float = 0.004,
    rgba: tuple[float, float, float, float] = OCCLUDER_RGBA,
) -> OccluderConfig:
    """A flat box occluder that hides about ``fraction`` of the cable around arc ``where``.

    The part to hide is the arc ``[where - fraction / 2, where + fraction / 2]`` (fractions
    of the length from the gripper end, shifted to fit in [0, 1]) of the settled home shape.
    The box lies in a plane parallel to the image plane of ``camera`` (configured pose),
    ``depth_fraction`` of the way from the camera to the nearest hidden point; seen from the
    camera it covers the image of that arc, oriented along its chord and widened by the
    cable radius plus ``margin_px`` on both sides. It is far from the cable, so it never
    touches it (occluders do not collide anyway).

    The hidden share of the cable's *pixels* differs a little from ``fraction`` because of
    foreshortening along the cable and the box's straight edges (tested: 0.1-0.3 for 0.2
    in the default scene).

    Parameters
    ----------
    world_or_config : CableWorld or WorldConfig, optional
        The scene (default ``WorldConfig()``). A world is only read (its home state and
        configured camera pose), not reset; a config is built into a temporary world.
    fraction : float
        Share of the cable length to hide, in (0, 1].
    where : float
        Arc position of the centre of the hidden part, in [0, 1] (0: gripper end).
    camera : int or str
        Camera the occluder is placed for.
    depth_fraction : float
        Position of the box between the camera (0) and the hidden arc (1), in [0.1, 0.9].
    margin_px : float
        Extra half-width (px) of the box across the cable, >= 0.
    thickness : float
        Box thickness along the optical axis (m), > 0.
    rgba : tuple of 4 floats
        Colour (default a dull blue-grey the cable segmenter rejects).

    Returns
    -------
    OccluderConfig
        Add it to ``WorldConfig.occluders``.

    Raises
    ------
    ConfigError
        If an argument is out of range, or the box would come within 1 cm of the cable.
    """
    frac = check_positive(fraction, "fraction")
    if frac > 1.0:
        raise ConfigError(f"fraction must be in (0, 1], got {fraction!r}")
    w_at = check_positive(where, "where", allow_zero=True)
    if w_at > 1.0:
        raise ConfigError(f"where must be in [0, 1], got {where!r}")
    lam = check_positive(depth_fraction, "depth_fraction")
    if not 0.1 <= lam <= 0.9:
        raise ConfigError(f"depth_fraction must be in [0.1, 0.9], got {depth_fraction!r}")
    margin = check_positive(margin_px, "margin_px", allow_zero=True)
    thick = check_positive(thickness, "thickness")

    if isinstance(world_or_config, CableWorld):
        return _place(world_or_config, frac, w_at, camera, lam, margin, thick, rgba)
    cfg = WorldConfig() if world_or_config is None else world_or_config
    if not isinstance(cfg, WorldConfig):
        raise ConfigError(
            f"world_or_config must be a CableWorld or WorldConfig, got {type(cfg).__name__}"
        )
    with CableWorld(dataclasses.replace(cfg, reset_noise=0.0)) as w:
        return _place(w, frac, w_at, camera, lam, margin, thick, rgba)


def _place(
    w: CableWorld,
    frac: float,
    where: float,
    camera: int | str,
    lam: float,
    margin_px: float,
    thickness: float,
    rgba: tuple[float, float, float, float],
) -> OccluderConfig:
    T = w.configured_camera_pose(camera)
    K = w.camera_intrinsics(camera)
    f = float(K[0, 0])
    radius = w.config.cable.radius
    dense = resample_polyline(w.home_centreline_3d(), 401)
    s = np.linspace(0.0, 1.0, dense.shape[0])
    s0 = min(max(where - frac / 2.0, 0.0), 1.0 - frac)
    sel = (s >= s0 - 1e-12) & (s <= s0 + frac + 1e-12)
    cam_all = (dense - T[:3, 3]) @ T[:3, :3]  # camera coordinates (OpenCV axes)
    if np.any(cam_all[:, 2] <= 0.0):
        raise ConfigError("part of the home cable is behind the camera; cannot place occluder")
    P = cam_all[sel]
    z_box = lam * float(P[:, 2].min())
    Q = P[:, :2] * (z_box / P[:, 2:3])  # the arc seen through the box plane (m)
    chord = Q[-1] - Q[0]
    if np.linalg.norm(chord) < 1e-9:  # arc seen end-on: use its main direction
        _, _, vt = np.linalg.svd(Q - Q.mean(axis=0))
        chord = vt[0]
    u = chord / np.linalg.norm(chord)
    v = np.array([-u[1], u[0]])
    a, b = Q @ u, Q @ v
    widen = float(np.max(radius * z_box / P[:, 2])) + margin_px * z_box / f
    half = np.array([0.5 * np.ptp(a), 0.5 * np.ptp(b) + widen, 0.5 * thickness])
    centre2 = 0.5 * (a.max() + a.min()) * u + 0.5 * (b.max() + b.min()) * v
    centre_cam = np.array([centre2[0], centre2[1], z_box])
    axes_cam = np.column_stack([[u[0], u[1], 0.0], [v[0], v[1], 0.0], [0.0, 0.0, 1.0]])
    if np.linalg.det(axes_cam) < 0:
        axes_cam[:, 1] *= -1.0
    R_box = T[:3, :3] @ axes_cam
    centre = T[:3, :3] @ centre_cam + T[:3, 3]
    # Clearance: every cable point must be well behind the box plane (camera depth).
    clearance = float(cam_all[:, 2].min()) - (z_box + 0.5 * thickness) - radius
    if clearance < 0.01:
        raise ConfigError(
            f"the occluder would be only {clearance * 1000:.1f} mm from the cable "
            f"(expected >= 10 mm); use a smaller depth_fraction (got {lam})"
        )
    return OccluderConfig(
        position=tuple(float(x) for x in centre),  # type: ignore[arg-type]
        size=tuple(float(x) for x in half),
        shape="box",
        euler_deg=tuple(float(x) for x in matrix_to_euler_xyz_deg(R_box)),  # type: ignore[arg-type]
        rgba=rgba,
    )
