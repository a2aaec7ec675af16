"""Offscreen rendering of the wrist camera: colour, exact depth and a per-pixel part-label image.

One ``mujoco.Renderer`` per twin is reused for all three passes. Set ``MUJOCO_GL=egl`` (or ``osmesa``) for
headless machines. Depth is the z-depth along the optical axis in metres, 0 where nothing was hit;
labels are the object's part index per pixel, -1 for everything else (table, robot, gripper, background).
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass

import numpy as np

from roboseg.camera.intrinsics import CameraIntrinsics
from roboseg.errors import SimulationError

log = logging.getLogger(__name__)

# Depth at or beyond this fraction of the far clipping plane is "nothing hit".
FAR_PLANE_FRACTION = 0.999


@dataclass
class RenderOutput:
    """colour uint8 (H, W, 3) RGB; depth float32 (H, W) m, 0 = nothing; labels int32 (H, W), -1 = not the object."""

    colour: np.ndarray
    depth: np.ndarray
    labels: np.ndarray
    intrinsics: CameraIntrinsics


class TwinRenderer:
    """Renders a :class:`~roboseg.sim.twin.DigitalTwin`'s wrist camera at the twin's render intrinsics."""

    def __init__(self, twin):
        import mujoco

        self._mj = mujoco
        self.twin = twin
        self.intrinsics: CameraIntrinsics = twin.intrinsics
        model = twin.model
        try:
            self._renderer = mujoco.Renderer(model, height=self.intrinsics.height, width=self.intrinsics.width)
        except Exception as exc:  # GL context creation errors come as several types
            backend = os.environ.get("MUJOCO_GL", "(unset)")
            raise SimulationError(f"cannot create an offscreen MuJoCo renderer (MUJOCO_GL={backend}): {exc}; on a "
                                  "headless machine set MUJOCO_GL=egl (libegl1) or MUJOCO_GL=osmesa (libosmesa6)") from None
        self._far_m = float(model.vis.map.zfar * model.stat.extent) * FAR_PLANE_FRACTION
        # Segmentation gives (object id, object type); map geom ids straight to part indices (-1 elsewhere).
        self._geom_part = np.append(twin.scene.geom_part.astype(np.int32), np.int32(-1))
        self._geom_type = int(mujoco.mjtObj.mjOBJ_GEOM)
        self._option = mujoco.MjvOption()
        # Sites, tendons, joints etc. stay hidden; only geom groups 0-2 (object, robot, scene) are drawn.
        for g in range(3, len(self._option.geomgroup)):
            self._option.geomgroup[g] = 0
        self._option.sitegroup[:] = 0

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def update(self) -> None:
        """Load the twin's current state into the scene (after ``mj_forward`` / ``mj_step``, which the twin does)."""
        if self._renderer is None:
            raise SimulationError("renderer already closed")
        self._renderer.update_scene(self.twin.data, camera=self.twin.scene.camera_id, scene_option=self._option)

    def colour(self) -> np.ndarray:
        """uint8 (H, W, 3) RGB of the scene last loaded by :meth:`update`."""
        return self._renderer.render().copy()

    def _segmentation(self) -> np.ndarray:
        r = self._renderer
        r.enable_segmentation_rendering()
        try:
            return r.render()
        finally:
            r.disable_segmentation_rendering()

    def depth(self, seg: np.ndarray | None = None) -> np.ndarray:
        """float32 (H, W) z-depth (m), 0 where nothing was hit; ``seg`` (from :meth:`labels`' pass) is reused."""
        r = self._renderer
        r.enable_depth_rendering()
        try:
            depth = r.render().astype(np.float32)
        finally:
            r.disable_depth_rendering()
        hit = (seg if seg is not None else self._segmentation())[..., 0] >= 0
        depth[~hit | (depth >= self._far_m)] = 0.0
        return depth

    def labels(self, seg: np.ndarray | None = None) -> np.ndarray:
        """int32 (H, W) part index per pixel, -1 where the pixel shows anything but the object."""
        seg = self._segmentation() if seg is None else seg
        obj_id, obj_type = seg[..., 0], seg[..., 1]
        is_geom = (obj_id >= 0) & (obj_type == self._geom_type)
        return self._geom_part[np.where(is_geom, obj_id, len(self._geom_part) - 1)].astype(np.int32)

    def render(self) -> RenderOutput:
        """Colour, depth and labels of the current state: three passes over one scene update."""
        self.update()
        colour = self.colour()
        seg = self._segmentation()
        return RenderOutput(colour=colour, depth=self.depth(seg), labels=self.labels(seg), intrinsics=self.intrinsics)


def gl_info(renderer: "TwinRenderer") -> dict:
    """The OpenGL implementation behind ``renderer`` (e.g. Mesa llvmpipe on CPU vs. a GPU driver); informative."""
    out = {"MUJOCO_GL": os.environ.get("MUJOCO_GL")}
    try:
        from OpenGL import GL  # PyOpenGL: a dependency of MuJoCo's EGL/OSMesa contexts

        ctx = getattr(renderer._renderer, "_gl_context", None)
        if ctx is not None:
            ctx.make_current()
        out.update(renderer=GL.glGetString(GL.GL_RENDERER).decode(), version=GL.glGetString(GL.GL_VERSION).decode())
    except Exception as exc:  # noqa: BLE001 - informative only, never fatal
        out["error"] = f"{type(exc).__name__}: {exc}"
    return out
