"""Execute a planned scan on any Arm + Camera: follow the viewpoint trajectory and stream frames.

In the twin, the arm's ``execute`` steps physics and calls back every control period; frames are taken at the
scan's frame rate in simulated time, so a scan is reproducible from its seed and independent of wall-clock speed.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from roboseg.camera.frame import RGBDFrame
from roboseg.interfaces.arm import Arm, JointTrajectory
from roboseg.interfaces.camera import Camera
from roboseg.motion.trajectory import plan_trajectory
from roboseg.robot.model import RobotModel
from roboseg.scan.config import ScanConfig
from roboseg.scan.viewpoints import Viewpoint, plan_viewpoints

log = logging.getLogger(__name__)

PROGRESS_LOG_PERIOD_S = 2.0  # wall-clock seconds between progress lines


@dataclass
class ScanPlan:
    views: list[Viewpoint]
    trajectory: JointTrajectory
    target: np.ndarray

    @property
    def duration_s(self) -> float:
        return self.trajectory.duration


@dataclass
class ScanStats:
    frames: int = 0
    duration_s: float = 0.0
    wall_time_s: float = 0.0
    completed: bool = False
    frame_times: list[float] = field(default_factory=list)


def plan_scan(robot: RobotModel, target: np.ndarray, cfg: ScanConfig, q_start: np.ndarray,
              rng: np.random.Generator | None = None, *, return_to_start: bool = False) -> ScanPlan:
    """Viewpoints around ``target`` (m, base frame) and the Ruckig trajectory through them from ``q_start``."""
    views = plan_viewpoints(robot, target, cfg, q_start, rng)
    waypoints = [np.asarray(q_start, float)] + [v.q for v in views]
    if return_to_start:
        waypoints.append(np.asarray(q_start, float))
    traj = plan_trajectory(waypoints, robot.cfg, speed_scale=cfg.speed_scale)
    log.info("scan plan: %d views, %.1f s of motion", len(views), traj.duration)
    return ScanPlan(views, traj, np.asarray(target, float))


def execute_scan(arm: Arm, camera: Camera, plan: ScanPlan, fps: float,
                 on_frame: Callable[[RGBDFrame], None]) -> ScanStats:
    """Follow ``plan`` and hand every frame (taken at ``fps`` of the arm's clock) to ``on_frame``."""
    stats = ScanStats()
    period = 1.0 / fps
    t_start = arm.time()
    next_t = [t_start]
    wall0 = time.perf_counter()
    last_log = [wall0]

    def grab(_t_traj: float) -> None:
        now = arm.time()
        if now + 1e-9 < next_t[0]:
            return
        frame = camera.read()
        if frame is None:
            return
        frame.index = stats.frames
        stats.frames += 1
        stats.frame_times.append(now - t_start)
        next_t[0] += period
        on_frame(frame)
        if time.perf_counter() - last_log[0] > PROGRESS_LOG_PERIOD_S:
            last_log[0] = time.perf_counter()
            log.info("scan: %.1f / %.1f s simulated, %d frames", now - t_start, plan.duration_s, stats.frames)

    stats.completed = bool(arm.execute(plan.trajectory, on_step=grab))
    stats.duration_s = arm.time() - t_start
    stats.wall_time_s = time.perf_counter() - wall0
    log.info("scan %s: %d frames over %.1f s (wall %.1f s)", "done" if stats.completed else "STOPPED",
             stats.frames, stats.duration_s, stats.wall_time_s)
    return stats
