"""The MuJoCo scene of the cell, built programmatically as MJCF.

World frame = the UR controller ``base`` frame (z up, table top at z = 0, see :mod:`roboseg.cell`).
Contents:

- a table slab (and a floor below it);
- the UR5, read from the same URDF Pinocchio uses: joint placements, axes and limits from the URDF, the
  collision STL meshes as geoms, inertias computed by MuJoCo from those meshes with the URDF link masses
  (the URDF's own inertia tensors are placeholders, e.g. 0.11 kg m^2 for a 1.2 kg wrist link);
  each joint is driven by a stiff position servo with gravity compensation;
- a parallel two-finger gripper on the flange ``tool0``: palm, two prismatic fingers (0-85 mm opening,
  symmetric through an equality constraint) driven by one force-limited position servo on their summed
  opening, high-friction pads, and a ``tcp`` site between the fingertips at the configured TCP offset;
- the wrist camera at the configured hand-eye transform, with the intrinsics' vertical field of view;
- the object as a free body whose geoms are its parts' convex pieces, each geom tagged with its part index.

Collision groups: the table/floor, the object and the robot. The object collides with everything; the robot
collides with the object, and the gripper also with the table; robot links never collide with each other.
"""

from __future__ import annotations

import logging
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from roboseg import cell
from roboseg.camera.intrinsics import CameraIntrinsics
from roboseg.errors import SimulationError
from roboseg.geometry.transforms import Transform
from roboseg.objects.geometry import piece_masses
from roboseg.objects.spec import ObjectSpec
from roboseg.robot.config import RobotConfig
from roboseg.robot.description import UR5_JOINT_NAMES, resolve_package_uri, ur5_urdf_path
from roboseg.sim.config import SimConfig

log = logging.getLogger(__name__)

# --- collision bit masks (contype / conaffinity) --------------------------------------------------------
STATIC_BIT = 1  # table, floor
OBJECT_BIT = 2
ARM_BIT = 4
GRIPPER_BIT = 8

# --- gripper geometry (Robotiq 2F-85 class), metres, in the TCP-aligned gripper frame -------------------
GRIPPER_MAX_OPENING_M = 0.085
FINGER_TRAVEL_M = GRIPPER_MAX_OPENING_M / 2.0
# A full close drives the width reference this far below zero (see DigitalTwin._gripper_goal).
GRIPPER_CLOSE_OVERTRAVEL_M = 0.03
PAD_THICKNESS_M = 0.006  # along the closing axis (x)
PAD_WIDTH_M = 0.022  # along y
PAD_LENGTH_M = 0.036  # along z (approach); the TCP is at the pad centre
FINGER_THICKNESS_M = 0.010
FINGER_LENGTH_M = 0.060  # how far a finger sticks out of the palm, along z
PALM_HALF_X_M = FINGER_TRAVEL_M + PAD_THICKNESS_M + FINGER_THICKNESS_M + 0.002
PALM_HALF_Y_M = 0.033
PALM_MASS_KG = 0.8
FINGER_MASS_KG = 0.06
FINGER_ARMATURE_KG = 0.3  # reflected drive inertia: keeps the stiff width servo stable at 2 ms steps
FINGER_DAMPING_N_S_M = 40.0
# Stiff finger end stops: a full close pushes into them with the force limit.
FINGER_LIMIT_SOLREF = (0.004, 1.0)
# D435i housing (90 x 25 x 25 mm), drawn behind the optical centre so it never enters its own view.
CAMERA_BOX_HALF_M = (0.045, 0.0125, 0.0125)

# --- other scene constants ----------------------------------------------------------------------------
FLOOR_Z_M = -0.76  # floor under a 0.76 m table
TABLE_FRICTION = 0.5
OBJECT_TORSIONAL_FRICTION = 0.005
OBJECT_ROLLING_FRICTION = 1e-4
CONTACT_SOLIMP = (0.95, 0.99, 0.001)
EQUALITY_SOLREF = (0.005, 1.0)
SCENE_EXTENT_M = 2.0  # sets MuJoCo's near/far clipping through vis.map (fractions of the extent)
CAMERA_NEAR_M = 0.01
CAMERA_FAR_M = 8.0
SHADOW_MAP_SIZE = 1024
ARM_RGBA = (0.72, 0.74, 0.78, 1.0)
ARM_JOINT_RGBA = (0.25, 0.35, 0.55, 1.0)
GRIPPER_RGBA = (0.15, 0.15, 0.16, 1.0)
PAD_RGBA = (0.05, 0.05, 0.05, 1.0)

