"""Config section ``motion``: collision checking, grasp-motion planning, execution / verification, safety."""

from __future__ import annotations

from pydantic import Field

from roboseg.config_base import Section
from roboseg.motion.collision import CollisionConfig
from roboseg.motion.execution import ExecutionConfig
from roboseg.motion.grasp_motion import GraspMotionConfig
from roboseg.motion.safety import SafetyConfig


class MotionConfig(Section):
    """How grasps are planned, checked, executed and verified, and the real robot's safety limits."""

    collision: CollisionConfig = Field(default_factory=CollisionConfig,
                                       description="collision margins, scene octree, gripper boxes")
    planning: GraspMotionConfig = Field(default_factory=GraspMotionConfig,
                                        description="pre-grasp, approach, lift and their sampling")
    execution: ExecutionConfig = Field(default_factory=ExecutionConfig,
                                       description="grip force, hold, lift verification thresholds")
    safety: SafetyConfig = Field(default_factory=SafetyConfig,
                                 description="workspace, speed and force limits of the real robot, dry run")
