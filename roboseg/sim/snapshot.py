"""Writers for simulated views and ground truth, and the snapshot (one wrist-camera view of the object).

File formats (also used by the scan recorder and the mapper's evaluation):

- ``rgb.png``: colour, 8-bit RGB;
- ``depth.npy``: float32 (H, W) metres, 0 = invalid;
- ``labels.npy``: int32 (H, W) part index per pixel, -1 = background (table, robot, nothing);
- ``labels.png``: the colour image with the labels blended in and a legend panel under it;
- ``intrinsics.json``: :class:`~roboseg.camera.intrinsics.CameraIntrinsics`;
- ``meta.json``: object, parts in index order, poses as 4x4 matrices (``T_base_cam`` kinematic, ``T_base_cam_true``,
  ``T_base_obj``), joint readings, seed;
- ``gt_surface.ply``: ground-truth surface points in the base frame (float32 x y z, normals) with an int32
  ``part_id`` per point, written with Open3D's tensor point cloud.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roboseg.camera.frame import RGBDFrame
from roboseg.camera.intrinsics import CameraIntrinsics
from roboseg.errors import RoboSegError, UnreachableError
from roboseg.geometry.transforms import Transform, look_at
from roboseg.objects.spec import ObjectSpec

log = logging.getLogger(__name__)

# Ground-truth surface density of a snapshot (points per object).
GT_SURFACE_POINTS = 20000
# Label overlay: weight of the part colour over the image, legend geometry (pixels).
OVERLAY_ALPHA = 0.55
LEGEND_ROW_PX = 22
LEGEND_SWATCH_PX = 14
LEGEND_FONT_SCALE = 0.5
# Part colours (RGB) by part index, cycled: distinct even when parts share a display colour.
PART_PALETTE = ((230, 25, 75), (60, 180, 75), (0, 130, 200), (245, 130, 48), (145, 30, 180), (70, 240, 240),
                (240, 50, 230), (210, 245, 60), (250, 190, 212), (0, 128, 128))
# Snapshot view: elevation above the table and distance limits of the camera from the object centre.
SNAPSHOT_ELEVATION_DEG = 55.0
SNAPSHOT_DISTANCE_RANGE_M = (0.32, 0.60)
SNAPSHOT_FIT_MARGIN = 1.25  # the object's bounding sphere takes 1/margin of the vertical half field of view
SNAPSHOT_ROLLS_DEG = (0.0, 90.0, -90.0, 180.0)  # in order of preference: table "down" in the image first
SNAPSHOT_LINK_CLEARANCE_M = 0.05
SNAPSHOT_AZIMUTH_OFFSETS_DEG = (0.0, 45.0, -45.0, 90.0, -90.0)
PLY_PART_ATTRIBUTE = "part_id"


def part_colour(index: int) -> tuple[int, int, int]:
    return PART_PALETTE[index % len(PART_PALETTE)]


# --- image / array writers ------------------------------------------------------------------------------------
def write_rgb_png(path: str | Path, colour: np.ndarray) -> None:
    import cv2

    if colour.dtype != np.uint8 or colour.ndim != 3 or colour.shape[2] != 3:
        raise ValueError(f"colour must be uint8 (H, W, 3), got {colour.dtype} {colour.shape}")
    if not cv2.imwrite(str(path), np.ascontiguousarray(colour[:, :, ::-1])):
        raise RoboSegError(f"could not write {path}")


def write_depth_npy(path: str | Path, depth: np.ndarray) -> None:
    """float32 metres, 0 = invalid (NaN/inf become 0)."""
    d = np.nan_to_num(np.asarray(depth, dtype=np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    d[d < 0] = 0.0
    np.save(path, d)


def write_labels_npy(path: str | Path, labels: np.ndarray) -> None:
    np.save(path, np.asarray(labels, dtype=np.int32))


def label_overlay(colour: np.ndarray, labels: np.ndarray, part_names: list[str]) -> np.ndarray:
    """RGB uint8 image: ``colour`` with each part's pixels tinted, and a legend panel (index, name, pixels) below."""
    import cv2

    img = colour.astype(np.float32).copy()
    for i in range(len(part_names)):
        m = labels == i
        if m.any():
            img[m] = (1 - OVERLAY_ALPHA) * img[m] + OVERLAY_ALPHA * np.array(part_colour(i), dtype=np.float32)
    img = img.astype(np.uint8)
    # outline parts so neighbouring parts stay distinguishable
    for i in range(len(part_names)):
        m = (labels == i).astype(np.uint8)
        if m.any():
            contours, _ = cv2.findContours(m, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            cv2.drawContours(img, contours, -1, part_colour(i), 1)
    h, w = img.shape[:2]
    panel = np.full((LEGEND_ROW_PX * (len(part_names) + 1), w, 3), 255, dtype=np.uint8)
    cv2.putText(panel, "ground-truth part labels", (6, LEGEND_ROW_PX - 7),
                cv2.FONT_HERSHEY_SIMPLEX, LEGEND_FONT_SCALE, (0, 0, 0), 1, cv2.LINE_AA)
    for i, name in enumerate(part_names):
        y0 = LEGEND_ROW_PX * (i + 1)
        cv2.rectangle(panel, (6, y0 + 4), (6 + LEGEND_SWATCH_PX, y0 + 4 + LEGEND_SWATCH_PX), part_colour(i), -1)
        n_px = int(np.count_nonzero(labels == i))
        cv2.putText(panel, f"{i}: {name}  ({n_px} px)", (12 + LEGEND_SWATCH_PX, y0 + 16), cv2.FONT_HERSHEY_SIMPLEX,
                    LEGEND_FONT_SCALE, (0, 0, 0), 1, cv2.LINE_AA)
    return np.vstack([img, panel])


def write_labels_png(path: str | Path, colour: np.ndarray, labels: np.ndarray, part_names: list[str]) -> None:
    write_rgb_png(path, label_overlay(colour, labels, part_names))


def write_intrinsics_json(path: str | Path, intrinsics: CameraIntrinsics) -> None:
    intrinsics.save(path)


def parts_table(spec: ObjectSpec) -> list[dict]:
    """The object's parts in index order, as JSON-ready dicts."""
    return [{"index": i, "name": p.name, "mass_kg": p.mass_kg, "friction": p.friction, "graspable": p.graspable,
             "pieces": len(p.pieces)} for i, p in enumerate(spec.parts)]


def write_json(path: str | Path, data: dict) -> None:
    Path(path).write_text(json.dumps(data, indent=2))


# --- ground-truth surface --------------------------------------------------------------------------------------
def gt_surface_points(spec: ObjectSpec, T_base_obj: Transform, n_points: int = GT_SURFACE_POINTS,
                      rng: np.random.Generator | int | None = 0):
    """Ground-truth surface sample of ``spec`` in the base frame (a ``roboseg.objects.SurfaceSample``)."""
    from roboseg.objects import sample_surface

    return sample_surface(spec, n_points, rng).transformed(T_base_obj.renamed(child="obj"))


def write_gt_surface_ply(path: str | Path, points: np.ndarray, part_ids: np.ndarray,
                         normals: np.ndarray | None = None) -> None:
    """Points (N, 3) m with an integer ``part_id`` per point (and optional normals) as a binary PLY."""
    import open3d as o3d

    points = np.asarray(points, dtype=np.float32)
    part_ids = np.asarray(part_ids, dtype=np.int32).reshape(-1, 1)
    if points.ndim != 2 or points.shape[1] != 3 or len(part_ids) != len(points):
        raise ValueError(f"need points (N, 3) and N part ids, got {points.shape} and {part_ids.shape}")
    pc = o3d.t.geometry.PointCloud()
    pc.point.positions = o3d.core.Tensor(points)
    if normals is not None:
        pc.point.normals = o3d.core.Tensor(np.asarray(normals, dtype=np.float32))
    pc.point[PLY_PART_ATTRIBUTE] = o3d.core.Tensor(part_ids)
    if not o3d.t.io.write_point_cloud(str(path), pc, write_ascii=False):
        raise RoboSegError(f"Open3D could not write {path}")
    back = read_gt_surface_ply(path)  # a PLY without the property would silently lose the ground truth
    if len(back[0]) != len(points):
        raise RoboSegError(f"{path} reads back with {len(back[0])} of {len(points)} points")


def read_gt_surface_ply(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(points (N, 3) float64 m, part_ids (N,) int) from a ground-truth PLY."""
    import open3d as o3d

    pc = o3d.t.io.read_point_cloud(str(path))
    if PLY_PART_ATTRIBUTE not in pc.point:
        raise RoboSegError(f"{path} has no {PLY_PART_ATTRIBUTE!r} vertex property; it is not a ground-truth surface")
    return pc.point.positions.numpy().astype(np.float64), pc.point[PLY_PART_ATTRIBUTE].numpy().reshape(-1).astype(int)


# --- the snapshot view -----------------------------------------------------------------------------------------
def snapshot_camera_poses(spec: ObjectSpec, T_base_obj: Transform, intrinsics: CameraIntrinsics,
                          *, elevation_deg: float = SNAPSHOT_ELEVATION_DEG) -> tuple[list[Transform], np.ndarray]:
    """Candidate camera poses looking at the object centre, far enough to see it whole, in order of preference:
    from the robot's side first, then at growing azimuth offsets (``SNAPSHOT_AZIMUTH_OFFSETS_DEG``).

    Returns ``([T_base_cam, ...], target (3,) m)``.
    """
    from roboseg.objects import bounds

    b = bounds(spec)
    centre_obj = b.mean(axis=0)
    radius = 0.5 * float(np.linalg.norm(b[1] - b[0]))
    target = T_base_obj.apply(centre_obj)
    half_fov = math.atan(intrinsics.height / (2.0 * intrinsics.fy))
    dist = float(np.clip(SNAPSHOT_FIT_MARGIN * radius / math.sin(half_fov), *SNAPSHOT_DISTANCE_RANGE_M))
    az0 = math.atan2(-target[1], -target[0])  # from the object towards the robot base
    el = math.radians(elevation_deg)
    poses = []
    for off in SNAPSHOT_AZIMUTH_OFFSETS_DEG:
        az = az0 + math.radians(off)
        eye = target + dist * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
        poses.append(look_at(eye, target, parent="base", child="cam"))
    return poses, target


def snapshot_joint_configuration(robot_model, poses: list[Transform], q_start=None) -> tuple[np.ndarray, Transform]:
    """Arm joints (6,) rad that put the camera at one of ``poses`` with the links clear of the table, nearest to
    ``q_start``; returns ``(q, T_base_cam)``.

    The roll about the optical axis is free: rolls are tried in the order of ``SNAPSHOT_ROLLS_DEG`` (an upright
    image first) and, for each roll, the poses in order. Raises ``UnreachableError`` when none is reachable."""
    from roboseg.scan.viewpoints import clear_of_table

    q_ref = robot_model.home_q if q_start is None else np.asarray(q_start, dtype=np.float64)
    last: UnreachableError | None = None
    for roll in SNAPSHOT_ROLLS_DEG:
        for T_base_cam in poses:
            T = T_base_cam @ Transform.from_rotvec([0.0, 0.0, math.radians(roll)], parent="cam", child="cam")
            try:
                res = robot_model.ik(T, frame=robot_model.CAMERA, q_current=q_ref, n_random_seeds=6,
                                     accept=lambda q: clear_of_table(robot_model, q, SNAPSHOT_LINK_CLEARANCE_M))
            except UnreachableError as exc:
                last = exc
                continue
            return res.q, T
    raise last


@dataclass
class Snapshot:
    frame: RGBDFrame
    spec: ObjectSpec
    T_base_obj: Transform
    seed: int
    q: np.ndarray


def take_snapshot(spec: ObjectSpec, *, seed: int = 0, sim=None, robot=None, camera=None,
                  T_base_obj: Transform | None = None) -> Snapshot:
    """Place ``spec`` on the table (random placement from ``seed`` unless given), move the arm to a view of it and
    take one frame through ``SimCamera`` (noisy depth, kinematic pose with the seeded pose error)."""
    from roboseg.objects.placement import random_placement
    from roboseg.robot.model import RobotModel
    from roboseg.sim.devices import make_sim_devices
    from roboseg.sim.twin import DigitalTwin

    if T_base_obj is None:
        T_base_obj = random_placement(spec, np.random.default_rng(seed))
    twin = DigitalTwin(sim, robot, spec, T_base_obj, camera=camera)
    try:
        model = RobotModel(twin.robot_cfg)
        poses, _ = snapshot_camera_poses(spec, twin.object_pose(), twin.intrinsics)
        q, _ = snapshot_joint_configuration(model, poses, twin.robot_cfg.home_q)
        twin.set_arm_state(q)
        with make_sim_devices(twin, seed=seed) as dev:
            frame = dev.camera.read()
            frame.meta["hand_eye_error_m_rad"] = list(dev.pose_error.hand_eye_error)
        return Snapshot(frame, spec, twin.object_pose(), seed, q)
    finally:
        twin.close()


def write_snapshot(out_dir: str | Path, snap: Snapshot, *, gt_points: int = GT_SURFACE_POINTS) -> dict[str, Path]:
    """Write a snapshot folder (see the module doc); returns the written paths by role."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    f = snap.frame
    paths = {k: out / v for k, v in (("rgb", "rgb.png"), ("depth", "depth.npy"), ("labels", "labels.npy"),
                                     ("labels_png", "labels.png"), ("intrinsics", "intrinsics.json"),
                                     ("meta", "meta.json"), ("gt_surface", "gt_surface.ply"))}
    write_rgb_png(paths["rgb"], f.colour)
    write_depth_npy(paths["depth"], f.depth)
    labels = f.labels if f.labels is not None else np.full(f.depth.shape, -1, dtype=np.int32)
    write_labels_npy(paths["labels"], labels)
    write_labels_png(paths["labels_png"], f.colour, labels, snap.spec.part_names)
    write_intrinsics_json(paths["intrinsics"], f.intrinsics)
    gt = gt_surface_points(snap.spec, snap.T_base_obj, gt_points, rng=snap.seed)
    write_gt_surface_ply(paths["gt_surface"], gt.points, gt.part_index, gt.normals)
    write_json(paths["meta"], {
        "object": snap.spec.name, "source": snap.spec.source, "seed": snap.seed, "simulated": True,
        "part_names": snap.spec.part_names, "parts": parts_table(snap.spec),
        "T_base_cam": f.T_base_cam.to_list(),
        "T_base_cam_true": f.T_base_cam_true.to_list() if f.T_base_cam_true is not None else None,
        "T_base_obj": snap.T_base_obj.to_list(),
        "joint_positions": f.joint_positions.tolist(), "q_true": np.asarray(snap.q).tolist(),
        "timestamp": f.timestamp, "valid_depth_fraction": f.valid_depth_fraction,
        "label_pixels": {str(i): int(np.count_nonzero(labels == i)) for i in range(len(snap.spec.parts))},
        "gt_surface_points": len(gt), "frame_meta": f.meta,
    })
    log.info("snapshot of %s (seed %d) written to %s", snap.spec.name, snap.seed, out)
    return paths
