"""Configuration of grasp proposal, part indexing and selection (config section ``grasp``).

Gripper numbers default to a Robotiq 2F-85 class parallel gripper. All lengths are metres, angles radians.
"""

from __future__ import annotations

import math

from pydantic import Field, field_validator, model_validator

from roboseg.cell import TABLE_TOP_Z_M
from roboseg.config_base import Section
from roboseg.grasping.grasp import TCP_BEHIND_FINGERTIPS_M


class GripperGeometry(Section):
    """Boxes that stand in for the gripper in collision checks and pictures (grasp frame: x approach, y closing).

    Defaults match the twin's simulated 2F-85 (``roboseg.sim.scene``) and the motion planner's gripper boxes."""

    max_opening_m: float = Field(0.085, gt=0.0, description="largest finger opening (stroke) [m]")
    finger_depth_m: float = Field(0.060, gt=0.0,
                                  description="finger length along the approach, fingertip to palm [m]")
    finger_height_m: float = Field(0.022, gt=0.0, description="finger pad extent along the grasp z axis [m]")
    finger_thickness_m: float = Field(0.016, gt=0.0,
                                      description="finger thickness (pad + link) along the closing direction [m]")
    palm_width_m: float = Field(0.121, gt=0.0, description="gripper body extent along the closing direction [m]")
    palm_height_m: float = Field(0.066, gt=0.0, description="gripper body extent along the grasp z axis [m]")
    palm_depth_m: float = Field(0.06, gt=0.0, description="gripper body length along the approach, behind the "
                                                           "fingers [m]")
    wrist_length_m: float = Field(0.10, ge=0.0, description="wrist / flange / arm stub behind the palm, checked "
                                                            "against the cloud and table as a box [m]")
    wrist_width_m: float = Field(0.08, gt=0.0, description="wrist box side length (square cross-section) [m]")
    tcp_behind_fingertips_m: float = Field(TCP_BEHIND_FINGERTIPS_M, ge=0.0,
                                           description="the TCP (pad centre) lies this far behind the fingertips "
                                                       "along the approach [m]")


