"""Camera pose of the geometry stream: kinematic, RGB-D odometry seeded with kinematics, or gated fusion.

Pose sources (``mapper.pose_source``):

- ``kinematic``: the frame's T_base_cam (forward kinematics x hand-eye), as is (never refined: the baseline).
- ``odometry``: Open3D tensor RGB-D odometry (``rgbd_odometry_multi_scale``) of the frame against a reference
  frame, initialised with the *kinematic* relative motion since that reference; the result is chained onto the
  reference's estimated pose. A failed solve (singular system, too few associations) falls back to the seed.
  Gated against the kinematic prior: a pose differing from T_base_cam by more than ``max_correction_m`` /
  ``max_correction_deg`` is rejected (counted), the kinematic pose is used and the chain restarts from it.
- ``fused``: as ``odometry``, and every accepted pose is also pulled towards the kinematic pose by
  ``anchor_gain`` (a complementary filter): frame-to-frame consistency from the images, no drift beyond the
  kinematic error.

Frame-to-frame rather than frame-to-model, chosen by measurement: on a synthetic tabletop scan (90 frames, pot on
a textured table, 1.5 mm / 0.3 deg hand-eye error, 320x240 odometry) frame-to-model tracking against the TSDF
ray cast had a mean pose error of 5-7 mm and a 2.9 mm map accuracy, frame-to-frame (hybrid) 2.9 mm and 2.05 mm
(kinematic: 1.5 mm and 2.2 mm). Open3D 0.20's VoxelBlockGrid ray cast returns surfaces about half a voxel in front
of the fused surface (1.5 mm at 3 mm voxels, 2.3 mm at 4 mm, 3.1 mm at 6 mm, measured at the true pose), and that
bias feeds back through every tracked frame; it also needs a ray cast per frame that frame-to-frame does not.

Defaults, also by measurement on twin scans (error of a point 0.35 m in front of the camera against the true
pose, mean over the 469-frame mug scan; kinematic 1.50 mm): the twin's moving arm shadow breaks the intensity
term (hybrid, ungated, reference every frame: 40 mm mean drift), point-to-plane chained every frame drifts too
(35 mm), point-to-plane against a reference renewed every 5 frames stays at 2.5 mm; gated (5 mm / 1 deg) it is
1.55 mm, fused (gain 0.2) 1.53 mm (kitchen knife, flat on the table: 2.21 / 1.81 mm; kinematic 1.50 mm). A
constant hand-eye error cannot be removed by frame-to-frame odometry, only the jitter around it: that is the job of
the online hand-eye refinement (:mod:`roboseg.mapping.hand_eye`, ``mapper.hand_eye``), which both image-based
sources use. Once it has settled, the prior is ``T_base_cam @ D``, and an odometry pose farther from it than
``refined_max_correction_m`` / ``refined_max_correction_deg`` is replaced by the prior (status 'prior', counted
apart from rejections): the prior is then good to the per-view noise, and point-to-plane odometry on a scene that
is mostly a plane (a knife lying flat) slides more than that. The images are cropped to the workspace
and downscaled (``odometry.scale``) before the solve, which runs on every ``solve_every``-th frame.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from roboseg.camera.frame import RGBDFrame
from roboseg.camera.intrinsics import CameraIntrinsics
from roboseg.geometry.transforms import Transform, rotation_angle
from roboseg.mapping.config import OdometryConfig

log = logging.getLogger(__name__)


@dataclass
class PoseEstimate:
    """The pose the geometry stream fuses a frame with, and how it was obtained.

    status: 'kinematic' (pose source kinematic, or first frame), 'odometry' (accepted), 'prior' (the hand-eye
    refined prior kept: odometry moved it beyond ``refined_max_correction_*``), 'rejected' (fused gate:
    fell back to kinematic), 'failed' (odometry did not solve: fell back to the seed), 'propagated' (no solve on
    this frame: the reference's correction carried along the kinematic motion, see ``odometry.solve_every``).
    correction_m / correction_rad: difference between the result and the kinematic pose.
    """

    T_base_cam: Transform
    status: str
    correction_m: float = 0.0
    correction_rad: float = 0.0
    fitness: float = 1.0
    odometry_ms: float = 0.0


class _OdometryImage:
    """A downscaled, workspace-cropped RGB-D image ready for Open3D odometry."""

    __slots__ = ("rgbd", "T_est", "T_kin", "valid")

    def __init__(self, rgbd, T_est: Transform, T_kin: Transform, valid: int):
        self.rgbd, self.T_est, self.T_kin, self.valid = rgbd, T_est, T_kin, valid


class PoseTracker:
    """Pose of each frame from the configured source. Call :meth:`update` with frames in time order."""

    def __init__(self, pose_source: str, cfg: OdometryConfig, crop_box_m, depth_min_m: float, depth_max_m: float):
        if pose_source not in ("kinematic", "odometry", "fused"):
            raise ValueError(f"unknown pose source {pose_source!r}; valid: kinematic, odometry, fused")
        self.pose_source = pose_source
        self.cfg = cfg
        b = np.asarray(crop_box_m, dtype=np.float64)
        self._crop_lo, self._crop_hi = b[[0, 2, 4]], b[[1, 3, 5]]
        self.depth_min_m, self.depth_max_m = depth_min_m, depth_max_m
        self.rejected = 0
        self.prior_kept = 0
        self.failed = 0
        self.accepted = 0
        self.propagated = 0
        self._ref: _OdometryImage | None = None
        self._since_ref = 0
        self._intr: CameraIntrinsics | None = None
        self._small: CameraIntrinsics | None = None
        self._rays: np.ndarray | None = None
        self._o3d = None
        self._criteria = None
        self._method = None
        self._params = None
        #: Hand-eye correction D (camera -> camera, from :mod:`roboseg.mapping.hand_eye`): the prior of every
        #: frame is ``T_base_cam @ D``. None: the frame's pose as given.
        self.hand_eye: Transform | None = None

    def set_hand_eye(self, D: Transform | None) -> None:
        """Apply a (new) hand-eye correction to the kinematic prior; the odometry chain restarts from it."""
        self.hand_eye = D
        self.reset()

    def prior(self, frame: RGBDFrame) -> Transform:
        """The kinematic prior of a frame: its T_base_cam, corrected by the hand-eye refinement when set."""
        if self.hand_eye is None:
            return frame.T_base_cam
        return (frame.T_base_cam @ self.hand_eye.renamed("cam", "cam")).renamed("base", "cam")

    # --- setup ----------------------------------------------------------------------------------------------
    def _setup(self, intr: CameraIntrinsics) -> None:
        import open3d as o3d

        self._o3d = o3d
        od = o3d.t.pipelines.odometry
        self._intr = intr
        self._small = intr.scaled(self.cfg.scale) if self.cfg.scale != 1.0 else intr
        s = self._small
        v, u = np.mgrid[0:s.height, 0:s.width].astype(np.float32)
        self._rays = np.stack([(u - s.cx) / s.fx, (v - s.cy) / s.fy, np.ones_like(u)], axis=-1)
        self._K = o3d.core.Tensor(s.K)
        self._blank = o3d.core.Tensor(np.zeros((s.height, s.width, 3), np.float32))
        self._crop_lo32, self._crop_hi32 = self._crop_lo.astype(np.float32), self._crop_hi.astype(np.float32)
        self._criteria = [od.OdometryConvergenceCriteria(int(n)) for n in self.cfg.iterations]
        self._method = {"hybrid": od.Method.Hybrid, "point_to_plane": od.Method.PointToPlane,
                        "intensity": od.Method.Intensity}[self.cfg.method]
        self._params = od.OdometryLossParams(self.cfg.depth_outlier_m, self.cfg.depth_huber_m,
                                             self.cfg.intensity_huber)

    def _prepare(self, frame: RGBDFrame, T_est: Transform, T_kin: Transform) -> _OdometryImage:
        import cv2

        o3d = self._o3d
        s = self._small
        depth, colour = frame.depth, frame.colour
        resize = (s.width, s.height) != (frame.intrinsics.width, frame.intrinsics.height)
        if resize:
            depth = cv2.resize(depth, (s.width, s.height), interpolation=cv2.INTER_NEAREST)
        depth = np.nan_to_num(depth, nan=0.0, posinf=0.0)
        depth = np.where((depth >= self.depth_min_m) & (depth <= self.depth_max_m), depth, 0.0).astype(np.float32)
        # Crop to the workspace with the kinematic pose (the crop only needs to be roughly right).
        T = frame.T_base_cam
        p = (self._rays * depth[..., None]) @ T.rotation.T.astype(np.float32) + T.translation.astype(np.float32)
        inside = np.all((p >= self._crop_lo32) & (p <= self._crop_hi32), axis=-1)
        depth = np.where(inside, depth, np.float32(0.0))
        if self.cfg.method == "point_to_plane":  # depth only: skip the colour conversion
            col = self._blank
        else:
            if resize:
                colour = cv2.resize(colour, (s.width, s.height), interpolation=cv2.INTER_AREA)
            col = o3d.core.Tensor(np.ascontiguousarray(colour, dtype=np.float32) / np.float32(255.0))
        rgbd = o3d.t.geometry.RGBDImage(o3d.t.geometry.Image(col),
                                        o3d.t.geometry.Image(o3d.core.Tensor(np.ascontiguousarray(depth))))
        return _OdometryImage(rgbd, T_est, T_kin, int(np.count_nonzero(depth)))

    # --- tracking -------------------------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the reference frame (the next frame restarts from its kinematic pose)."""
        self._ref = None
        self._since_ref = 0

    def update(self, frame: RGBDFrame) -> PoseEstimate:
        if self.pose_source == "kinematic":
            return PoseEstimate(frame.T_base_cam, "kinematic")
        T_kin = self.prior(frame)
        if self._intr is None or self._intr != frame.intrinsics:
            self._setup(frame.intrinsics)
            self._ref = None
        t0 = time.perf_counter()
        if self._ref is None:
            self._ref = self._prepare(frame, T_kin, T_kin)
            self._since_ref = 0
            return PoseEstimate(T_kin, "kinematic", odometry_ms=(time.perf_counter() - t0) * 1e3)
        ref = self._ref
        # Seed: the kinematic motion since the reference, applied to the reference's estimated pose.
        rel_kin = ref.T_kin.inverse() @ T_kin
        seed = ref.T_est @ rel_kin
        n = self._since_ref + 1
        if n % self.cfg.solve_every != 0 and n < self.cfg.reference_interval:
            # Between solves the reference's correction is carried along the kinematic motion.
            self._since_ref = n
            self.propagated += 1
            dt, dr = _difference(seed, T_kin)
            return PoseEstimate(seed.renamed("base", "cam"), "propagated", dt, dr,
                                odometry_ms=(time.perf_counter() - t0) * 1e3)
        cur = self._prepare(frame, seed, T_kin)
        status, fitness = "odometry", 0.0
        T = seed
        min_valid = 0.05 * self._small.width * self._small.height
        if cur.valid < min_valid or ref.valid < min_valid:
            status = "failed"
        else:
            try:
                res = self._o3d.t.pipelines.odometry.rgbd_odometry_multi_scale(
                    cur.rgbd, ref.rgbd, self._K, self._o3d.core.Tensor(rel_kin.matrix), 1.0, self.depth_max_m,
                    self._criteria, self._method, self._params)
                fitness = float(res.fitness)
                if fitness < self.cfg.min_fitness or not np.all(np.isfinite(res.transformation.numpy())):
                    status = "failed"
                else:
                    T = ref.T_est @ Transform(res.transformation.numpy(), "cam", "cam")
            except RuntimeError as exc:  # Open3D: "Singular 6x6 linear system detected, tracking failed."
                log.debug("odometry failed on frame %d: %s", frame.index, exc)
                status = "failed"
        if status == "failed":
            self.failed += 1
            T = seed
        dt, dr = _difference(T, T_kin)
        if dt > self.cfg.max_correction_m or dr > np.radians(self.cfg.max_correction_deg):
            self.rejected += 1
            log.debug("frame %d: odometry %.1f mm / %.2f deg from the kinematic prior: rejected",
                      frame.index, dt * 1e3, np.degrees(dr))
            status, T = "rejected", T_kin
        elif self.hand_eye is not None and status == "odometry" and (
                dt > self.cfg.refined_max_correction_m or dr > np.radians(self.cfg.refined_max_correction_deg)):
            # A refined prior is good to the per-view noise: odometry may smooth it, not move the map. Not a
            # tracking failure (the run's pose-tracking check counts only rejections and failures).
            self.prior_kept += 1
            status, T = "prior", T_kin
        elif self.pose_source == "fused" and self.cfg.anchor_gain > 0:
            T = _towards(T, T_kin, self.cfg.anchor_gain)
        if status == "odometry":
            self.accepted += 1
        T = T.renamed("base", "cam")
        cur.T_est = T
        self._since_ref += 1
        if self._since_ref >= self.cfg.reference_interval or status in ("rejected", "prior"):
            self._ref = cur
            self._since_ref = 0
        return PoseEstimate(T, status, dt, dr, fitness, (time.perf_counter() - t0) * 1e3)


def _difference(a: Transform, b: Transform) -> tuple[float, float]:
    """(translation m, rotation rad) of a^-1 b, i.e. in a's camera frame."""
    d = a.inverse().matrix @ b.matrix
    return float(np.linalg.norm(d[:3, 3])), rotation_angle(d[:3, :3])


def _towards(a: Transform, b: Transform, gain: float) -> Transform:
    """The pose ``gain`` of the way from a to b (geodesic on SE(3) split into rotation and translation)."""
    d = a.inverse().matrix @ b.matrix
    rv = Rotation.from_matrix(d[:3, :3]).as_rotvec() * gain
    step = np.eye(4)
    step[:3, :3] = Rotation.from_rotvec(rv).as_matrix()
    step[:3, 3] = d[:3, 3] * gain
    return Transform(a.matrix @ step, a.parent, a.child)
