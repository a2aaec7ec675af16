"""An RGB-D frame as every stage of RoboSeg exchanges it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from roboseg.camera.intrinsics import CameraIntrinsics
from roboseg.geometry.transforms import Transform


@dataclass
class RGBDFrame:
    """One aligned colour + depth frame.

    colour: uint8 (H, W, 3) RGB. depth: float32 (H, W) metres, 0 = invalid, aligned to colour.
    timestamp: seconds (simulated or hardware clock). joint_positions: the arm's joint angles (rad) at that time.
    T_base_cam: the kinematic camera pose (forward kinematics x hand-eye), which may carry calibration error.
    labels: optional int32 (H, W) ground-truth part index per pixel (-1 background), only from the simulator.
    T_base_cam_true: optional true camera pose, only from the simulator (for evaluation, never for mapping).
    """

    colour: np.ndarray
    depth: np.ndarray
    intrinsics: CameraIntrinsics
    timestamp: float
    joint_positions: np.ndarray
    T_base_cam: Transform
    index: int = 0
    labels: np.ndarray | None = None
    T_base_cam_true: Transform | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        h, w = self.intrinsics.height, self.intrinsics.width
        if self.colour.shape != (h, w, 3) or self.colour.dtype != np.uint8:
            raise ValueError(f"colour must be uint8 ({h}, {w}, 3), got {self.colour.dtype} {self.colour.shape}")
        if self.depth.shape != (h, w):
            raise ValueError(f"depth must be ({h}, {w}), got {self.depth.shape}")
        if self.depth.dtype != np.float32:
            self.depth = self.depth.astype(np.float32)
        self.joint_positions = np.asarray(self.joint_positions, dtype=np.float64)
        if self.T_base_cam.parent != "base" or self.T_base_cam.child != "cam":
            self.T_base_cam = self.T_base_cam.renamed("base", "cam")

    @property
    def valid_depth_fraction(self) -> float:
        return float(np.count_nonzero(self.depth > 0)) / self.depth.size