# Names used to look things up in the compiled model.
CAMERA_NAME = "wrist_cam"
TCP_SITE = "tcp"
FLANGE_BODY = "tool0"
OBJECT_BODY = "object"
OBJECT_JOINT = "object_free"
LEFT_FINGER_JOINT = "finger_left"
RIGHT_FINGER_JOINT = "finger_right"
GRIPPER_ACTUATOR = "gripper"
LEFT_PAD = "pad_left"
RIGHT_PAD = "pad_right"


@dataclass
class SceneModel:
    """The compiled scene and the ids the twin needs."""

    model: object  # mujoco.MjModel
    xml: str
    arm_joint_names: tuple[str, ...]
    arm_qpos_adr: np.ndarray
    arm_dof_adr: np.ndarray
    arm_actuators: np.ndarray
    gripper_actuator: int
    finger_qpos_adr: tuple[int, int]
    finger_dof_adr: tuple[int, int]
    camera_id: int
    tcp_site: int
    flange_body: int
    object_body: int  # -1 without an object
    object_qpos_adr: int  # -1 without an object
    object_dof_adr: int
    geom_part: np.ndarray  # (ngeom,) part index per geom, -1 for everything that is not the object
    left_finger_geoms: frozenset[int]
    right_finger_geoms: frozenset[int]
    arm_kv: np.ndarray = field(default_factory=lambda: np.zeros(6))


