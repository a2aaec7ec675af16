"""One interface per device role. Real (ur-rtde, Robotiq, RealSense) and simulated (MuJoCo) backends implement them."""

from roboseg.interfaces.arm import Arm, JointTrajectory
from roboseg.interfaces.camera import Camera
from roboseg.interfaces.gripper import Gripper, GripperState

__all__ = ["Arm", "JointTrajectory", "Camera", "Gripper", "GripperState"]
