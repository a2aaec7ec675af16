"""Hand-eye self-check: do the views' depth clouds agree once put into the base frame?

A wrong hand-eye transform (flange -> camera) moves each view's cloud by an amount that depends on the flange
orientation, so views that should coincide do not. The check

1. takes views at a few positions around the object, each twice with the camera rolled 180° about its optical
   axis (same viewpoint, flange turned half a turn): an error perpendicular to the optical axis (or a rotation
   about such an axis) flips sign between the two and shows as twice its size, while the two clouds cover the
   same surface, so their comparison is well conditioned;
2. back-projects each frame with its kinematic pose (FK x hand-eye), crops around the target, thins to voxels,
   balances table and object points and estimates normals oriented to the camera;
3. estimates the relative translation between every pair of clouds with a translation-only point-to-plane fit
   (coarse-to-fine correspondences, normals must agree so inner and outer walls are not mixed, solved only in
   directions the surfaces constrain);
4. scores the largest offset between roll-flipped views; above ``threshold_mm`` a hand-eye error is suspected.

Errors along the optical axis are seen only through the elevation spread of the views (weakly); the report
gives every pair's offset. Units: m, rad internally, mm in the report.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass, field

import numpy as np
from pydantic import Field

from roboseg.camera.frame import RGBDFrame
from roboseg.cell import TABLE_TOP_Z_M
from roboseg.config_base import Section
from roboseg.errors import RoboSegError, UnreachableError
from roboseg.geometry.transforms import Transform

log = logging.getLogger(__name__)

ROLLS_RAD = (0.0, np.pi)
# Correspondence search radii of the successive fit iterations (m): coarse to fine.
SEARCH_RADII_M = (0.03, 0.03, 0.02, 0.02, 0.012, 0.012, 0.008, 0.008)
# Surface normals of corresponding points must agree this well (cosine).
NORMAL_AGREEMENT = 0.8
# A direction is constrained when the surfaces' normals give it at least this share of the strongest one.
MIN_CONSTRAINT_SHARE = 0.05
MIN_CORRESPONDENCES = 200


class HandEyeCheckConfig(Section):
    """Views and thresholds of ``roboseg calib check``."""

    positions: int = Field(4, ge=2, le=12, description="view positions; each is taken at two camera rolls [-]")
    distance_min_m: float = Field(0.33, gt=0.2, description="closest camera distance to the target [m]")
    distance_max_m: float = Field(0.38, gt=0.2, description="farthest camera distance to the target [m]")
    elevation_min_deg: float = Field(35.0, ge=10, le=89, description="lowest view elevation [deg]")
    elevation_max_deg: float = Field(80.0, ge=10, le=89, description="highest view elevation [deg]")
    azimuth_span_deg: float = Field(180.0, gt=0, le=360, description="azimuth range of the positions [deg]")
    target_height_m: float = Field(0.05, ge=0, description="height of the look-at point above the table [m]")
    crop_radius_m: float = Field(0.15, gt=0, description="points farther than this from the target (in xy) "
                                                         "are ignored [m]")
    voxel_m: float = Field(0.003, gt=0, description="voxel size the clouds are thinned to [m]")
    table_band_m: float = Field(0.008, ge=0, description="points below table + this are table points [m]")
    normal_neighbours: int = Field(12, ge=5, description="neighbours for normal estimation [-]")
    threshold_mm: float = Field(4.0, gt=0, description="largest allowed offset between roll-flipped views [mm]")
    speed_scale: float = Field(0.3, gt=0, le=1, description="arm speed between the views [-]")
    settle_s: float = Field(0.3, ge=0, description="wait at each view before the frame is taken [s]")


@dataclass
class CheckView:
    q: np.ndarray
    T_base_cam: Transform
    position: int
    roll_rad: float


@dataclass
class PairOffset:
    i: int
    j: int
    offset_mm: float
    offset_vector_mm: list[float]
    correspondences: int
    roll_pair: bool


@dataclass
class HandEyeCheckResult:
    """score_mm: largest offset between roll-flipped views; ok: below the threshold."""

    ok: bool
    score_mm: float
    threshold_mm: float
    views: int
    pairs: list[PairOffset] = field(default_factory=list)
    cross_view_p75_mm: float | None = None
    meta: dict = field(default_factory=dict)

    def message(self) -> str:
        rolls = [p.offset_mm for p in self.pairs if p.roll_pair]
        detail = (f"largest offset between roll-flipped views {self.score_mm:.2f} mm (threshold "
                  f"{self.threshold_mm:.1f} mm; roll pairs {', '.join(f'{v:.1f}' for v in rolls)} mm"
                  + (f"; other view pairs p75 {self.cross_view_p75_mm:.1f} mm" if self.cross_view_p75_mm is not None
                     else "") + f"; {self.views} views)")
        if self.ok:
            return f"ok: views agree, {detail}"
        return (f"hand-eye error suspected: {detail}; the views' depth does not line up in the base frame, "
                "re-run the hand-eye calibration (robot.hand_eye) and check the TCP/camera mount")

    def to_dict(self) -> dict:
        return {"ok": self.ok, "score_mm": self.score_mm, "threshold_mm": self.threshold_mm, "views": self.views,
                "cross_view_p75_mm": self.cross_view_p75_mm, "pairs": [asdict(p) for p in self.pairs],
                "meta": self.meta}


# --- views ------------------------------------------------------------------------------------------------
def plan_check_views(model, target, cfg: HandEyeCheckConfig, q_start) -> list[CheckView]:
    """Camera poses around ``target`` (base frame, m), each at rolls 0 and 180°, IK-solved in order."""
    from roboseg.scan.config import ScanConfig
    from roboseg.scan.viewpoints import cap_viewpoints

    cap = ScanConfig(n_views=cfg.positions, rings=2, distance_min_m=cfg.distance_min_m,
                     distance_max_m=cfg.distance_max_m, elevation_min_deg=cfg.elevation_min_deg,
                     elevation_max_deg=cfg.elevation_max_deg, azimuth_span_deg=cfg.azimuth_span_deg)
    views: list[CheckView] = []
    q_prev = np.asarray(q_start, dtype=np.float64)
    for k, (T, _el, _az, _d) in enumerate(cap_viewpoints(np.asarray(target, float), cap)):
        pair = []
        for roll in ROLLS_RAD:
            T_roll = T @ Transform.from_rotvec([0.0, 0.0, roll], (0.0, 0.0, 0.0), "cam", "cam")
            try:
                q = model.ik(T_roll, model.CAMERA, q_current=q_prev).q
            except UnreachableError as exc:
                log.info("check view %d (roll %.0f deg) unreachable: %s", k, np.degrees(roll), exc)
                break
            pair.append(CheckView(q, T_roll.renamed("base", "cam"), k, roll))
            q_prev = q
        if len(pair) == len(ROLLS_RAD):
            views.extend(pair)
    if len(views) < 2 * len(ROLLS_RAD):
        raise RoboSegError(f"hand-eye check: only {len(views) // 2} of {cfg.positions} view positions reachable "
                           f"around {np.round(target, 3).tolist()} m; move the object closer to the robot")
    return views


def collect_views(arm, camera, views: list[CheckView], robot_cfg, cfg: HandEyeCheckConfig) -> list[RGBDFrame]:
    """Move to each view (Ruckig, rest to rest), wait ``settle_s`` and take one frame."""
    from roboseg.motion.execution import hold_trajectory
    from roboseg.motion.trajectory import plan_trajectory

    frames = []
    for v in views:
        traj = plan_trajectory([arm.joint_positions(), v.q], robot_cfg, speed_scale=cfg.speed_scale)
        if not arm.execute(traj):
            raise RoboSegError("hand-eye check: the arm was stopped")
        if cfg.settle_s > 0:
            arm.execute(hold_trajectory(v.q, cfg.settle_s, 0.008))
        frame = camera.read()
        if frame is None:
            raise RoboSegError("hand-eye check: the camera returned no frame")
        frames.append(frame)
    return frames


# --- clouds -----------------------------------------------------------------------------------------------
def view_cloud(frame: RGBDFrame, target, cfg: HandEyeCheckConfig) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 3) base frame near the target and their normals (oriented towards the camera)."""
    from scipy.spatial import cKDTree

    pts_cam, _ = frame.intrinsics.backproject(frame.depth)
    P = frame.T_base_cam.apply(pts_cam)
    P = P[np.linalg.norm(P[:, :2] - np.asarray(target)[:2], axis=1) < cfg.crop_radius_m]
    if not len(P):
        return P, P
    keys = np.floor(P / cfg.voxel_m).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    P = P[np.sort(first)]
    # balance: the table would otherwise outweigh the object and hide horizontal offsets
    top = P[:, 2] > TABLE_TOP_Z_M + cfg.table_band_m
    table = np.nonzero(~top)[0]
    table = table[np.random.default_rng(frame.index).permutation(len(table))[:max(int(top.sum()), MIN_CORRESPONDENCES)]]
    P = np.vstack([P[top], P[table]])
    k = min(cfg.normal_neighbours, len(P))
    if k < 3:
        return P, np.zeros_like(P)
    _, nn = cKDTree(P).query(P, k)
    Q = P[nn] - P[nn].mean(axis=1, keepdims=True)
    _, vecs = np.linalg.eigh(np.einsum("nki,nkj->nij", Q, Q))
    N = vecs[:, :, 0]
    flip = np.sum(N * (frame.T_base_cam.translation - P), axis=1) < 0
    N[flip] *= -1.0
    return P, N


