"""Collision checking of the UR5 + gripper + wrist camera against the table, the scanned scene and itself.

Geometry (Pinocchio ``GeometryModel``, coal/hpp-fcl underneath):

- robot links: the URDF's collision meshes (example-robot-data), replaced by their convex hulls (qhull), which is
  conservative and makes every query a GJK/EPA on convex shapes;
- tool: boxes for the gripper palm, the two fingers (pad + finger link, placed at the current opening) and the
  camera housing at the hand-eye pose, dimensions from :class:`GripperGeometryConfig` (Robotiq 2F-85 class,
  identical to the twin's gripper);
- the table: a half-space below the table top (conservative: the arm may not reach below the table edge either);
- the scene: the reconstructed cloud (base frame) as a ``coal.OcTree`` for the links, and as the raw points for
  the tool boxes. Points are tested against the tool boxes directly (KD-tree ball query + exact point-in-box), so
  that points *between the fingers* can be allowed: the object being grasped must not count as a collision.

Self-collision: every pair of bodies except those on the same or on adjacent joints (which touch by
construction); pairs still overlapping at the home configuration are disabled with a warning.

Frames: queries take joint angles (rad) and openings (m); scene points are in the UR ``base`` frame, which the
checker maps into the URDF root (``base_link``, 180° about z from ``base``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
from pydantic import Field

from roboseg.cell import TABLE_TOP_Z_M
from roboseg.config_base import Section
from roboseg.geometry.transforms import Transform
from roboseg.robot.model import RobotModel

log = logging.getLogger(__name__)

TABLE = "table"
SCENE = "scene"
PALM = "gripper_palm"
FINGER_LEFT = "finger_left"
FINGER_RIGHT = "finger_right"
CAMERA = "camera"
TOOL_PARTS = (PALM, FINGER_LEFT, FINGER_RIGHT, CAMERA)
# Links that are bolted to the table: they touch it by construction.
MOUNTED_LINKS = ("base_link", "shoulder_link")
# The URDF's placeholder end-effector cube; the gripper model replaces it.
IGNORED_GEOMETRIES = ("ee_link",)
# With distances requested, scene points this far beyond the tool's bounding sphere are considered too [m].
DISTANCE_SEARCH_M = 0.05


class GripperGeometryConfig(Section):
    """Collision boxes of a Robotiq 2F-85 class gripper, in the TCP frame (z = approach, x = closing direction).

    The TCP (robot.tcp_offset) is at the centre of the finger pads. The palm fills the space from the flange to
    the finger roots. Defaults equal the digital twin's gripper (``roboseg.sim.scene``).
    """

    max_opening_m: float = Field(0.085, gt=0, description="largest finger opening (stroke) [m]")
    pad_thickness_m: float = Field(0.006, gt=0, description="pad thickness along the closing axis [m]")
    pad_width_m: float = Field(0.022, gt=0, description="pad / finger extent across the closing axis (TCP y) [m]")
    pad_length_m: float = Field(0.036, gt=0, description="pad length along the approach, centred on the TCP [m]")
    finger_thickness_m: float = Field(0.010, gt=0, description="finger link thickness behind the pad [m]")
    finger_length_m: float = Field(0.060, gt=0, description="how far a finger sticks out of the palm [m]")
    palm_half_x_m: float = Field(0.0605, gt=0, description="palm half-extent along the closing axis [m]")
    palm_half_y_m: float = Field(0.033, gt=0, description="palm half-extent across the closing axis [m]")
    camera_half_m: tuple[float, float, float] = Field(
        (0.045, 0.0125, 0.0125), description="camera housing half-extents in the optical frame (x, y, z) [m]")
    camera_behind_m: float = Field(0.002, ge=0, description="gap between the optical centre and the housing [m]")

    @property
    def tip_z_m(self) -> float:
        """Fingertip position along the TCP z axis [m]."""
        return self.pad_length_m / 2.0

    @property
    def finger_root_z_m(self) -> float:
        """Where the fingers leave the palm, along the TCP z axis [m]."""
        return self.tip_z_m - self.finger_length_m


class CollisionConfig(Section):
    """Collision-checking margins and scene representation."""

    environment_margin_m: float = Field(0.005, ge=0, description="clearance required to the table and scene [m]")
    self_margin_m: float = Field(0.0, ge=0, description="clearance required between robot bodies [m]")
    scene_voxel_m: float = Field(0.005, gt=0, description="octree leaf size of the scene cloud (links) [m]")
    table_z_m: float = Field(TABLE_TOP_Z_M, description="table-top height in the base frame [m]")
    table_band_m: float = Field(0.008, ge=0, description="scene points below table top + this are the table "
                                                         "(already modelled as a half-space) and dropped [m]")
    grasp_contact_tolerance_m: float = Field(
        0.003, ge=0, description="with the object allowed between the fingers, its points may lie this far inside "
                                 "the pad faces (contact + depth noise) [m]")
    check_self: bool = Field(True, description="check self-collision between robot bodies")
    gripper: GripperGeometryConfig = Field(default_factory=GripperGeometryConfig,
                                           description="gripper and camera collision boxes")


@dataclass
class CollisionReport:
    """Result of one configuration check.

    pairs: colliding (body, body) names; min_distance: smallest clearance over the checked pairs (m, negative =
    penetration; None when distances were not requested).
    """

    colliding: bool
    pairs: list[tuple[str, str]] = field(default_factory=list)
    min_distance: float | None = None

    def describe(self) -> str:
        if not self.colliding:
            return "collision-free" + ("" if self.min_distance is None else f" ({self.min_distance * 1e3:.1f} mm)")
        return "collision: " + ", ".join(f"{a} with {b}" for a, b in self.pairs)

    @property
    def bodies(self) -> set[str]:
        return {n for p in self.pairs for n in p}


def _box_offsets(g: GripperGeometryConfig, opening_m: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Tool boxes (centre in the TCP frame, half-extents) for the palm and fingers at ``opening_m``."""
    half_open = float(np.clip(opening_m, 0.0, g.max_opening_m)) / 2.0
    tip, root = g.tip_z_m, g.finger_root_z_m
    finger_half = np.array([(g.pad_thickness_m + g.finger_thickness_m) / 2.0, g.pad_width_m / 2.0,
                            (tip - root) / 2.0])
    fx = half_open + finger_half[0]
    return {
        FINGER_LEFT: (np.array([fx, 0.0, (tip + root) / 2.0]), finger_half),
        FINGER_RIGHT: (np.array([-fx, 0.0, (tip + root) / 2.0]), finger_half),
    }


