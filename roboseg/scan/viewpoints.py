"""Scan viewpoints on a spherical cap around the object, solved with IK and ordered for short joint travel.

Views are spread over ``rings`` elevation rings and an azimuth span centred on the direction from the object
towards the robot base (views behind the object are the hardest to reach). Each view looks at the object centre;
the roll about the optical axis is free, so several rolls are tried and the IK solution nearest to the previous
view wins. Consecutive views follow a serpentine order (ring by ring, alternating azimuth direction).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from roboseg.cell import TABLE_TOP_Z_M
from roboseg.errors import UnreachableError, ViewpointPlanningError
from roboseg.geometry.transforms import Transform, look_at
from roboseg.robot.model import RobotModel
from roboseg.scan.config import ScanConfig

log = logging.getLogger(__name__)

# Joint frames whose origins must stay above the table (the wrist and forearm are what hits it first).
CLEARANCE_FRAMES = ("forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link", "tool0", "tcp", "cam")


@dataclass
class Viewpoint:
    T_base_cam: Transform
    q: np.ndarray
    elevation_rad: float
    azimuth_rad: float
    distance_m: float


def cap_viewpoints(target: np.ndarray, cfg: ScanConfig, *, toward_xy: np.ndarray | None = None) -> list[tuple]:
    """Camera poses ``(T_base_cam, elevation, azimuth, distance)`` in serpentine order, looking at ``target``."""
    target = np.asarray(target, dtype=np.float64)
    toward = np.asarray(toward_xy if toward_xy is not None else (0.0, 0.0), dtype=np.float64) - target[:2]
    az0 = math.atan2(toward[1], toward[0])
    elevations = np.radians(np.linspace(cfg.elevation_min_deg, cfg.elevation_max_deg, cfg.rings))
    distances = np.linspace(cfg.distance_max_m, cfg.distance_min_m, cfg.rings)
    per_ring = np.full(cfg.rings, cfg.n_views // cfg.rings)
    per_ring[: cfg.n_views % cfg.rings] += 1
    span = math.radians(cfg.azimuth_span_deg)
    poses = []
    for r, (el, dist, n) in enumerate(zip(elevations, distances, per_ring)):
        if n == 0:
            continue
        full_circle = cfg.azimuth_span_deg >= 359.0
        offsets = (np.linspace(-span / 2, span / 2, n, endpoint=not full_circle) if n > 1 else np.zeros(1))
        if r % 2 == 1:
            offsets = offsets[::-1]
        for off in offsets:
            az = az0 + off
            eye = target + dist * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
            poses.append((look_at(eye, target), float(el), float(az), float(dist)))
    return poses


def _roll(T: Transform, roll_rad: float) -> Transform:
    return T @ Transform.from_rotvec([0.0, 0.0, roll_rad], parent=T.child, child=T.child)


def clear_of_table(robot: RobotModel, q: np.ndarray, clearance_m: float) -> bool:
    """True when the wrist/forearm/camera frame origins are at least ``clearance_m`` above the table top."""
    return all(robot.fk(q, f).translation[2] >= TABLE_TOP_Z_M + clearance_m
               for f in CLEARANCE_FRAMES if robot.model.existFrame(f))


def plan_viewpoints(robot: RobotModel, target: np.ndarray, cfg: ScanConfig, q_start: np.ndarray,
                    rng: np.random.Generator | None = None) -> list[Viewpoint]:
    """Reachable viewpoints with their joint configurations, in execution order.

    Raises ``ViewpointPlanningError`` when fewer than ``cfg.min_reachable_fraction`` of the views can be reached.
    """
    poses = cap_viewpoints(target, cfg)
    rng = rng or np.random.default_rng(0)
    q_prev = np.asarray(q_start, dtype=np.float64)
    views: list[Viewpoint] = []
    failures: list[str] = []
    accept = lambda q: clear_of_table(robot, q, cfg.link_clearance_m)  # noqa: E731
    for T, el, az, dist in poses:
        best: tuple[float, np.ndarray, Transform] | None = None
        last_err: UnreachableError | None = None
        for roll in cfg.camera_rolls_deg:
            T_roll = _roll(T, math.radians(roll))
            try:
                res = robot.ik(T_roll, frame=RobotModel.CAMERA, q_current=q_prev, rng=rng, accept=accept,
                               n_random_seeds=8)
            except UnreachableError as exc:
                last_err = exc
                continue
            travel = float(np.max(np.abs(res.q - q_prev)))
            if best is None or travel < best[0]:
                best = (travel, res.q, T_roll)
        if best is None:
            failures.append(f"elevation {math.degrees(el):.0f}° azimuth {math.degrees(az):.0f}° "
                            f"distance {dist:.2f} m ({last_err})")
            continue
        views.append(Viewpoint(best[2], best[1], el, az, dist))
        q_prev = best[1]
    need = math.ceil(cfg.min_reachable_fraction * len(poses))
    for f in failures:
        log.warning("scan viewpoint unreachable: %s", f)
    if len(views) < need:
        raise ViewpointPlanningError(
            f"only {len(views)} of {len(poses)} scan viewpoints around {np.round(target, 3).tolist()} m are "
            f"reachable (need {need}); move the object closer to the robot or narrow scan.elevation / "
            f"scan.distance ranges. Unreachable: " + "; ".join(failures[:3]))
    log.info("planned %d/%d scan viewpoints around %s m", len(views), len(poses), np.round(target, 3).tolist())
    return views