def pair_offset(Pi, Ni, Pj, Nj, tree_j=None) -> tuple[np.ndarray, int]:
    """Translation (m) that moves cloud i onto cloud j, in the directions their surfaces constrain."""
    from scipy.spatial import cKDTree

    tree_j = tree_j or cKDTree(Pj)
    t = np.zeros(3)
    n_corr = 0
    for radius in SEARCH_RADII_M:
        d, nn = tree_j.query(Pi + t, distance_upper_bound=radius)
        ok = np.isfinite(d)
        idx = nn[ok]
        agree = np.sum(Ni[ok] * Nj[idx], axis=1) > NORMAL_AGREEMENT
        P, Q, n = Pi[ok][agree] + t, Pj[idx[agree]], Nj[idx[agree]]
        n_corr = len(P)
        if n_corr < MIN_CORRESPONDENCES:
            return t, n_corr
        r = np.sum((P - Q) * n, axis=1)
        w = 1.0 / np.maximum(np.abs(r), 1e-3)  # iteratively reweighted: an L1-like fit, robust to outliers
        A = (n * w[:, None]).T @ n
        b = -(n * w[:, None]).T @ r
        ev, V = np.linalg.eigh(A)
        keep = ev >= MIN_CONSTRAINT_SHARE * ev.max()
        t = t + V[:, keep] @ ((V[:, keep].T @ b) / ev[keep])
    return t, n_corr