class AntipodalConfig(Section):
    """The built-in antipodal proposer (see ``roboseg.grasping.antipodal``)."""

    voxel_m: float = Field(0.004, gt=0.0, description="voxel size the cloud is thinned to before proposing [m]")
    normal_radius_m: float = Field(0.012, gt=0.0, description="neighbourhood radius for normal estimation [m]")
    normal_max_nn: int = Field(30, ge=5, description="max neighbours for normal estimation [-]")
    seed_spacing_m: float = Field(0.008, gt=0.0,
                                  description="contact seeds are drawn one per cell of this size, so small parts "
                                              "get seeds too [m]")
    max_seeds: int = Field(500, ge=1, description="max contact seeds per call [-]")
    friction_cone_rad: float = Field(math.radians(25.0), gt=0.0, lt=math.pi / 2,
                                     description="half-angle of the friction cone both contact normals must lie "
                                                 "in, about the contact axis [rad]")
    min_width_m: float = Field(0.006, ge=0.0, description="smallest contact distance searched along a normal [m]")
    thin_max_width_m: float = Field(0.012, gt=0.0,
                                    description="parts thinner than this are also grasped across their local "
                                                "centroid (blades, rims) [m]")
    level_snap_rad: float = Field(math.radians(10.0), ge=0.0,
                                  description="contact axes within this angle of horizontal are made horizontal "
                                              "(flat-lying objects: keeps the lower finger off the table) [rad]")
    level_max_tilt_rad: float = Field(math.radians(50.0), ge=0.0, lt=math.pi / 2,
                                      description="seeds whose normals are tilted up to this angle from horizontal "
                                                  "also get a level axis, clamped at the object's extremes along "
                                                  "it (hexagonal or chamfered handles, cones) [rad]")
    level_tube_m: float = Field(0.006, gt=0.0, description="half-size of the tube around a level axis in which the "
                                                           "object's extremes are looked for [m]")
    max_lift_m: float = Field(0.012, ge=0.0, description="level contact lines too low for a top-down grasp over "
                                                         "the table are also tried up to this much higher [m]")
    approach_directions: int = Field(8, ge=1, description="approach directions tried around each contact axis [-]")
    frames_per_axis: int = Field(8, ge=1, description="of the frames (approach direction x depth) of one contact "
                                                      "axis that clear the table and touch at both fingers, only "
                                                      "the best this many by antipodality go through the "
                                                      "collision tests [-]")
    insertion_depths_m: tuple[float, ...] = Field((0.004, 0.010, 0.018),
                                                  description="how far the fingertips reach past the contact line "
                                                              "(half the closing-region depth) [m]")
    contact_tolerance_m: float = Field(0.003, ge=0.0,
                                       description="points this far outside the contacts still count as the "
                                                   "grasped surface (noise) [m]")
    contact_overlap_m: float = Field(0.002, ge=0.0,
                                     description="contact points count only this far behind the fingertips (a "
                                                 "pad grazing a surface with its tip edge holds nothing; depth "
                                                 "noise alone puts points there) [m]")
    edge_contact_overlap_m: float = Field(0.001, ge=0.0,
                                          description="contact_overlap_m for edge axes: a sheet's edge (a blade "
                                                      "lying flat) is only the sheet's thickness high, and the map "
                                                      "holds its top face only [m]")
    collision_margin_m: float = Field(0.005, ge=0.0,
                                      description="clearance the fingers (exact box test) and the palm and wrist "
                                                  "(distance field quantised to voxel_m) must keep from the cloud "
                                                  "outside the closing region: the motion planner's "
                                                  "motion.collision.environment_margin_m [m]")
    finger_clearance_m: float = Field(0.010, ge=0.0,
                                      description="extra opening on each side before closing [m]")
    table_clearance_m: float = Field(0.006, ge=0.0, description="min gap between the palm and wrist boxes and the "
                                                                "table [m]")
    fingertip_clearance_m: float = Field(0.0055, ge=0.0,
                                         description="min gap between the finger boxes and the table: the motion "
                                                     "planner's motion.collision.environment_margin_m (5 mm), "
                                                     "which checks the fingers against the table, plus slack; "
                                                     "less than the palm's table_clearance_m, since thin fingers "
                                                     "reach down to a blade or tool lying flat [m]")
    table_band_m: float = Field(0.004, ge=0.0, description="points below table + this are treated as table [m]")
    nms_distance_m: float = Field(0.010, gt=0.0, description="pose NMS: translation radius [m]")
    nms_angle_rad: float = Field(math.radians(30.0), gt=0.0, description="pose NMS: rotation radius [rad]")
    min_candidates: int = Field(20, ge=0, description="when fewer survive the NMS, it is repeated with "
                                                      "nms_fill_distance_m to fill up to this many [-]")
    nms_fill_distance_m: float = Field(0.005, gt=0.0, description="pose NMS translation radius of the fill-up "
                                                                   "pass [m]")
    top_n: int = Field(200, ge=1, description="candidates returned, best first [-]")
    min_contact_points: int = Field(2, ge=1, description="min points near each finger for a candidate [-]")
    weights: tuple[float, float, float] = Field(
        (0.5, 0.3, 0.2), description="score weights of antipodality, contact support and clearance; the weighted "
                                     "mean is multiplied by the torque term (a grasp whose clamped bar lies along "
                                     "the axis of the torque the object's weight puts on it rolls and drops it, "
                                     "however antipodal; centre of mass = cloud centroid) [-]")
    torque_weight_ratio: float = Field(0.15, gt=0.0,
                                       description="object weight the torque term assumes, as a share of the grip "
                                                   "force (0.15: a 1.5 kg pot held with 100 N); the term ranks "
                                                   "grasps by how well their contact patches resist the weight's "
                                                   "torque about them [-]")
    torsion_arm_m: float = Field(0.005, gt=0.0,
                                 description="torsional friction moment of one pad per newton of grip force "
                                             "(about 2/3 x friction coefficient x contact patch radius) [m]")
    torque_radius_m: float = Field(0.015, gt=0.0, description="radius of the surface patch whose principal axis "
                                                              "is the clamped bar's direction (a vertical "
                                                              "closing axis starts its approaches along it) [m]")

    @field_validator("insertion_depths_m")
    @classmethod
    def _depths(cls, v):
        if not v or min(v) <= 0:
            raise ValueError("needs at least one positive depth")
        return v


