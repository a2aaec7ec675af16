"""AnyGrasp SDK backend (``from gsnet import AnyGrasp``), imported lazily; needs the SDK, a checkpoint and a licence.

SDK API used (anygrasp_sdk, grasp_detection demo): ``AnyGrasp(cfgs)`` with ``cfgs.checkpoint_path``,
``max_gripper_width``, ``gripper_height``, ``top_down_grasp``, ``debug``; ``load_net()``;
``get_grasp(points, colors, lims=[xmin, xmax, ymin, ymax, zmin, zmax], apply_object_mask=, dense_grasp=,
collision_detection=)`` -> ``(GraspGroup, cloud)`` (graspnetAPI). points float32 (N, 3) m and colors float32
(N, 3) in [0, 1], both in a camera frame (z forward): AnyGrasp is trained on camera views, so the base-frame map
is handed to it from a virtual camera looking down at the cloud (``virtual_view``), and the grasps are mapped back.

GraspGroup fields read: ``translations`` (N, 3), ``rotation_matrices`` (N, 3, 3), ``widths``, ``heights``,
``depths``, ``scores``. GraspNet's translation lies on the contact line with the fingertips ``depth`` ahead along
x; our grasp origin is between the fingertips, so origin = translation + depth * x and ``depth_m`` = 2 * depth
(``roboseg.grasping.grasp``).
"""

from __future__ import annotations

import contextlib
import logging
import sys
from argparse import Namespace
from pathlib import Path

import numpy as np

from roboseg.errors import GraspBackendError, LicenseError, MissingDependencyError
from roboseg.geometry.transforms import Transform, look_at
from roboseg.grasping.config import GraspConfig
from roboseg.grasping.grasp import BASE_FRAME, GRASP_FRAME, Grasp
from roboseg.grasping.proposer import GraspProposer, check_points

log = logging.getLogger(__name__)

INSTALL_HINT = ("get the AnyGrasp SDK (github.com/graspnet/anygrasp_sdk: gsnet module, MinkowskiEngine, "
                "graspnetAPI), request a licence for this machine, and set grasp.anygrasp.sdk_dir and "
                "grasp.anygrasp.checkpoint_path; or use --proposer antipodal")
# Virtual camera for the SDK: this far above the cloud's centre, looking straight down [m].
VIRTUAL_VIEW_HEIGHT_M = 0.5
# Default workspace limits: the cloud's bounds grown by this much on every side [m].
WORKSPACE_MARGIN_M = 0.05


def grasps_from_grasp_group(gg, T_base_cam: Transform, *, source: str = "anygrasp") -> list[Grasp]:
    """Convert a graspnetAPI ``GraspGroup`` (poses in the camera frame of ``T_base_cam``) into our grasps.

    Any object with the GraspGroup array attributes works (tests inject one).
    """
    n = len(gg)
    if n == 0:
        return []
    t = np.asarray(gg.translations, dtype=np.float64).reshape(n, 3)
    R = np.asarray(gg.rotation_matrices, dtype=np.float64).reshape(n, 3, 3)
    depth = np.asarray(gg.depths, dtype=np.float64).reshape(n)
    width = np.asarray(gg.widths, dtype=np.float64).reshape(n)
    height = np.asarray(gg.heights, dtype=np.float64).reshape(n)
    score = np.asarray(gg.scores, dtype=np.float64).reshape(n)
    out = []
    for i in range(n):
        m = np.eye(4)
        m[:3, :3] = R[i]
        m[:3, 3] = t[i] + R[i][:, 0] * depth[i]  # fingertip centre
        T_cam_grasp = Transform(m, T_base_cam.child, GRASP_FRAME)
        T = (T_base_cam @ T_cam_grasp).renamed(BASE_FRAME, GRASP_FRAME)
        out.append(Grasp(T, float(width[i]), float(2.0 * depth[i]), float(height[i]), float(score[i]), source,
                         meta={"graspnet_depth_m": float(depth[i])}))
    out.sort(key=lambda g: -g.score)
    return out


def virtual_view(points: np.ndarray) -> Transform:
    """``T_base_cam`` of a virtual camera above the cloud's centre looking straight down (optical convention)."""
    centre = points.mean(axis=0) if len(points) else np.zeros(3)
    eye = centre + np.array([0.0, 0.0, VIRTUAL_VIEW_HEIGHT_M])
    return look_at(eye, centre, up=(1.0, 0.0, 0.0), parent=BASE_FRAME, child="cam")


