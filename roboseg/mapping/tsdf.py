"""TSDF volume of the geometry stream: an Open3D tensor ``VoxelBlockGrid`` cropped to the workspace.

Integration is restricted to the voxel blocks inside the workspace crop box: the blocks a depth frame touches are
computed by Open3D, those outside the box are discarded before integration, so the table and the room far from
the object cost nothing (on a 640x480 tabletop frame this cut integration from ~13 ms to ~6 ms with 8^3-voxel
blocks; 16^3 blocks cost 2-3x more for the same surface, and 4^3 blocks touch half the voxels of 8^3 ones:
~137k instead of ~285k per twin frame). Frames are fused at ``integration_scale`` (half resolution by default:
the pixel footprint stays well below a voxel, and the block search costs a quarter). Depth goes in as uint16 at
0.1 mm, colour as uint8.
"""

from __future__ import annotations

import logging

import numpy as np

from roboseg.camera.intrinsics import CameraIntrinsics
from roboseg.geometry.transforms import Transform
from roboseg.mapping.config import TSDFConfig

log = logging.getLogger(__name__)

# Depth handed to Open3D as uint16 in units of 0.1 mm (lossless for a 1 mm-quantised sensor, range 6.5 m).
DEPTH_SCALE = 10000.0
_MAX_DEPTH_U16_M = 65535 / DEPTH_SCALE


def depth_to_u16(depth_m: np.ndarray, depth_min_m: float, depth_max_m: float) -> np.ndarray:
    """Metres (0 / NaN invalid) -> uint16 at 0.1 mm, with depth outside [depth_min, depth_max] set invalid."""
    d = np.nan_to_num(np.asarray(depth_m, dtype=np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    ok = (d >= depth_min_m) & (d <= min(depth_max_m, _MAX_DEPTH_U16_M))
    return np.where(ok, np.round(d * DEPTH_SCALE), 0).astype(np.uint16)


class TSDFVolume:
    """A VoxelBlockGrid (tsdf, weight, colour) with workspace cropping. Not thread-safe: the owner locks."""

    def __init__(self, cfg: TSDFConfig):
        import open3d as o3d

        self.cfg = cfg
        self._o3d = o3d
        self.voxel_size_m = cfg.voxel_size_m
        self.trunc_multiplier = cfg.truncation_m / cfg.voxel_size_m
        self.block_size_m = cfg.voxel_size_m * cfg.block_resolution
        f32 = o3d.core.float32
        self.grid = o3d.t.geometry.VoxelBlockGrid(("tsdf", "weight", "color"), (f32, f32, f32), ((1,), (1,), (3,)),
                                                  cfg.voxel_size_m, cfg.block_resolution, cfg.block_count)
        b = np.asarray(cfg.crop_box_m, dtype=np.float64)
        self.crop_lo = b[[0, 2, 4]]
        self.crop_hi = b[[1, 3, 5]]
        # Blocks whose cube intersects the crop box (block key k spans [k, k+1) * block size).
        self._block_lo = np.floor(self.crop_lo / self.block_size_m).astype(np.int64)
        self._block_hi = np.floor(self.crop_hi / self.block_size_m).astype(np.int64)
        self.frames_integrated = 0

    def prepare(self, depth_m: np.ndarray, colour: np.ndarray,
                intrinsics: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray, CameraIntrinsics]:
        """Depth (m) and colour of a frame at ``integration_scale``: (uint16 depth at 0.1 mm, colour, intrinsics)."""
        import cv2

        s = self.cfg.integration_scale
        if s != 1.0:
            small = intrinsics.scaled(s)
            size = (small.width, small.height)
            depth_m = cv2.resize(depth_m, size, interpolation=cv2.INTER_NEAREST)  # NaN stays NaN: invalid
            colour = cv2.resize(colour, size, interpolation=cv2.INTER_AREA)
            intrinsics = small
        return depth_to_u16(depth_m, self.cfg.depth_min_m, self.cfg.depth_max_m), colour, intrinsics

    def integrate(self, depth_u16: np.ndarray, colour: np.ndarray, intrinsics: CameraIntrinsics,
                  T_base_cam: Transform) -> int:
        """Fuse one frame (depth uint16 at 0.1 mm, colour uint8 RGB, as :meth:`prepare` gives) seen from
        ``T_base_cam``. Returns the number of voxel blocks integrated (0 when nothing is inside the crop box).
        """
        o3d = self._o3d
        depth = o3d.t.geometry.Image(o3d.core.Tensor(np.ascontiguousarray(depth_u16)))
        col = o3d.t.geometry.Image(o3d.core.Tensor(np.ascontiguousarray(colour)))
        K = intrinsics.to_open3d()
        extrinsic = o3d.core.Tensor(np.ascontiguousarray(T_base_cam.inverse().matrix))  # T_cam_base
        blocks = self.grid.compute_unique_block_coordinates(depth, K, extrinsic, DEPTH_SCALE, self.cfg.depth_max_m,
                                                            self.trunc_multiplier)
        b = blocks.numpy()
        keep = np.all((b >= self._block_lo) & (b <= self._block_hi), axis=1)
        if not keep.any():
            return 0
        blocks = o3d.core.Tensor(np.ascontiguousarray(b[keep]))
        self.grid.integrate(blocks, depth, col, K, extrinsic, DEPTH_SCALE, self.cfg.depth_max_m,
                            self.trunc_multiplier)
        self.frames_integrated += 1
        return int(keep.sum())

    @property
    def num_blocks(self) -> int:
        return int(self.grid.hashmap().size())

    def extract(self, weight_threshold: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Surface points (N, 3) float64 m in the base frame and their colours (N, 3) uint8."""
        if self.frames_integrated == 0 or self.num_blocks == 0:
            return np.zeros((0, 3)), np.zeros((0, 3), np.uint8)
        w = self.cfg.extract_weight_threshold if weight_threshold is None else weight_threshold
        pc = self.grid.extract_point_cloud(w)
        if "positions" not in pc.point or pc.point.positions.shape[0] == 0:
            return np.zeros((0, 3)), np.zeros((0, 3), np.uint8)
        pts = pc.point.positions.numpy().astype(np.float64)
        if "colors" in pc.point:
            col = np.clip(np.round(pc.point.colors.numpy() * 255.0), 0, 255).astype(np.uint8)
        else:
            col = np.zeros((len(pts), 3), np.uint8)
        inside = np.all((pts >= self.crop_lo) & (pts <= self.crop_hi), axis=1)
        return pts[inside], col[inside]

    def memory_bytes(self) -> int:
        """Bytes held by the voxel blocks (capacity x block voxels x (tsdf + weight + 3 colour) float32)."""
        cap = int(self.grid.hashmap().capacity())
        return cap * self.cfg.block_resolution ** 3 * 5 * 4
