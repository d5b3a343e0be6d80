"""Offscreen rendering of the MuJoCo scene, whole frames or only a region of interest.

A camera frame costs in proportion to the pixels rasterised (the software OpenGL of a
machine without a GPU, llvmpipe, dominates an image episode). Perception only needs the
neighbourhood of the cable, so :class:`FrameRenderer` can rasterise just a rectangle of the
image: it narrows the camera's frustum to that rectangle and renders into a viewport of the
rectangle's size. The pixels inside are those of the whole frame (checked in the tests to
one grey level on a handful of edge pixels); outside they are zero (black).

The pixel grid is MuJoCo's: column ``x`` spans ``[x, x + 1)`` from the left edge, row ``y``
spans ``[y, y + 1)`` from the top edge.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from shapeservo.errors import ConfigError
from shapeservo.roi import ROI, clip_roi

__all__ = ["FrameRenderer"]


class FrameRenderer:
    """RGB and depth images of a model's fixed cameras, optionally only inside a rectangle.

    Parameters
    ----------
    model : mujoco.MjModel
        The model; its offscreen buffer (``visual/global offwidth, offheight``) bounds the
        image size.
    width, height : int
        Largest image size this renderer serves (px).

    Notes
    -----
    One OpenGL context per renderer; :meth:`close` frees it (idempotent).
    """

    def __init__(self, model: mujoco.MjModel, width: int, height: int) -> None:
        bw, bh = int(model.vis.global_.offwidth), int(model.vis.global_.offheight)
        if width > bw or height > bh:
            raise ConfigError(
                f"image {width}x{height} px exceeds the model's offscreen buffer {bw}x{bh} px"
            )
        self.model = model
        self.width, self.height = int(width), int(height)
        self._gl = mujoco.GLContext(self.width, self.height)
        self._gl.make_current()
        self._scene = mujoco.MjvScene(model, maxgeom=max(1000, 2 * model.ngeom + 100))
        self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._con.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._opt = mujoco.MjvOption()
        self._pert = mujoco.MjvPerturb()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._closed = False

    def _draw(
        self, data: mujoco.MjData, camera_id: int, size: tuple[int, int], roi: ROI | None
    ) -> mujoco.MjrRect:
        """Update the scene for ``camera_id``, narrow the frustum to ``roi``, rasterise."""
        if self._closed:
            raise RuntimeError("this FrameRenderer is closed")
        w, h = size
        if w > self.width or h > self.height:
            raise ConfigError(
                f"image {w}x{h} px exceeds this renderer's {self.width}x{self.height} px"
            )
        self._gl.make_current()
        self._cam.fixedcamid = int(camera_id)
        mujoco.mjv_updateScene(
            self.model,
            data,
            self._opt,
            self._pert,
            self._cam,
            mujoco.mjtCatBit.mjCAT_ALL,
            self._scene,
        )
        x0, y0, x1, y1 = (0, 0, w, h) if roi is None else roi
        for c in self._scene.camera:
            half_h = c.frustum_top - c.frustum_bottom
            # frustum_width 0: MuJoCo takes the half-width from the viewport's aspect ratio
            half_w = c.frustum_width if c.frustum_width > 0 else 0.5 * half_h * w / h
            left, top = c.frustum_center - half_w, c.frustum_top
            sx, sy = 2.0 * half_w / w, half_h / h
            lo_x, hi_x = left + sx * x0, left + sx * x1
            c.frustum_center = 0.5 * (lo_x + hi_x)
            c.frustum_width = 0.5 * (hi_x - lo_x)
            c.frustum_top = top - sy * y0
            c.frustum_bottom = top - sy * y1
        rect = mujoco.MjrRect(0, 0, x1 - x0, y1 - y0)
        mujoco.mjr_render(rect, self._scene, self._con)
        return rect

    def rgb(
        self, data: mujoco.MjData, camera_id: int, size: tuple[int, int], roi: ROI | None = None
    ) -> NDArray[np.uint8]:
        """Colour image (H, W, 3), RGB uint8, of ``size = (W, H)`` px; black outside ``roi``."""
        roi = clip_roi(roi, *size)
        rect = self._draw(data, camera_id, size, roi)
        buf = np.empty((rect.height, rect.width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(buf, None, rect, self._con)
        if roi is None:
            return np.ascontiguousarray(buf[::-1])
        out = np.zeros((size[1], size[0], 3), dtype=np.uint8)
        x0, y0, x1, y1 = roi
        out[y0:y1, x0:x1] = buf[::-1]
        return out

    def depth(
        self, data: mujoco.MjData, camera_id: int, size: tuple[int, int], roi: ROI | None = None
    ) -> NDArray[np.float32]:
        """Depth image (H, W), float32, metres along the optical axis; 0 outside ``roi``."""
        roi = clip_roi(roi, *size)
        flags = self._scene.flags
        seg, idc = mujoco.mjtRndFlag.mjRND_SEGMENT, mujoco.mjtRndFlag.mjRND_IDCOLOR
        old = flags[seg], flags[idc]
        flags[seg] = flags[idc] = True  # no lighting: depth only
        try:
            rect = self._draw(data, camera_id, size, roi)
        finally:
            flags[seg], flags[idc] = old
        z = np.empty((rect.height, rect.width), dtype=np.float32)
        mujoco.mjr_readPixels(None, z, rect, self._con)
        extent = float(self.model.stat.extent)
        near = np.float32(self.model.vis.map.znear * extent)
        far = np.float32(self.model.vis.map.zfar * extent)
        # OpenGL depth in [0, 1] -> distance along the axis (perspective projection)
        c = np.float32(-0.5) * (-(far + near) / (far - near)) - np.float32(0.5)
        d = np.float32(-0.5) * (-(np.float32(2) * far * near) / (far - near))
        lin = (d / (z.astype(np.float64) + c)).astype(np.float32)[::-1]
        if roi is None:
            return np.ascontiguousarray(lin)
        out = np.zeros((size[1], size[0]), dtype=np.float32)
        x0, y0, x1, y1 = roi
        out[y0:y1, x0:x1] = lin
        return out

    def close(self) -> None:
        """Free the OpenGL context (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._con.free()
        self._gl.free()
