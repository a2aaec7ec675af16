"""A simulated scan in the digital twin: place the object, plan viewpoints, move the arm, stream frames.

Frames are taken at the scan's frame rate in simulated time while the servoed arm follows the Ruckig trajectory;
they can be handed to a callback (the mapper), kept in memory, and/or recorded to a folder that replays through
:class:`roboseg.scan.recording.RecordedCamera`. The same seed gives the same scan.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from roboseg.camera.frame import RGBDFrame
from roboseg.geometry.transforms import Transform
from roboseg.objects.spec import ObjectSpec
from roboseg.robot.config import RobotConfig
from roboseg.robot.model import RobotModel
from roboseg.scan.config import ScanConfig
from roboseg.scan.recording import ScanRecorder
from roboseg.scan.runner import ScanPlan, ScanStats, execute_scan, plan_scan
from roboseg.sim.config import CameraConfig, SimConfig

log = logging.getLogger(__name__)

# Independent random streams derived from the run seed (placement, IK seeds).
PLACEMENT_STREAM = 11
PLANNING_STREAM = 12
GT_SURFACE_POINTS_PER_SCAN = 30000


@dataclass
class SimScanResult:
    spec: ObjectSpec
    seed: int
    T_base_obj: Transform
    plan: ScanPlan
    stats: ScanStats
    hand_eye_error: tuple[float, float]
    frames: list[RGBDFrame] = field(default_factory=list)
    recording_dir: Path | None = None


def object_centre(spec: ObjectSpec, T_base_obj: Transform) -> np.ndarray:
    """Centre of the object's bounding box in the base frame (m): what the scan looks at."""
    from roboseg.objects import bounds

    return T_base_obj.apply(bounds(spec).mean(axis=0))


def placement_for_seed(spec: ObjectSpec, seed: int) -> Transform:
    from roboseg.objects.placement import random_placement

    return random_placement(spec, np.random.default_rng([seed, PLACEMENT_STREAM]))


def run_sim_scan(spec: ObjectSpec, *, seed: int = 0, sim: SimConfig | None = None, robot: RobotConfig | None = None,
                 camera: CameraConfig | None = None, scan: ScanConfig | None = None,
                 T_base_obj: Transform | None = None, record_to: str | Path | None = None,
                 keep_frames: bool = False, on_frame: Callable[[RGBDFrame], None] | None = None) -> SimScanResult:
    """Scan ``spec`` in a fresh twin. Returns the plan, statistics and (optionally) the frames."""
    from roboseg.sim.devices import make_sim_devices
    from roboseg.sim.snapshot import gt_surface_points, parts_table, write_gt_surface_ply
    from roboseg.sim.twin import DigitalTwin

    scan = scan or ScanConfig()
    robot = robot or RobotConfig()
    if T_base_obj is None:
        T_base_obj = placement_for_seed(spec, seed)
    log.info("simulated scan of %s (seed %d): the digital twin stands in for the robot and camera", spec.name, seed)
    twin = DigitalTwin(sim, robot, spec, T_base_obj, camera=camera)
    try:
        T_settled = twin.object_pose()
        model = RobotModel(twin.robot_cfg)
        target = object_centre(spec, T_settled)
        plan = plan_scan(model, target, scan, twin.joint_positions(), np.random.default_rng([seed, PLANNING_STREAM]))
        frames: list[RGBDFrame] = []
        recorder = None
        if record_to is not None:
            recorder = ScanRecorder(record_to, twin.intrinsics, {
                "object": spec.name, "object_source": spec.source, "seed": seed, "source": "sim",
                "simulated": True, "fps": scan.fps, "part_names": spec.part_names, "parts": parts_table(spec),
                "T_base_obj": T_settled.to_list(), "target_m": target.tolist(),
                "views": [{"q": v.q.tolist(), "T_base_cam": v.T_base_cam.to_list()} for v in plan.views],
            })

        def handle(frame: RGBDFrame) -> None:
            if recorder is not None:
                recorder.write(frame)
            if keep_frames:
                frames.append(frame)
            if on_frame is not None:
                on_frame(frame)

        with make_sim_devices(twin, seed=seed, camera=camera) as dev:
            stats = execute_scan(dev.arm, dev.camera, plan, scan.fps, handle)
            he_err = tuple(float(v) for v in dev.pose_error.hand_eye_error)
        if recorder is not None:
            recorder.close({"frames_completed": stats.completed, "duration_s": stats.duration_s,
                            "hand_eye_error_m_rad": list(he_err)})
            gt = gt_surface_points(spec, T_settled, GT_SURFACE_POINTS_PER_SCAN, rng=seed)
            write_gt_surface_ply(Path(record_to) / "gt_surface.ply", gt.points, gt.part_index, gt.normals)
        return SimScanResult(spec, seed, T_settled, plan, stats, he_err, frames,
                             Path(record_to) if record_to is not None else None)
    finally:
        twin.close()