def check_consistency(frames: list[RGBDFrame], views: list[CheckView], target,
                      cfg: HandEyeCheckConfig | None = None) -> HandEyeCheckResult:
    """Score how well the views' clouds agree (see the module docstring)."""
    from scipy.spatial import cKDTree

    cfg = cfg or HandEyeCheckConfig()
    if len(frames) != len(views):
        raise ValueError(f"{len(frames)} frames for {len(views)} views")
    clouds = [view_cloud(f, target, cfg) for f in frames]
    trees = [cKDTree(P) if len(P) else None for P, _ in clouds]
    pairs: list[PairOffset] = []
    for i in range(len(frames)):
        for j in range(i + 1, len(frames)):
            (Pi, Ni), (Pj, Nj) = clouds[i], clouds[j]
            if len(Pi) < MIN_CORRESPONDENCES or len(Pj) < MIN_CORRESPONDENCES:
                continue
            t, n = pair_offset(Pi, Ni, Pj, Nj, trees[j])
            if n < MIN_CORRESPONDENCES:
                continue
            roll_pair = views[i].position == views[j].position
            pairs.append(PairOffset(i, j, float(np.linalg.norm(t) * 1e3), (t * 1e3).round(3).tolist(), n, roll_pair))
    roll = [p.offset_mm for p in pairs if p.roll_pair]
    if not roll:
        raise RoboSegError("hand-eye check: no pair of roll-flipped views overlaps enough (is there an object and "
                           "depth at the target?)")
    cross = [p.offset_mm for p in pairs if not p.roll_pair]
    score = float(max(roll))
    result = HandEyeCheckResult(score <= cfg.threshold_mm, score, cfg.threshold_mm, len(frames), pairs,
                                float(np.percentile(cross, 75)) if cross else None)
    log.info("hand-eye check: %s", result.message())
    return result


def run_check(arm, camera, model, target, cfg: HandEyeCheckConfig | None = None) -> HandEyeCheckResult:
    """Plan the views around ``target`` (m, base frame), take them with ``arm`` / ``camera``, score them."""
    cfg = cfg or HandEyeCheckConfig()
    views = plan_check_views(model, target, cfg, arm.joint_positions())
    frames = collect_views(arm, camera, views, model.cfg, cfg)
    return check_consistency(frames, views, target, cfg)
