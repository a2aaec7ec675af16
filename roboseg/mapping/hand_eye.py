"""Online hand-eye refinement: the constant camera-frame correction that makes a scan's views agree.

Why: the kinematic pose of a frame is ``T_base_cam_kin = FK(q) @ T_tool0_cam_calibrated``. A hand-eye calibration
error is a constant transform in the *camera* frame, ``T_base_cam_true = T_base_cam_kin @ D``, with
``D = T_tool0_cam_calibrated^-1 @ T_tool0_cam_true``. Seen from the base, the error of a view depends on the
wrist orientation, so views from different sides of the object disagree by a few millimetres and the TSDF blurs.
Frame-to-frame odometry cannot remove it (consecutive frames share nearly the same error); but the views of a
scan *overdetermine* D: with encoders that are accurate to a few microradians, the only unknown that makes two
views with different wrist orientations disagree is D. This is the AX = XB hand-eye problem solved directly on the
depth images, without a target: minimise, over the 6 parameters of D, the point-to-plane distances between every
pair of *anchor* views,

    r = n_j . ( (T_j D)^-1 (T_i D) p_i - q_j ),   q_j, n_j: nearest point and normal of view j to the mapped p_i,

by Gauss-Newton with Huber weights and ICP-style re-association (association distance shrinking from
``association_m[0]`` to ``association_m[-1]``). Anchors are frames whose camera orientation differs from every
earlier anchor by at least ``anchor_rotation_deg`` (rotation is what makes D observable: translation of D is
invisible to two views related by a pure translation).

The estimate is *settled* (applied) when its standard deviation from the Gauss-Newton normal matrix is below
``settle_sd_m`` / ``settle_sd_deg`` and it moved less than ``settle_change_m`` / ``settle_change_deg`` (or less
than 3 sd of the previous estimate) since the previous solve (at a flush, confidence alone is enough); until then the mapper holds frames back (``hold_max_frames``) so that none is fused with
the uncorrected pose. A correction larger than ``max_correction_m`` / ``max_correction_deg`` is refused: that is
a calibration to redo (``roboseg calib``), not one to patch online.

Measured on the twin (mug, seed 0, 1.5 mm / 0.3 deg default hand-eye error, see ``benchmarks/mapper.py``): the
refined correction leaves ~0.5-0.9 mm / 0.04-0.10 deg of the error, settling after ~2 s of a 15.6 s scan.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from roboseg.camera.frame import RGBDFrame
from roboseg.geometry.transforms import Transform, rotation_angle
from roboseg.mapping.config import HandEyeRefinementConfig

log = logging.getLogger(__name__)

# A pair of views sharing less than this share of associated points says little about D (and may be a wrong
# association on a thin part): it is left out of the Gauss-Newton step.
_MIN_PAIR_INLIER_SHARE = 0.2
# Corresponding normals must agree within this angle (front and back of a thin wall must not pair up) [deg].
_MAX_NORMAL_ANGLE_DEG = 45.0
# Gauss-Newton stops early when the step is below this (translation m, rotation rad).
_STEP_TOL_M, _STEP_TOL_RAD = 1e-5, 1e-5
# "Stable": the new estimate lies within this many of the previous estimate's standard deviations.
_STABLE_SIGMAS = 3.0
# Image width the anchor stride is given for [px].
_STRIDE_REFERENCE_WIDTH_PX = 640
# Floor of the robust residual scale (a noiseless synthetic scene would otherwise weigh the priors to nothing) [m].
_MIN_SIGMA_M = 1e-4


@dataclass
class _Anchor:
    T_base_cam: np.ndarray  # kinematic pose (4x4)
    points: np.ndarray  # camera frame, (N, 3) [m]
    normals: np.ndarray  # camera frame, unit, towards the camera
    tree: cKDTree
    sample: np.ndarray  # indices of the points this anchor contributes as residual sources
    frame_index: int


@dataclass
class HandEyeEstimate:
    """The current correction ``D`` (``T_base_cam_true ~ T_base_cam_kin @ D``) and its quality.

    sd_m / sd_rad: standard deviation of the translation / rotation (largest axis) from the normal matrix.
    residual_m: RMS of the point-to-plane residuals of the inliers. settled: applied to the poses.
    """

    D: Transform
    anchors: int
    sd_m: float
    sd_rad: float
    residual_m: float
    inliers: int
    settled: bool
    solve_ms: float
    history: list = field(default_factory=list)

    @property
    def translation_m(self) -> float:
        return float(np.linalg.norm(self.D.translation))

    @property
    def rotation_rad(self) -> float:
        return rotation_angle(self.D.rotation)

    def to_dict(self) -> dict:
        return {"correction": self.D.to_list(), "translation_mm": self.translation_m * 1e3,
                "rotation_deg": float(np.degrees(self.rotation_rad)), "anchors": self.anchors,
                "sd_mm": self.sd_m * 1e3, "sd_deg": float(np.degrees(self.sd_rad)),
                "residual_mm": self.residual_m * 1e3, "inliers": self.inliers, "settled": self.settled,
                "solve_ms": self.solve_ms}


def _se3_exp(xi: np.ndarray) -> np.ndarray:
    """4x4 of a small twist (rotation vector [rad], translation [m]); first order in translation is enough here."""
    m = np.eye(4)
    m[:3, :3] = Rotation.from_rotvec(xi[:3]).as_matrix()
    m[:3, 3] = xi[3:]
    return m


class HandEyeRefiner:
    """Collects anchor views of a scan and estimates the hand-eye correction. Feed frames in time order.

    crop_box_m: workspace box (x_min, x_max, y_min, y_max, z_min, z_max) in the base frame: only points inside it
    (the object and the table around it) take part. depth_range_m: valid depth [m].
    """

    def __init__(self, cfg: HandEyeRefinementConfig, crop_box_m, depth_range_m: tuple[float, float]):
        self.cfg = cfg
        b = np.asarray(crop_box_m, dtype=np.float64)
        self._lo, self._hi = b[[0, 2, 4]], b[[1, 3, 5]]
        self._dmin, self._dmax = depth_range_m
        self._rng = np.random.default_rng(cfg.seed)
        self.anchors: list[_Anchor] = []
        self._D = np.eye(4)
        self.estimate: HandEyeEstimate | None = None
        self.settled = False
        self.refused = False
        self.solves = 0
        self._applied: Transform | None = None
        self._E: list[np.ndarray] = []  # per-anchor pose corrections (camera frame)

    # --- public -------------------------------------------------------------------------------------------------
    @property
    def correction(self) -> Transform | None:
        """The settled correction D (camera -> camera), or None while not settled."""
        return self._applied

    def observe(self, frame: RGBDFrame) -> bool:
        """:meth:`add` the frame and :meth:`solve` at once when it became an anchor. True if a solve ran."""
        if self.add(frame):
            self.solve()
            return True
        return False

    def add(self, frame: RGBDFrame) -> bool:
        """Make the frame an anchor view if its orientation is new (a few ms). True when a solve is due."""
        if self.refused or len(self.anchors) >= self.cfg.max_anchors:
            return False
        T = frame.T_base_cam.matrix
        min_rot = self.cfg.anchor_rotation_deg
        if self.anchors and min(np.degrees(rotation_angle(a.T_base_cam[:3, :3].T @ T[:3, :3]))
                                for a in self.anchors) < min_rot:
            return False
        anchor = self._make_anchor(frame)
        if anchor is None:
            return False
        self.anchors.append(anchor)
        return len(self.anchors) >= self.cfg.min_anchors

    def finalize(self) -> bool:
        """No more views are coming (a flush): apply the last estimate if it is confident, since the stability
        check would need a next solve. Returns whether a correction is applied."""
        est = self.estimate
        if self.settled or self.refused or est is None:
            return self._applied is not None
        if not self._too_big(est) and self._confident(est):
            log.info("hand-eye refinement settled at the end of the views (%d anchors): correction %.2f mm / "
                     "%.3f deg (sd %.2f mm / %.3f deg)", est.anchors, est.translation_m * 1e3,
                     np.degrees(est.rotation_rad), est.sd_m * 1e3, np.degrees(est.sd_rad))
            self.settled = est.settled = True
            self._applied = est.D
        return self._applied is not None

    def _too_big(self, est: HandEyeEstimate) -> bool:
        """A correction beyond ``max_correction_*``: a calibration to redo, not one to patch."""
        c = self.cfg
        return est.translation_m > c.max_correction_m or est.rotation_rad > np.radians(c.max_correction_deg)

    def _confident(self, est: HandEyeEstimate) -> bool:
        """The estimate's sd is within ``settle_sd_*``."""
        c = self.cfg
        return est.sd_m <= c.settle_sd_m and est.sd_rad <= np.radians(c.settle_sd_deg)

    def solve(self) -> None:
        """Estimate D from the anchors added so far (0.1-0.5 s of CPU). Safe to run in another thread than
        :meth:`add`: it works on a snapshot of the anchor list; one solve at a time."""
        self._solve(list(self.anchors))

    # --- anchors ------------------------------------------------------------------------------------------------
    def _make_anchor(self, frame: RGBDFrame) -> _Anchor | None:
        import open3d as o3d

        intr = frame.intrinsics
        # The stride is set for 640 px wide images: scaled with the width so a smaller image keeps its points.
        s = max(1, round(self.cfg.stride_px * intr.width / _STRIDE_REFERENCE_WIDTH_PX))
        d = np.nan_to_num(frame.depth[::s, ::s].astype(np.float64), nan=0.0, posinf=0.0)
        v, u = np.mgrid[0:intr.height:s, 0:intr.width:s].astype(np.float64)
        ok = (d >= self._dmin) & (d <= self._dmax)
        p = np.stack([(u - intr.cx) / intr.fx * d, (v - intr.cy) / intr.fy * d, d], axis=-1)[ok]
        T = frame.T_base_cam.matrix
        pw = p @ T[:3, :3].T + T[:3, 3]
        p = p[np.all((pw >= self._lo) & (pw <= self._hi), axis=1)]
        if len(p) < self.cfg.min_anchor_points:
            log.debug("hand-eye: frame %d has %d workspace points (< %d): not an anchor", frame.index, len(p),
                      self.cfg.min_anchor_points)
            return None
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
        pc = pc.voxel_down_sample(self.cfg.downsample_m)
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=self.cfg.normal_radius_m, max_nn=24))
        pc.orient_normals_towards_camera_location(np.zeros(3))
        pts, nrm = np.asarray(pc.points), np.asarray(pc.normals)
        k = min(self.cfg.points_per_anchor, len(pts))
        sample = np.sort(self._rng.choice(len(pts), size=k, replace=False))
        return _Anchor(T.copy(), pts, nrm, cKDTree(pts), sample, frame.index)

    # --- solve --------------------------------------------------------------------------------------------------
    def _pairs(self, anchors: list[_Anchor]) -> list[tuple[int, int]]:
        """(source, target) anchor pairs: each anchor with its ``pair_neighbours`` closest anchors in orientation
        (within ``pair_max_rotation_deg``), both ways; linear in the anchor count."""
        n = len(anchors)
        R = np.stack([a.T_base_cam[:3, :3] for a in anchors])
        cos = (np.einsum("aij,bij->ab", R, R) - 1.0) / 2.0  # trace(R_a^T R_b) = 1 + 2 cos(angle)
        ang = np.arccos(np.clip(cos, -1.0, 1.0))
        np.fill_diagonal(ang, np.inf)
        max_rot = np.radians(self.cfg.pair_max_rotation_deg)
        pairs = set()
        for i in range(n):
            for j in np.argsort(ang[i])[:self.cfg.pair_neighbours]:
                if ang[i, j] <= max_rot:
                    pairs.add((i, int(j)))
                    pairs.add((int(j), i))
        return sorted(pairs)

    def _linearise(self, anchors: list[_Anchor], poses: list[np.ndarray], pairs, dmax: float):
        """Point-to-plane residuals of every pair with their Jacobians w.r.t. right perturbations of the two views.

        poses: current camera poses C_k (4x4) of the anchors. Returns a list of (i, j, r (m,), J_i (m, 6),
        J_j (m, 6)); twist order (rotation, translation).
        """
        cos_max = np.cos(np.radians(_MAX_NORMAL_ANGLE_DEG))
        by_target: dict[int, list[int]] = {}
        for i, j in pairs:
            by_target.setdefault(j, []).append(i)
        out = []
        for j, sources in by_target.items():
            b = anchors[j]
            C_j_inv = np.linalg.inv(poses[j])
            Ms = [C_j_inv @ poses[i] for i in sources]  # camera i -> camera j
            ps = [anchors[i].points[anchors[i].sample] for i in sources]
            ys = [p @ M[:3, :3].T + M[:3, 3] for p, M in zip(ps, Ms)]
            dist, k = b.tree.query(np.concatenate(ys), distance_upper_bound=dmax)  # one query per target view
            start = 0
            for i, M, p, y in zip(sources, Ms, ps, ys):
                a = anchors[i]
                R = M[:3, :3]
                seg = slice(start, start + len(p))
                start += len(p)
                sel = np.flatnonzero(np.isfinite(dist[seg]))
                kk = k[seg][sel]
                n = b.normals[kk]
                good = np.einsum("ni,ni->n", a.normals[a.sample[sel]] @ R.T, n) >= cos_max
                if np.count_nonzero(good) < _MIN_PAIR_INLIER_SHARE * len(p):
                    continue
                sel, kk, n = sel[good], kk[good], n[good]
                p, y, q = p[sel], y[sel], b.points[kk]
                r = np.einsum("ni,ni->n", n, y - q)
                # y = C_j^-1 C_i p. Right perturbation of C_i: y += R (w x p + v)  ->  n.R(w x p) = w.(p x R^T n);
                # of C_j: y -= w x y + v  ->  -n.(w x y) = w.(n x y).
                n_i = n @ R  # R^T n, row-wise
                J_i = np.concatenate([_cross(p, n_i), n_i], axis=1)
                J_j = np.concatenate([_cross(n, y), -n], axis=1)
                out.append((i, j, r, J_i, J_j))
        return out

    def _solve(self, anchors: list[_Anchor]) -> None:
        """Gauss-Newton on the correction D and one small pose correction E_k per anchor (C_k = T_k D E_k).

        E_k absorbs what differs from view to view (encoder noise, timing), with a prior of
        ``anchor_pose_sd_m`` / ``anchor_pose_sd_deg``; D takes what all views share, with a weak prior
        (``prior_sd_m`` / ``prior_sd_deg``) that keeps a direction the scan does not observe at zero
        (= the calibrated hand-eye) instead of letting noise choose it.
        """
        c = self.cfg
        t0 = time.perf_counter()
        n_a = len(anchors)
        while len(self._E) < n_a:
            self._E.append(np.eye(4))
        pairs = self._pairs(anchors)
        D = self._D.copy()
        E = [e.copy() for e in self._E]
        dim = 6 * (n_a + 1)  # D first, then the anchors
        prior_D = 1.0 / np.square(np.r_[np.full(3, np.radians(c.prior_sd_deg)), np.full(3, c.prior_sd_m)])
        prior_E = 1.0 / np.square(np.r_[np.full(3, np.radians(c.anchor_pose_sd_deg)), np.full(3, c.anchor_pose_sd_m)])
        H = None
        rms = 0.0
        inliers = 0
        schedule = [d for d in c.association_m for _ in range(c.iterations_per_level)]
        if self.settled:  # warm start from a settled estimate: a few fine iterations are enough
            schedule = [c.association_m[-1]] * c.iterations_after_settle
        for dmax in schedule:
            poses = [a.T_base_cam @ D @ E[k] for k, a in enumerate(anchors)]
            blocks = self._linearise(anchors, poses, pairs, dmax)
            inliers = sum(len(b[2]) for b in blocks)
            if inliers < dim:
                break
            r_all = np.concatenate([b[2] for b in blocks])
            sigma = max(1.4826 * float(np.median(np.abs(r_all))), _MIN_SIGMA_M)  # robust residual scale
            rms = float(np.sqrt(np.mean(r_all ** 2)))
            H = np.zeros((dim, dim))
            g = np.zeros(dim)
            for i, j, r, J_i, J_j in blocks:
                w = np.minimum(1.0, c.huber_m / np.maximum(np.abs(r), 1e-12)) / sigma ** 2  # Huber IRLS
                J = np.concatenate([J_i + J_j, J_i, J_j], axis=1)  # D moves both views (D ~ E_k: small)
                Hb = (J * w[:, None]).T @ J
                gb = (J * w[:, None]).T @ r
                idx = np.r_[0:6, 6 * (i + 1):6 * (i + 2), 6 * (j + 1):6 * (j + 2)]
                H[np.ix_(idx, idx)] += Hb
                g[idx] += gb
            H[np.arange(6), np.arange(6)] += prior_D
            g[:6] += prior_D * _se3_log(D)
            for k in range(n_a):
                sl = slice(6 * (k + 1), 6 * (k + 2))
                H[sl, sl] += np.diag(prior_E)
                g[sl] += prior_E * _se3_log(E[k])
            step = -np.linalg.solve(H, g)
            D = D @ _se3_exp(step[:6])
            E = [E[k] @ _se3_exp(step[6 * (k + 1):6 * (k + 2)]) for k in range(n_a)]
            if np.linalg.norm(step[3::6]) < _STEP_TOL_M and np.linalg.norm(step[0::6]) < _STEP_TOL_RAD:
                break
        solve_ms = (time.perf_counter() - t0) * 1e3
        self.solves += 1
        if H is None:
            log.debug("hand-eye: too few associations (%d) with %d anchors", inliers, n_a)
            return
        try:
            sd = np.sqrt(np.clip(np.diag(np.linalg.inv(H))[:6], 0.0, None))  # marginal sd of D
        except np.linalg.LinAlgError:
            sd = np.full(6, np.inf)
        prev = self.estimate
        est = HandEyeEstimate(Transform(D, "cam", "cam"), n_a, float(sd[3:].max()), float(sd[:3].max()), rms,
                              inliers, self.settled, solve_ms)
        dt, dr = (np.inf, np.inf) if prev is None else prev.D.distance(est.D)
        too_big, confident = self._too_big(est), self._confident(est)
        # Stable: moved little since the previous solve, or within 3 sd of that estimate (solves several
        # anchors apart, as on a live stream, move more between them).
        stable = prev is not None and (dt <= max(c.settle_change_m, _STABLE_SIGMAS * prev.sd_m)
                                       and dr <= max(np.radians(c.settle_change_deg), _STABLE_SIGMAS * prev.sd_rad))
        if too_big and confident:
            self.refused = True
            log.warning("hand-eye refinement: the views agree only with a %.1f mm / %.2f deg correction of the "
                        "hand-eye calibration (limit %.1f mm / %.1f deg): not applied — the calibration looks "
                        "wrong, redo it (roboseg calib) and check the camera mount",
                        est.translation_m * 1e3, np.degrees(est.rotation_rad), c.max_correction_m * 1e3,
                        c.max_correction_deg)
            est.settled = False
            self.settled = False
        elif not too_big and (self.settled or (confident and stable)):
            if not self.settled:
                log.info("hand-eye refinement settled after %d anchors: correction %.2f mm / %.3f deg "
                         "(sd %.2f mm / %.3f deg, residual %.2f mm RMS, %d inliers, %.0f ms)",
                         n_a, est.translation_m * 1e3, np.degrees(est.rotation_rad), est.sd_m * 1e3,
                         np.degrees(est.sd_rad), est.residual_m * 1e3, inliers, solve_ms)
            self.settled = est.settled = True
            self._applied = est.D
        else:
            log.debug("hand-eye: %d anchors, %.2f mm / %.3f deg (sd %.3f mm / %.4f deg, moved %.2f mm / %.3f deg)",
                      n_a, est.translation_m * 1e3, np.degrees(est.rotation_rad), est.sd_m * 1e3,
                      np.degrees(est.sd_rad), dt * 1e3, np.degrees(dr))
            est.settled = False
        est.history = (prev.history if prev else []) + [(n_a, est.translation_m, est.rotation_rad,
                                                         est.sd_m, est.sd_rad)]
        self.estimate = est
        if not too_big:
            self._D, self._E = D, E  # warm start of the next solve


def _se3_log(m: np.ndarray) -> np.ndarray:
    """(rotation vector [rad], translation [m]) of a 4x4, the inverse of :func:`_se3_exp`."""
    return np.r_[Rotation.from_matrix(m[:3, :3]).as_rotvec(), m[:3, 3]]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (N, 3) arrays (np.cross's axis handling costs more than the product here)."""
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)