# --- small helpers --------------------------------------------------------------------------------------
def _fmt(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return np.array([w, x, y, z])


def _rpy_quat(rpy) -> np.ndarray:
    return _quat_wxyz(Rotation.from_euler("xyz", rpy).as_matrix())


def _parse_floats(text: str | None, n: int, default: float = 0.0) -> np.ndarray:
    if not text:
        return np.full(n, default)
    vals = [float(v) for v in text.split()]
    if len(vals) != n:
        raise SimulationError(f"URDF attribute {text!r} should have {n} numbers")
    return np.array(vals)


# --- URDF reading -----------------------------------------------------------------------------------------
@dataclass
class UrdfJoint:
    name: str
    type: str
    parent: str
    child: str
    xyz: np.ndarray
    rpy: np.ndarray
    axis: np.ndarray
    lower: float
    upper: float


@dataclass
class UrdfLink:
    name: str
    mass: float
    collision_mesh: Path | None


def read_urdf(path: str | Path) -> tuple[dict[str, UrdfLink], dict[str, UrdfJoint]]:
    """Links (mass, collision mesh) and joints (placement, axis, limits) of a URDF."""
    try:
        root = ET.parse(str(path)).getroot()
    except (OSError, ET.ParseError) as exc:
        raise SimulationError(f"cannot read the URDF {path}: {exc}") from None
    links: dict[str, UrdfLink] = {}
    for link in root.findall("link"):
        mass_el = link.find("inertial/mass")
        mesh_el = link.find("collision/geometry/mesh")
        mesh = resolve_package_uri(mesh_el.get("filename")) if mesh_el is not None else None
        links[link.get("name")] = UrdfLink(link.get("name"), float(mass_el.get("value")) if mass_el is not None else 0.0,
                                           mesh)
    joints: dict[str, UrdfJoint] = {}
    for j in root.findall("joint"):
        origin = j.find("origin")
        axis = j.find("axis")
        limit = j.find("limit")
        joints[j.get("name")] = UrdfJoint(
            name=j.get("name"), type=j.get("type"), parent=j.find("parent").get("link"),
            child=j.find("child").get("link"),
            xyz=_parse_floats(origin.get("xyz") if origin is not None else None, 3),
            rpy=_parse_floats(origin.get("rpy") if origin is not None else None, 3),
            axis=_parse_floats(axis.get("xyz") if axis is not None else None, 3) if axis is not None
            else np.array([1.0, 0.0, 0.0]),
            lower=float(limit.get("lower", -math.pi)) if limit is not None else 0.0,
            upper=float(limit.get("upper", math.pi)) if limit is not None else 0.0)
    return links, joints


def _joint_with_child(joints: dict[str, UrdfJoint], child: str) -> UrdfJoint | None:
    return next((j for j in joints.values() if j.child == child), None)


# --- the builder --------------------------------------------------------------------------------------------
class SceneBuilder:
    """Builds the MJCF of the cell. Use :func:`build_scene`."""

    def __init__(self, sim: SimConfig, robot: RobotConfig, intrinsics: CameraIntrinsics):
        self.sim = sim
        self.robot = robot
        self.intrinsics = intrinsics
        self.root = ET.Element("mujoco", model="roboseg_cell")
        self.asset = None
        self._mesh_count = 0

    # ---------------------------------------------------------------------------------------------------
    def build(self, obj: ObjectSpec | None, T_base_obj: Transform | None) -> str:
        sim = self.sim
        r = self.root
        ET.SubElement(r, "compiler", angle="radian", autolimits="true", inertiafromgeom="true",
                      boundmass="1e-4", boundinertia="1e-8")
        ET.SubElement(r, "option", timestep=f"{sim.timestep_s}", integrator="implicitfast", cone="elliptic",
                      impratio="10")
        ET.SubElement(r, "statistic", extent=f"{SCENE_EXTENT_M}", center="0.4 0 0.3")
        vis = ET.SubElement(r, "visual")
        w, h = self.render_size()
        ET.SubElement(vis, "global", offwidth=str(max(w, 640)), offheight=str(max(h, 480)))
        ET.SubElement(vis, "map", znear=f"{CAMERA_NEAR_M / SCENE_EXTENT_M}", zfar=f"{CAMERA_FAR_M / SCENE_EXTENT_M}")
        ET.SubElement(vis, "quality", shadowsize=str(SHADOW_MAP_SIZE if sim.shadows else 0))
        ET.SubElement(vis, "headlight", ambient=_fmt([sim.ambient] * 3), diffuse=_fmt([sim.headlight] * 3),
                      specular="0.05 0.05 0.05")
        ET.SubElement(vis, "rgba", haze="0.15 0.2 0.25 1")
        self.asset = ET.SubElement(r, "asset")
        self._materials()
        world = ET.SubElement(r, "worldbody")
        ET.SubElement(world, "light", name="overhead", directional="true", pos="0.4 0.1 2.0", dir="-0.2 -0.1 -1",
                      diffuse=_fmt([sim.light_diffuse] * 3), specular="0.1 0.1 0.1",
                      castshadow="true" if sim.shadows else "false")
        self._table(world)
        self._arm(world)
        if obj is not None:
            self._object(world, obj, T_base_obj if T_base_obj is not None else Transform.identity("base", "obj"))
        self._tendon_equality_actuators()
        return ET.tostring(r, encoding="unicode")

    def render_size(self) -> tuple[int, int]:
        scale = self.sim.render_scale
        return int(round(self.intrinsics.width * scale)), int(round(self.intrinsics.height * scale))

    # ---------------------------------------------------------------------------------------------------
    def _materials(self):
        a = self.asset
        ET.SubElement(a, "texture", name="table_tex", type="2d", builtin="flat", width="512", height="512",
                      rgb1="0.62 0.48 0.34", rgb2="0.62 0.48 0.34", mark="random", random="0.25",
                      markrgb="0.40 0.29 0.19")
        ET.SubElement(a, "material", name="table_mat", texture="table_tex", texrepeat="3 3", texuniform="true",
                      specular="0.1", shininess="0.1")
        ET.SubElement(a, "texture", name="floor_tex", type="2d", builtin="checker", width="256", height="256",
                      rgb1="0.32 0.33 0.35", rgb2="0.27 0.28 0.30")
        ET.SubElement(a, "material", name="floor_mat", texture="floor_tex", texrepeat="4 4", texuniform="true")

    def _table(self, world):
        x0, x1, y0, y1 = cell.TABLE_EXTENT_XY_M
        t = cell.TABLE_THICKNESS_M
        static = dict(contype=str(STATIC_BIT), conaffinity=str(OBJECT_BIT | GRIPPER_BIT),
                      friction=_fmt([TABLE_FRICTION, 0.005, 1e-4]),
                      solref=_fmt([self.sim.contact_timeconst_s, 1.0]), solimp=_fmt(CONTACT_SOLIMP))
        ET.SubElement(world, "geom", name="table", type="box",
                      pos=_fmt([(x0 + x1) / 2, (y0 + y1) / 2, cell.TABLE_TOP_Z_M - t / 2]),
                      size=_fmt([(x1 - x0) / 2, (y1 - y0) / 2, t / 2]), material="table_mat", **static)
        ET.SubElement(world, "geom", name="floor", type="plane", pos=_fmt([0.4, 0.0, FLOOR_Z_M]), size="3 3 0.1",
                      material="floor_mat", **static)

    # ---------------------------------------------------------------------------------------------------
    def _mesh_asset(self, file: Path) -> str:
        name = f"mesh_{file.stem}_{self._mesh_count}"
        self._mesh_count += 1
        if not file.exists():
            raise SimulationError(f"robot collision mesh {file} is missing; reinstall example-robot-data")
        ET.SubElement(self.asset, "mesh", name=name, file=str(file), inertia="convex")
        return name

    def _arm(self, world):
        urdf = self.robot.urdf or str(ur5_urdf_path())
        links, joints = read_urdf(urdf)
        base_joint = _joint_with_child(joints, self.robot.base_frame)
        if base_joint is None:
            raise SimulationError(f"URDF {urdf} has no joint whose child is the base frame {self.robot.base_frame!r}")
        root_link = base_joint.parent
        # World = base: the URDF root sits at T_base_root = (T_root_base)^-1.
        T_root_base = Transform.from_xyz_rpy(base_joint.xyz, base_joint.rpy, root_link, "base")
        T_base_root = T_root_base.inverse()
        body = ET.SubElement(world, "body", name=root_link, pos=_fmt(T_base_root.translation),
                             quat=_fmt(_quat_wxyz(T_base_root.rotation)))
        self._link_geom(body, links[root_link], ARM_JOINT_RGBA)
        parent_link = root_link
        sim = self.sim
        for i, jname in enumerate(UR5_JOINT_NAMES):
            j = joints.get(jname)
            if j is None or j.type not in ("revolute", "continuous"):
                raise SimulationError(f"URDF {urdf} lacks the revolute joint {jname!r}")
            if j.parent != parent_link:
                raise SimulationError(f"URDF joint {jname} hangs from {j.parent!r}, expected {parent_link!r}")
            body = ET.SubElement(body, "body", name=j.child, pos=_fmt(j.xyz), quat=_fmt(_rpy_quat(j.rpy)),
                                 gravcomp="1")
            limits = (j.lower, j.upper) if j.type == "revolute" else (-2 * math.pi, 2 * math.pi)
            ET.SubElement(body, "joint", name=jname, type="hinge", axis=_fmt(j.axis), range=_fmt(limits),
                          armature=f"{sim.arm_armature[i]}", damping="0.5", actuatorgravcomp="false")
            self._link_geom(body, links[j.child], ARM_RGBA if i % 2 == 0 else ARM_JOINT_RGBA)
            parent_link = j.child
        flange = _joint_with_child(joints, self.robot.flange_frame)
        if flange is None or flange.parent != parent_link:
            raise SimulationError(f"URDF {urdf} has no flange frame {self.robot.flange_frame!r} on {parent_link!r}")
        tool0 = ET.SubElement(body, "body", name=FLANGE_BODY, pos=_fmt(flange.xyz), quat=_fmt(_rpy_quat(flange.rpy)),
                              gravcomp="1")
        self._gripper(tool0)
        self._camera(tool0)

    def _link_geom(self, body, link: UrdfLink, rgba):
        if link.collision_mesh is None:
            return
        mesh = self._mesh_asset(link.collision_mesh)
        ET.SubElement(body, "geom", name=f"{link.name}_geom", type="mesh", mesh=mesh, mass=f"{max(link.mass, 1e-3)}",
                      rgba=_fmt(rgba), contype=str(ARM_BIT), conaffinity=str(OBJECT_BIT), group="1")

    # ---------------------------------------------------------------------------------------------------
    def _gripper(self, tool0):
        """Palm from the flange to the finger roots; fingers in a frame at the TCP (z = approach, x = closing)."""
        T = self.robot.tcp_offset.transform("tool0", "tcp")
        reach = float(np.linalg.norm(T.translation))
        palm_len = reach - (FINGER_LENGTH_M - PAD_LENGTH_M / 2.0)
        if palm_len <= 0.01:
            raise SimulationError(f"robot.tcp_offset puts the TCP {reach * 1e3:.0f} mm from the flange; the simulated "
                                  f"gripper needs at least {(FINGER_LENGTH_M - PAD_LENGTH_M / 2 + 0.01) * 1e3:.0f} mm")
        grip = dict(contype=str(GRIPPER_BIT), conaffinity=str(OBJECT_BIT | STATIC_BIT), group="1",
                    solref=_fmt([self.sim.contact_timeconst_s, 1.0]), solimp=_fmt(CONTACT_SOLIMP))
        g = ET.SubElement(tool0, "body", name="gripper", pos=_fmt(T.translation), quat=_fmt(_quat_wxyz(T.rotation)),
                          gravcomp="1")
        ET.SubElement(g, "site", name=TCP_SITE, size="0.004", rgba="1 0 0 0.5", group="4")
        finger_root_z = -(FINGER_LENGTH_M - PAD_LENGTH_M / 2.0)
        ET.SubElement(g, "geom", name="palm", type="box", size=_fmt([PALM_HALF_X_M, PALM_HALF_Y_M, palm_len / 2]),
                      pos=_fmt([0, 0, finger_root_z - palm_len / 2]), mass=f"{PALM_MASS_KG}", rgba=_fmt(GRIPPER_RGBA),
                      **grip)
        pad_friction = _fmt([self.sim.pad_friction, self.sim.pad_torsional_friction, 1e-4])
        for side, sign, joint, pad in (("left", 1.0, LEFT_FINGER_JOINT, LEFT_PAD),
                                       ("right", -1.0, RIGHT_FINGER_JOINT, RIGHT_PAD)):
            f = ET.SubElement(g, "body", name=f"finger_{side}_body", gravcomp="1")
            ET.SubElement(f, "joint", name=joint, type="slide", axis=_fmt([sign, 0, 0]),
                          range=_fmt([0.0, FINGER_TRAVEL_M]), armature=f"{FINGER_ARMATURE_KG}",
                          solreflimit=_fmt(FINGER_LIMIT_SOLREF),
                          damping=f"{FINGER_DAMPING_N_S_M}")
            # pad: inner face on the closing plane x = 0 at zero opening
            ET.SubElement(f, "geom", name=pad, type="box",
                          size=_fmt([PAD_THICKNESS_M / 2, PAD_WIDTH_M / 2, PAD_LENGTH_M / 2]),
                          pos=_fmt([sign * PAD_THICKNESS_M / 2, 0, 0]), mass=f"{FINGER_MASS_KG / 4}",
                          rgba=_fmt(PAD_RGBA), friction=pad_friction, condim="4", priority="1", **grip)
            # finger link behind the pad, from the fingertip back into the palm
            fz0, fz1 = PAD_LENGTH_M / 2.0, finger_root_z
            ET.SubElement(f, "geom", name=f"finger_{side}", type="box",
                          size=_fmt([FINGER_THICKNESS_M / 2, PAD_WIDTH_M / 2, (fz0 - fz1) / 2]),
                          pos=_fmt([sign * (PAD_THICKNESS_M + FINGER_THICKNESS_M / 2), 0, (fz0 + fz1) / 2]),
                          mass=f"{FINGER_MASS_KG * 3 / 4}", rgba=_fmt(GRIPPER_RGBA), **grip)

    def _camera(self, tool0):
        """Wrist camera at the hand-eye transform. MuJoCo cameras look along -z with y up: R_mj = R_opt diag(1,-1,-1)."""
        intr = self.intrinsics
        T = self.robot.hand_eye.transform("tool0", "cam")
        R_mj = T.rotation @ np.diag([1.0, -1.0, -1.0])
        ET.SubElement(tool0, "camera", name=CAMERA_NAME, pos=_fmt(T.translation), quat=_fmt(_quat_wxyz(R_mj)),
                      fovy=f"{intr.fovy_deg:.9g}", mode="fixed")
        # housing behind the optical centre (optical -z), visual only
        pos = T.apply(np.array([0.0, 0.0, -CAMERA_BOX_HALF_M[2] - 0.002]))
        ET.SubElement(tool0, "geom", name="camera_housing", type="box", size=_fmt(CAMERA_BOX_HALF_M), pos=_fmt(pos),
                      quat=_fmt(_quat_wxyz(T.rotation)), rgba="0.1 0.1 0.12 1", contype="0", conaffinity="0",
                      mass="0.072", group="1")

    # ---------------------------------------------------------------------------------------------------
    def _object(self, world, obj: ObjectSpec, T_base_obj: Transform):
        body = ET.SubElement(world, "body", name=OBJECT_BODY, pos=_fmt(T_base_obj.translation),
                             quat=_fmt(T_base_obj.quat_wxyz()))
        ET.SubElement(body, "freejoint", name=OBJECT_JOINT)
        solref = _fmt([self.sim.contact_timeconst_s, 1.0])
        for pi, part in enumerate(obj.parts):
            masses = piece_masses(part)
            if not all(m > 0 for m in masses):
                raise SimulationError(f"object {obj.name!r} part {pi} ({part.name}) has a piece with no volume")
            for k, (piece, mass) in enumerate(zip(part.pieces, masses)):
                attrs = dict(name=f"obj_p{pi}_g{k}", pos=_fmt(piece.pos), quat=_fmt(piece.quat), mass=f"{mass:.9g}",
                             rgba=_fmt(part.rgba), friction=_fmt([part.friction, OBJECT_TORSIONAL_FRICTION,
                                                                  OBJECT_ROLLING_FRICTION]),
                             condim="4", contype=str(OBJECT_BIT),
                             conaffinity=str(STATIC_BIT | OBJECT_BIT | ARM_BIT | GRIPPER_BIT),
                             solref=solref, solimp=_fmt(CONTACT_SOLIMP), group="0")
                if piece.kind == "mesh":
                    mname = f"obj_mesh_p{pi}_g{k}"
                    verts = np.asarray(piece.vertices, dtype=np.float64).reshape(-1)
                    ET.SubElement(self.asset, "mesh", name=mname, vertex=_fmt(verts), inertia="convex")
                    ET.SubElement(body, "geom", type="mesh", mesh=mname, **attrs)
                else:
                    ET.SubElement(body, "geom", type=piece.kind, size=_fmt(piece.size), **attrs)

    def _tendon_equality_actuators(self):
        r = self.root
        tendon = ET.SubElement(r, "tendon")
        fixed = ET.SubElement(tendon, "fixed", name="gripper_width")
        ET.SubElement(fixed, "joint", joint=LEFT_FINGER_JOINT, coef="1")
        ET.SubElement(fixed, "joint", joint=RIGHT_FINGER_JOINT, coef="1")
        eq = ET.SubElement(r, "equality")
        ET.SubElement(eq, "joint", joint1=RIGHT_FINGER_JOINT, joint2=LEFT_FINGER_JOINT, polycoef="0 1 0 0 0",
                      solref=_fmt(EQUALITY_SOLREF))
        act = ET.SubElement(r, "actuator")
        sim = self.sim
        for i, jname in enumerate(UR5_JOINT_NAMES):
            # kv is set after compiling, from the joint's inertia (see build_scene)
            ET.SubElement(act, "position", name=jname, joint=jname, kp=f"{sim.arm_kp[i]}", kv="1",
                          forcerange=_fmt([-sim.arm_max_torque[i], sim.arm_max_torque[i]]), ctrllimited="false")
        ET.SubElement(act, "position", name=GRIPPER_ACTUATOR, tendon="gripper_width", kp=f"{sim.gripper_kp}",
                      kv=f"{2.0 * math.sqrt(sim.gripper_kp * 2 * FINGER_ARMATURE_KG)}",
                      ctrlrange=_fmt([-GRIPPER_CLOSE_OVERTRAVEL_M, GRIPPER_MAX_OPENING_M]),
                      forcerange=_fmt([-sim.gripper_force_n, sim.gripper_force_n]))


def build_scene(sim: SimConfig, robot: RobotConfig, intrinsics: CameraIntrinsics, obj: ObjectSpec | None = None,
                T_base_obj: Transform | None = None) -> SceneModel:
    """Compile the cell with ``obj`` placed at ``T_base_obj`` (object frame origin = footprint centre)."""
    import mujoco

    builder = SceneBuilder(sim, robot, intrinsics)
    xml = builder.build(obj, T_base_obj)
    try:
        model = mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        what = f"object {obj.name!r}" if obj is not None else "the cell"
        raise SimulationError(f"MuJoCo could not compile {what}: {exc}") from None

    def jid(name):
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)

    def need(kind, name):
        i = mujoco.mj_name2id(model, kind, name)
        if i < 0:
            raise SimulationError(f"compiled scene lacks {name!r}")
        return i

    arm_j = [jid(n) for n in UR5_JOINT_NAMES]
    arm_act = np.array([need(mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in UR5_JOINT_NAMES])
    arm_dof = model.jnt_dofadr[arm_j]
    # Critical damping from the joint-space inertia at the reference pose (incl. armature), then the requested ratio.
    arm_kv = 2.0 * sim.arm_damping_ratio * np.sqrt(np.asarray(sim.arm_kp) * model.dof_M0[arm_dof])
    model.actuator_biasprm[arm_act, 2] = -arm_kv
    lf, rf = jid(LEFT_FINGER_JOINT), jid(RIGHT_FINGER_JOINT)

    geom_part = np.full(model.ngeom, -1, dtype=np.int32)
    obj_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, OBJECT_BODY)
    obj_qpos = obj_dof = -1
    if obj is not None:
        for gid in range(model.ngeom):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, gid) or ""
            if name.startswith("obj_p"):
                geom_part[gid] = int(name[len("obj_p"):].split("_", 1)[0])
        oj = jid(OBJECT_JOINT)
        obj_qpos, obj_dof = int(model.jnt_qposadr[oj]), int(model.jnt_dofadr[oj])

    def body_geoms(body_name):
        b = need(mujoco.mjtObj.mjOBJ_BODY, body_name)
        return frozenset(int(g) for g in np.nonzero(model.geom_bodyid == b)[0])

    scene = SceneModel(
        model=model, xml=xml, arm_joint_names=UR5_JOINT_NAMES,
        arm_qpos_adr=model.jnt_qposadr[arm_j].copy(), arm_dof_adr=arm_dof.copy(), arm_actuators=arm_act,
        gripper_actuator=need(mujoco.mjtObj.mjOBJ_ACTUATOR, GRIPPER_ACTUATOR),
        finger_qpos_adr=(int(model.jnt_qposadr[lf]), int(model.jnt_qposadr[rf])),
        finger_dof_adr=(int(model.jnt_dofadr[lf]), int(model.jnt_dofadr[rf])),
        camera_id=need(mujoco.mjtObj.mjOBJ_CAMERA, CAMERA_NAME), tcp_site=need(mujoco.mjtObj.mjOBJ_SITE, TCP_SITE),
        flange_body=need(mujoco.mjtObj.mjOBJ_BODY, FLANGE_BODY), object_body=int(obj_body),
        object_qpos_adr=obj_qpos, object_dof_adr=obj_dof, geom_part=geom_part,
        left_finger_geoms=body_geoms("finger_left_body"), right_finger_geoms=body_geoms("finger_right_body"),
        arm_kv=arm_kv)
    log.debug("scene compiled: %d bodies, %d geoms, arm kv %s", model.nbody, model.ngeom, np.round(arm_kv, 1))
    return scene