class CollisionChecker:
    """Robot + gripper collision queries at joint configurations (rad) and finger openings (m)."""

    def __init__(self, model: RobotModel, cfg: CollisionConfig | None = None):
        import coal
        import pinocchio as pin

        from roboseg.robot.description import share_dir

        self._pin, self._coal = pin, coal
        self.robot = model
        self.cfg = cfg or CollisionConfig()
        self.gripper = self.cfg.gripper
        self.model = model.model
        self.data = self.model.createData()
        gm = pin.buildGeomFromUrdf(self.model, model.urdf_path, pin.GeometryType.COLLISION,
                                   package_dirs=[str(share_dir())])
        self.geom = pin.GeometryModel()
        for obj in gm.geometryObjects:
            link = obj.name.rsplit("_", 1)[0]
            if link in IGNORED_GEOMETRIES:
                continue
            geometry = obj.geometry
            if isinstance(geometry, coal.BVHModelBase):
                geometry.buildConvexRepresentation(True)  # qhull convex hull of the mesh
                geometry = geometry.convex
            self.geom.addGeometryObject(pin.GeometryObject(link, obj.parentJoint, obj.parentFrame, obj.placement,
                                                           geometry))
        self.link_names = [o.name for o in self.geom.geometryObjects]
        # root (base_link) <- base: static things given in the base frame are mapped with this
        pin.framesForwardKinematics(self.model, self.data, pin.neutral(self.model))
        self._M_root_base = self.data.oMf[self.model.getFrameId(model.cfg.base_frame)].copy()
        self._tool_joint = self.model.frames[self.model.getFrameId(model.cfg.flange_frame)].parentJoint
        self._tcp_fid = self.model.getFrameId(RobotModel.TCP)
        M_joint_flange = self.model.frames[self.model.getFrameId(model.cfg.flange_frame)].placement
        self._M_joint_tcp = M_joint_flange * _se3(pin, model.T_flange_tcp)
        self._M_joint_cam = M_joint_flange * _se3(pin, model.T_flange_cam)
        self._add_tool()
        self._table_id = self.geom.addGeometryObject(pin.GeometryObject(
            TABLE, 0, pin.SE3.Identity(), coal.Halfspace(np.array([0.0, 0.0, 1.0]), self.cfg.table_z_m)))
        self._scene_id: int | None = None
        self._layout_cache: dict = {}
        self._scene_points_root: np.ndarray | None = None
        self._scene_tree = None
        self._pairs_static = self._make_pairs()
        self.gdata = pin.GeometryData(self.geom)
        self._apply_margins()
        self._set_opening(self.gripper.max_opening_m)
        self._disable_home_contacts()

    # --- construction ------------------------------------------------------------------------------------
    def _add_tool(self) -> None:
        pin, coal, g = self._pin, self._coal, self.gripper
        palm_len = float(np.linalg.norm(self.robot.T_flange_tcp.translation)) + g.finger_root_z_m
        if palm_len <= 0:
            raise ValueError(f"robot.tcp_offset is shorter than the fingers ({g.finger_length_m} m): no room for "
                             "the gripper palm; fix robot.tcp_offset or motion.collision.gripper")
        self._tool_boxes: dict[str, tuple[np.ndarray, np.ndarray]] = {
            PALM: (np.array([0.0, 0.0, g.finger_root_z_m - palm_len / 2.0]),
                   np.array([g.palm_half_x_m, g.palm_half_y_m, palm_len / 2.0])),
            **_box_offsets(g, g.max_opening_m)}
        self._tool_ids: dict[str, int] = {}
        for name, (centre, half) in self._tool_boxes.items():
            placement = self._M_joint_tcp * pin.SE3(np.eye(3), centre)
            self._tool_ids[name] = self.geom.addGeometryObject(pin.GeometryObject(
                name, self._tool_joint, placement, coal.Box(*(2.0 * half))))
        cam_half = np.asarray(g.camera_half_m)
        self._cam_centre = np.array([0.0, 0.0, -cam_half[2] - g.camera_behind_m])
        self._cam_half = cam_half
        self._tool_ids[CAMERA] = self.geom.addGeometryObject(pin.GeometryObject(
            CAMERA, self._tool_joint, self._M_joint_cam * pin.SE3(np.eye(3), self._cam_centre),
            coal.Box(*(2.0 * cam_half))))
        # camera box expressed in the TCP frame, for the point tests
        M_tcp_cam = self._M_joint_tcp.inverse() * self._M_joint_cam
        self._cam_in_tcp = (M_tcp_cam.rotation.copy(), M_tcp_cam.act(self._cam_centre))

    def _make_pairs(self) -> dict[tuple[int, int], str]:
        """Collision pairs (geometry ids) with their kind: 'self' or 'table'."""
        pin = self._pin
        objs = self.geom.geometryObjects
        robot_ids = [i for i, o in enumerate(objs) if o.name != TABLE]
        pairs: dict[tuple[int, int], str] = {}
        if self.cfg.check_self:
            for a in range(len(robot_ids)):
                for b in range(a + 1, len(robot_ids)):
                    ia, ib = robot_ids[a], robot_ids[b]
                    ja, jb = objs[ia].parentJoint, objs[ib].parentJoint
                    if abs(ja - jb) <= 1:  # same body or adjacent bodies touch at their joint
                        continue
                    pairs[(ia, ib)] = "self"
        for i in robot_ids:
            if objs[i].name not in MOUNTED_LINKS:
                pairs[(i, self._table_id)] = "table"
        for (a, b) in pairs:
            self.geom.addCollisionPair(pin.CollisionPair(a, b))
        return pairs

    def _apply_margins(self) -> None:
        self._pair_index = {}
        for k, cp in enumerate(self.geom.collisionPairs):
            key = (cp.first, cp.second)
            self._pair_index[key] = k
            kind = self._pairs_static.get(key, "scene")
            margin = self.cfg.self_margin_m if kind == "self" else self.cfg.environment_margin_m
            self.gdata.collisionRequests[k].security_margin = margin

    def _disable_home_contacts(self) -> None:
        home = self.robot.home_q
        self._pin.computeCollisions(self.model, self.data, self.geom, self.gdata, home, False)
        objs = self.geom.geometryObjects
        for k, cp in enumerate(self.geom.collisionPairs):
            if self._pairs_static.get((cp.first, cp.second)) == "self" and self.gdata.collisionResults[k].isCollision():
                log.warning("self-collision pair %s / %s overlaps at the home configuration: disabled",
                            objs[cp.first].name, objs[cp.second].name)
                self.gdata.deactivateCollisionPair(k)

    # --- scene ---------------------------------------------------------------------------------------------
    def set_scene(self, points_base: np.ndarray | None) -> int:
        """Use ``points_base`` ((N, 3) m, base frame) as the obstacle cloud; None clears it. Returns points kept.

        Points within ``table_band_m`` of the table top are dropped (the table is already a half-space).
        """
        pin, coal = self._pin, self._coal
        if self._scene_id is not None:
            self.geom.removeGeometryObject(SCENE)  # also removes its collision pairs
            self._scene_id = None
            self._scene_points_root = None
            self._scene_tree = None
        kept = 0
        if points_base is not None:
            pts = np.asarray(points_base, dtype=np.float64)
            if pts.ndim != 2 or pts.shape[1] != 3:
                raise ValueError(f"scene points must be an (N, 3) array in metres (base frame), got {pts.shape}")
            pts = pts[np.all(np.isfinite(pts), axis=1)]
            pts = pts[pts[:, 2] > self.cfg.table_z_m + self.cfg.table_band_m]
            pts = _voxel_thin(pts, self.cfg.scene_voxel_m / 2.0)
            kept = len(pts)
            if kept:
                from scipy.spatial import cKDTree

                root = pts @ self._M_root_base.rotation.T + self._M_root_base.translation
                self._scene_points_root = root
                self._scene_tree = cKDTree(root)
                octree = coal.makeOctree(root, self.cfg.scene_voxel_m)
                self._scene_id = self.geom.addGeometryObject(pin.GeometryObject(SCENE, 0, pin.SE3.Identity(),
                                                                                octree))
                for i, o in enumerate(self.geom.geometryObjects):
                    if o.name not in (TABLE, SCENE) and o.name not in TOOL_PARTS and o.name not in MOUNTED_LINKS:
                        self.geom.addCollisionPair(pin.CollisionPair(i, self._scene_id))
        active = [bool(self.gdata.activeCollisionPairs[k]) for k in range(len(self.gdata.activeCollisionPairs))]
        self.gdata = pin.GeometryData(self.geom)
        for k, cp in enumerate(self.geom.collisionPairs):
            if k < len(active) and (cp.first, cp.second) in self._pairs_static and not active[k]:
                self.gdata.deactivateCollisionPair(k)
        self._apply_margins()
        log.info("collision scene: %d points (octree leaf %.1f mm)", kept, self.cfg.scene_voxel_m * 1e3)
        return kept

    @property
    def has_scene(self) -> bool:
        return self._scene_id is not None

    # --- queries -------------------------------------------------------------------------------------------
    def _set_opening(self, opening_m: float) -> None:
        pin = self._pin
        for name, (centre, _half) in _box_offsets(self.gripper, opening_m).items():
            self.geom.geometryObjects[self._tool_ids[name]].placement = self._M_joint_tcp * pin.SE3(np.eye(3), centre)
        self._opening = float(opening_m)

    def closing_region(self, opening_m: float) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) corners of the box between the fingers, in the TCP frame [m]."""
        g = self.gripper
        half = np.array([float(np.clip(opening_m, 0.0, g.max_opening_m)) / 2.0, g.pad_width_m / 2.0, 0.0])
        return (np.array([-half[0], -half[1], g.finger_root_z_m]), np.array([half[0], half[1], g.tip_z_m]))

    def tool_boxes(self, opening_m: float) -> dict[str, tuple[Transform, np.ndarray]]:
        """Tool collision boxes as (``T_tcp_box``, half-extents m), e.g. for drawing."""
        boxes = {PALM: self._tool_boxes[PALM], **_box_offsets(self.gripper, opening_m)}
        out = {n: (Transform.from_rt(np.eye(3), c, "tcp", n), h) for n, (c, h) in boxes.items()}
        R, c = self._cam_in_tcp
        out[CAMERA] = (Transform.from_rt(R, c, "tcp", CAMERA), self._cam_half.copy())
        return out

    def check(self, q, opening_m: float | None = None, *, allow_object_between_fingers: bool = False,
              with_distance: bool = False) -> CollisionReport:
        """Check configuration ``q`` (6 rad) with the fingers ``opening_m`` apart (default: fully open).

        allow_object_between_fingers: scene points inside the closing region are not obstacles (the object being
        grasped). with_distance: also compute the smallest clearance (slower: distance queries on every pair).
        """
        pin = self._pin
        q = self.robot._check_q(q)
        opening = self.gripper.max_opening_m if opening_m is None else float(opening_m)
        if not 0.0 <= opening <= self.gripper.max_opening_m + 1e-9:
            raise ValueError(f"opening must be within [0, {self.gripper.max_opening_m}] m, got {opening}")
        if opening != self._opening:
            self._set_opening(opening)
        pin.computeCollisions(self.model, self.data, self.geom, self.gdata, q, False)
        objs = self.geom.geometryObjects
        pairs: list[tuple[str, str]] = []
        for k, res in enumerate(self.gdata.collisionResults):
            if self.gdata.activeCollisionPairs[k] and res.isCollision():
                cp = self.geom.collisionPairs[k]
                pairs.append((objs[cp.first].name, objs[cp.second].name))
        scene_clear = np.inf
        if self._scene_tree is not None:
            hits, scene_clear = self._tool_vs_points(opening, allow_object_between_fingers, with_distance)
            pairs += [(name, SCENE) for name in hits]
        min_d = None
        if with_distance:
            pin.computeDistances(self.model, self.data, self.geom, self.gdata, q)
            dists = [r.min_distance for k, r in enumerate(self.gdata.distanceResults)
                     if self.gdata.activeCollisionPairs[k]]
            min_d = float(min(dists + [scene_clear]))
        return CollisionReport(bool(pairs), pairs, min_d)

    def is_free(self, q, opening_m: float | None = None, **kw) -> bool:
        return not self.check(q, opening_m, **kw).colliding

    def _tool_layout(self, opening: float):
        """Tool boxes at ``opening``, cached: names, centres in the TCP frame (5, 3), rotations TCP <- box
        (5, 3, 3), half-extents (5, 3) and bounding-sphere radii (5,)."""
        key = round(opening, 6)
        cached = self._layout_cache.get(key)
        if cached is None:
            boxes = {PALM: self._tool_boxes[PALM], **_box_offsets(self.gripper, opening)}
            names = list(boxes) + [CAMERA]
            R_cam, c_cam = self._cam_in_tcp
            centres = np.array([boxes[n][0] for n in boxes] + [c_cam])
            rots = np.array([np.eye(3)] * len(boxes) + [R_cam])
            halves = np.array([boxes[n][1] for n in boxes] + [self._cam_half])
            cached = self._layout_cache[key] = (names, centres, rots, halves, np.linalg.norm(halves, axis=1))
        return cached

    def _tool_vs_points(self, opening: float, allow_between: bool, with_distance: bool) -> tuple[list[str], float]:
        """Exact point-in-box tests of the tool boxes against nearby scene points (after computeCollisions).

        One KD-tree ball query per box (its bounding sphere + margin) keeps the work proportional to the points
        that can matter, even when the whole object lies near the gripper.
        """
        pin = self._pin
        pin.updateFramePlacement(self.model, self.data, self._tcp_fid)
        M = self.data.oMf[self._tcp_fid]
        R, t = M.rotation, M.translation
        margin = self.cfg.environment_margin_m
        names, centres, rots, halves, radii = self._tool_layout(opening)
        reach = radii + margin + (DISTANCE_SEARCH_M if with_distance else 0.0)
        found = self._scene_tree.query_ball_point(centres @ R.T + t, reach, return_sorted=False)
        if allow_between:
            lo, hi = self.closing_region(opening)
            # the grasped object touches the pads (and, with depth noise, seems to enter them a little): allow a
            # contact band at the pad faces; deeper penetration is a collision
            band = np.array([self.cfg.grasp_contact_tolerance_m, margin, 0.0])
            lo, hi = lo - band, hi + band
        hits, clear = [], np.inf
        for name, idx, c, Rb, h, r in zip(names, found, centres, rots, halves, reach):
            if not idx:
                clear = min(clear, float(r))
                continue
            p = (self._scene_points_root[np.asarray(idx)] - t) @ R  # into the TCP frame
            if allow_between:
                p = p[~np.all((p >= lo) & (p <= hi), axis=1)]
                if not len(p):
                    continue
            local = (p - c) @ Rb
            if with_distance:
                d = float(_point_box_distance(local, h).min())
                clear = min(clear, d)
                if d < margin:
                    hits.append(name)
            elif np.any(np.all(np.abs(local) < h + margin, axis=1)):  # inflated box: conservative at corners
                hits.append(name)
        return hits, clear


def _point_box_distance(p: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Signed distance (m) of points (box frame) to an axis-aligned box with half-extents ``half``."""
    q = np.abs(p) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(np.max(q, axis=1), 0.0)
    return outside + inside


def _voxel_thin(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """One point per ``voxel_m`` cell (the first one): the tool tests need no more than the octree resolution."""
    if not len(points):
        return points
    keys = np.floor(points / voxel_m).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return points[np.sort(first)]


def _se3(pin, T: Transform):
    return pin.SE3(T.rotation.copy(), T.translation.copy())