class AnyGraspConfig(Section):
    """The AnyGrasp SDK adapter (``from gsnet import AnyGrasp``; needs the SDK, its checkpoint and a licence)."""

    sdk_dir: str | None = Field(None, description="folder holding the SDK's gsnet module and license/ folder "
                                                  "(grasp_detection/); added to sys.path")
    checkpoint_path: str | None = Field(None, description="AnyGrasp detection checkpoint (.tar)")
    max_gripper_width_m: float = Field(0.085, gt=0.0, le=0.1, description="widest grasp AnyGrasp may return [m]")
    gripper_height_m: float = Field(0.03, gt=0.0, description="gripper finger height AnyGrasp assumes [m]")
    workspace_limits_m: tuple[float, float, float, float, float, float] | None = Field(
        None, description="xmin, xmax, ymin, ymax, zmin, zmax of the cloud AnyGrasp looks at, in the base frame; "
                          "default: the cloud's bounds plus a margin [m]")
    apply_object_mask: bool = Field(True, description="AnyGrasp's objectness mask")
    dense_grasp: bool = Field(False, description="AnyGrasp dense mode")
    collision_detection: bool = Field(True, description="AnyGrasp's own collision check")
    top_down_grasp: bool = Field(False, description="restrict AnyGrasp to top-down grasps")


class AssignmentConfig(Section):
    """Part assignment of candidates (``roboseg.grasping.assignment``)."""

    min_share: float = Field(0.6, gt=0.0, le=1.0,
                             description="the dominant instance must hold this share of all points in the "
                                         "closing region (unlabelled points count against it) [-]")
    min_labelled_points: int = Field(3, ge=1, description="fewer labelled points in the region -> unknown [-]")
    voxel_m: float = Field(0.0, ge=0.0, description="the cloud is thinned to one point per voxel of this size "
                                                       "before voting (0: use every point) [m]")
    grid_cell_m: float = Field(0.006, gt=0.0, description="cell size of the point grid that finds the points "
                                                           "near each closing region (speed only, results do not "
                                                           "depend on it) [m]")


class GraspConfig(Section):
    """Grasp proposal, part indexing and task-conditioned selection."""

    proposer: str = Field("antipodal", description="grasp proposer backend: 'antipodal' (built in) or 'anygrasp'")
    seed: int = Field(0, description="seed of the proposer's random generator")
    table_z_m: float = Field(TABLE_TOP_Z_M, description="table top height in the base frame [m]")
    gripper: GripperGeometry = Field(default_factory=GripperGeometry)
    antipodal: AntipodalConfig = Field(default_factory=AntipodalConfig)
    anygrasp: AnyGraspConfig = Field(default_factory=AnyGraspConfig)
    assignment: AssignmentConfig = Field(default_factory=AssignmentConfig)
    roi_margin_m: float = Field(0.05, gt=0.0,
                                description="plan_grasp proposes on the points within this distance of the "
                                            "labelled parts' bounding box only (the map also holds the table, "
                                            "robot links and clutter the camera saw; inf: the whole cloud) [m]")
    picture_top_k: int = Field(20, ge=0, description="candidates drawn in the grasp picture [-]")

    @model_validator(mode="after")
    def _fit(self):
        if max(self.antipodal.insertion_depths_m) * 2 > self.gripper.finger_depth_m:
            raise ValueError("antipodal.insertion_depths_m: twice the largest depth must fit the finger depth "
                             f"({self.gripper.finger_depth_m} m)")
        return self
