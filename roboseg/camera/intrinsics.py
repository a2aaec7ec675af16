"""Pinhole camera intrinsics (pixels), optical frame x right, y down, z forward."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class CameraIntrinsics:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self):
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"focal lengths must be positive, got fx={self.fx}, fy={self.fy}")

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fovy_deg(self) -> float:
        """Vertical field of view (degrees), as MuJoCo cameras take it."""
        return float(np.degrees(2.0 * np.arctan(self.height / (2.0 * self.fy))))

    def scaled(self, factor: float) -> "CameraIntrinsics":
        """Intrinsics of the image resized by ``factor`` (0.5 = half resolution)."""
        w, h = int(round(self.width * factor)), int(round(self.height * factor))
        sx, sy = w / self.width, h / self.height
        return CameraIntrinsics(w, h, self.fx * sx, self.fy * sy, (self.cx + 0.5) * sx - 0.5, (self.cy + 0.5) * sy - 0.5)

    def backproject(self, depth: np.ndarray, mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Back-project valid depth pixels (metres, 0 invalid) into camera-frame points.

        Returns ``(points (N, 3) m, pixel_indices (N, 2) as (row, col))``.
        """
        if depth.shape != (self.height, self.width):
            raise ValueError(f"depth is {depth.shape[1]}x{depth.shape[0]}, intrinsics are {self.width}x{self.height}")
        valid = np.isfinite(depth) & (depth > 0)
        if mask is not None:
            valid &= mask
        rows, cols = np.nonzero(valid)
        z = depth[rows, cols].astype(np.float64)
        x = (cols - self.cx) * z / self.fx
        y = (rows - self.cy) * z / self.fy
        return np.column_stack([x, y, z]), np.column_stack([rows, cols])

    def project(self, points_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project camera-frame points to pixel coordinates (u, v). Returns ``(uv (N, 2), in_front (N,))``."""
        p = np.asarray(points_cam, dtype=np.float64)
        z = p[:, 2]
        in_front = z > 1e-9
        zs = np.where(in_front, z, 1.0)
        uv = np.column_stack([self.fx * p[:, 0] / zs + self.cx, self.fy * p[:, 1] / zs + self.cy])
        return uv, in_front

    def to_open3d(self):
        import open3d as o3d

        return o3d.core.Tensor(self.K, dtype=o3d.core.Dtype.Float64)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "CameraIntrinsics":
        return cls(int(d["width"]), int(d["height"]), float(d["fx"]), float(d["fy"]), float(d["cx"]), float(d["cy"]))

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2))

    @classmethod
    def load(cls, path: str | Path) -> "CameraIntrinsics":
        return cls.from_dict(json.loads(Path(path).read_text()))


# Colour stream of a D435i at 640x480 (typical factory calibration).
D435I_COLOR_640x480 = CameraIntrinsics(width=640, height=480, fx=615.0, fy=615.0, cx=319.5, cy=239.5)
