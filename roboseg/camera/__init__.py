from roboseg.camera.intrinsics import CameraIntrinsics, D435I_COLOR_640x480
from roboseg.camera.frame import RGBDFrame

__all__ = ["CameraIntrinsics", "D435I_COLOR_640x480", "RGBDFrame"]
