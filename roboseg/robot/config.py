"""Robot configuration: model, tool and camera mounting, limits."""

from __future__ import annotations

import math

from pydantic import Field, field_validator

from roboseg.config_base import Section
from roboseg.geometry.transforms import Transform

# UR5 (CB3 / e-Series) published joint speed and acceleration limits.
UR5_MAX_JOINT_VELOCITY_RAD_S = (3.15, 3.15, 3.15, 3.2, 3.2, 3.2)
UR5_MAX_JOINT_ACCELERATION_RAD_S2 = (15.0, 15.0, 15.0, 25.0, 25.0, 25.0)
# Jerk is not published; this keeps Ruckig profiles smooth without slowing scans noticeably.
UR5_MAX_JOINT_JERK_RAD_S3 = (100.0, 100.0, 100.0, 150.0, 150.0, 150.0)


class PoseConfig(Section):
    xyz: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="translation [m]")
    rpy: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="roll, pitch, yaw (URDF convention) [rad]")

    def transform(self, parent: str, child: str) -> Transform:
        return Transform.from_xyz_rpy(self.xyz, self.rpy, parent, child)


class RobotConfig(Section):
    urdf: str | None = Field(None, description="UR5 URDF path; default: the one shipped by example-robot-data")
    base_frame: str = Field("base", description="the robot base frame (UR controller convention)")
    flange_frame: str = Field("tool0", description="the tool flange frame")
    tcp_offset: PoseConfig = Field(
        default_factory=lambda: PoseConfig(xyz=(0.0, 0.0, 0.155)),
        description="flange -> gripper TCP (between the fingertips) [m, rad]; 0.155 m suits a Robotiq 2F-85")
    hand_eye: PoseConfig = Field(
        default_factory=lambda: PoseConfig(xyz=(0.0, -0.085, 0.035), rpy=(math.radians(-12.0), 0.0, 0.0)),
        description="flange -> camera optical frame (x right, y down, z forward) [m, rad], from hand-eye calibration")
    home_q: tuple[float, float, float, float, float, float] = Field(
        (math.pi, -1.7, 1.7, -1.57, -1.57, 0.0),
        description="home / ready joint configuration [rad]; the default looks down at the object region")
    joint_lower: tuple[float, ...] = Field((-2 * math.pi,) * 3 + (-2 * math.pi,) * 3,
                                           description="lower joint limits used by IK [rad]")
    joint_upper: tuple[float, ...] = Field((2 * math.pi,) * 3 + (2 * math.pi,) * 3,
                                           description="upper joint limits used by IK [rad]")
    max_velocity: tuple[float, ...] = Field(UR5_MAX_JOINT_VELOCITY_RAD_S, description="joint speed limits [rad/s]")
    max_acceleration: tuple[float, ...] = Field(UR5_MAX_JOINT_ACCELERATION_RAD_S2,
                                                description="joint acceleration limits [rad/s^2]")
    max_jerk: tuple[float, ...] = Field(UR5_MAX_JOINT_JERK_RAD_S3, description="joint jerk limits [rad/s^3]")
    speed_scale: float = Field(0.25, gt=0.0, le=1.0,
                               description="fraction of the velocity/acceleration/jerk limits that trajectories use [-]")

    @field_validator("joint_lower", "joint_upper", "max_velocity", "max_acceleration", "max_jerk")
    @classmethod
    def _six(cls, v):
        if len(v) != 6:
            raise ValueError(f"needs 6 values (one per joint), got {len(v)}")
        return v

    @field_validator("max_velocity", "max_acceleration", "max_jerk")
    @classmethod
    def _positive(cls, v):
        if min(v) <= 0:
            raise ValueError("limits must be positive")
        return v