class AnyGraspProposer(GraspProposer):
    """AnyGrasp SDK adapter. ``detector`` (an object with ``get_grasp``) may be injected, e.g. by tests."""

    name = "anygrasp"

    def __init__(self, cfg: GraspConfig | None = None, *, detector=None):
        super().__init__(cfg)
        self._detector = detector

    @contextlib.contextmanager
    def _in_sdk_dir(self):
        """The SDK looks for its licence folder relative to the working directory."""
        sdk = self.cfg.anygrasp.sdk_dir
        if not sdk:
            yield
            return
        with contextlib.chdir(sdk):
            yield

    def _load(self):
        if self._detector is not None:
            return self._detector
        c = self.cfg.anygrasp
        if c.sdk_dir:
            if not Path(c.sdk_dir).is_dir():
                raise GraspBackendError(self.name, f"grasp.anygrasp.sdk_dir {c.sdk_dir!r} is not a folder",
                                        fix=INSTALL_HINT)
            if c.sdk_dir not in sys.path:
                sys.path.insert(0, c.sdk_dir)
        try:
            from gsnet import AnyGrasp  # noqa: PLC0415 - optional SDK, imported only by this backend
        except ImportError as exc:
            raise MissingDependencyError("gsnet (AnyGrasp SDK)", backend=self.name, install=INSTALL_HINT) from exc
        if not c.checkpoint_path or not Path(c.checkpoint_path).is_file():
            raise GraspBackendError(self.name, f"checkpoint {c.checkpoint_path!r} not found",
                                    fix="set grasp.anygrasp.checkpoint_path to the AnyGrasp detection checkpoint")
        cfgs = Namespace(checkpoint_path=str(c.checkpoint_path), max_gripper_width=float(c.max_gripper_width_m),
                         gripper_height=float(c.gripper_height_m), top_down_grasp=bool(c.top_down_grasp),
                         debug=False)
        detector = AnyGrasp(cfgs)
        try:
            with self._in_sdk_dir():
                detector.load_net()
        except Exception as exc:  # the SDK reports licence failures as generic exceptions
            if "licen" in str(exc).lower():
                raise LicenseError(self.name, f"licence check failed: {exc}",
                                   fix="put this machine's licence in <sdk_dir>/license (see the SDK's "
                                       "license_registration) or use --proposer antipodal") from exc
            raise GraspBackendError(self.name, f"load_net failed: {exc}") from exc
        log.info("AnyGrasp loaded from %s", c.checkpoint_path)
        self._detector = detector
        return detector

    def propose(self, points, colours=None, *, normals=None, rng: np.random.Generator | None = None) -> list[Grasp]:
        pts, cols, _ = check_points(points, colours, None)
        if len(pts) == 0:
            return []
        detector = self._load()
        T_base_cam = virtual_view(pts)
        cam_pts = T_base_cam.inverse().apply(pts).astype(np.float32)
        if cols is None:
            cols_f = np.full((len(pts), 3), 0.5, np.float32)
        else:
            cols_f = np.asarray(cols, dtype=np.float32)
            if cols_f.max() > 1.0:
                cols_f = cols_f / 255.0
        c = self.cfg.anygrasp
        if c.workspace_limits_m is not None:
            lo, hi = np.array(c.workspace_limits_m[0::2]), np.array(c.workspace_limits_m[1::2])
            corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
            cc = T_base_cam.inverse().apply(corners)
            lims = [float(v) for pair in zip(cc.min(axis=0), cc.max(axis=0)) for v in pair]
        else:
            lims = [float(v) for pair in zip(cam_pts.min(axis=0) - WORKSPACE_MARGIN_M,
                                             cam_pts.max(axis=0) + WORKSPACE_MARGIN_M) for v in pair]
        with self._in_sdk_dir():
            result = detector.get_grasp(cam_pts, cols_f, lims=lims, apply_object_mask=c.apply_object_mask,
                                        dense_grasp=c.dense_grasp, collision_detection=c.collision_detection)
        gg = result[0] if isinstance(result, tuple) else result
        if gg is None or len(gg) == 0:
            log.info("AnyGrasp returned no grasps")
            return []
        if hasattr(gg, "nms"):
            gg = gg.nms()
        grasps = grasps_from_grasp_group(gg, T_base_cam, source=self.name)
        log.info("AnyGrasp: %d grasps", len(grasps))
        return grasps


__all__ = ["AnyGraspProposer", "grasps_from_grasp_group", "virtual_view"]
