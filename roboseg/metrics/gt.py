"""Ground-truth surface: points sampled on the object (base frame, m) with the part each belongs to."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roboseg.cell import TABLE_TOP_Z_M
from roboseg.errors import MapLoadError

# PLY vertex property of the part index, as ``roboseg sim snapshot`` / ``sim scan`` write it.
PART_ATTRIBUTE = "part_id"
# The object's footprint on the table is unobservable (the table hides it): GT points this close to the table
# top are left out of the evaluation by default.
DEFAULT_SUPPORT_EXCLUSION_M = 0.002


@dataclass
class GroundTruthSurface:
    """points (N, 3) float64 m in the base frame; part_index (N,) int into ``part_names`` (which may repeat)."""

    points: np.ndarray
    part_index: np.ndarray
    part_names: list[str]

    def __post_init__(self):
        self.points = np.asarray(self.points, dtype=np.float64).reshape(-1, 3)
        self.part_index = np.asarray(self.part_index, dtype=np.int64).reshape(-1)
        if len(self.points) != len(self.part_index):
            raise ValueError(f"{len(self.points)} GT points but {len(self.part_index)} part indices")
        if len(self.points) == 0:
            raise ValueError("the ground-truth surface has no points")
        bad = (self.part_index < 0) | (self.part_index >= len(self.part_names))
        if bad.any():
            raise ValueError(f"GT part indices outside 0..{len(self.part_names) - 1}: "
                             f"{sorted(set(self.part_index[bad].tolist()))[:5]}")

    @property
    def part_of_point(self) -> np.ndarray:
        """Part name per GT point (object array)."""
        return np.asarray(self.part_names, dtype=object)[self.part_index]

    @property
    def unique_part_names(self) -> list[str]:
        return list(dict.fromkeys(self.part_names))

    def without_support(self, margin_m: float = DEFAULT_SUPPORT_EXCLUSION_M,
                        table_top_z_m: float = TABLE_TOP_Z_M) -> "GroundTruthSurface":
        """The surface without the points within ``margin_m`` of the table top (the unobservable footprint)."""
        keep = self.points[:, 2] > table_top_z_m + margin_m
        return GroundTruthSurface(self.points[keep], self.part_index[keep], self.part_names)

    def tree(self):
        from scipy.spatial import cKDTree

        t = getattr(self, "_tree", None)
        if t is None:
            t = cKDTree(self.points)
            object.__setattr__(self, "_tree", t)
        return t


def load_gt_surface(path: str | Path, part_names: list[str] | None = None) -> GroundTruthSurface:
    """Read ``gt_surface.ply`` (points + integer ``part_id``); part names from ``part_names`` or the ``meta.json``
    next to it (``part_names`` key, as the twin writes it)."""
    import open3d as o3d

    path = Path(path)
    if not path.exists():
        raise MapLoadError(str(path), "ground-truth surface file not found (written by `roboseg sim snapshot` / "
                                      "`roboseg sim scan`)")
    pc = o3d.t.io.read_point_cloud(str(path))
    if "positions" not in pc.point or pc.point.positions.shape[0] == 0:
        raise MapLoadError(str(path), "no points could be read")
    if PART_ATTRIBUTE not in pc.point:
        raise MapLoadError(str(path), f"no {PART_ATTRIBUTE!r} vertex property: not a ground-truth surface")
    pts = pc.point.positions.numpy().astype(np.float64)
    idx = pc.point[PART_ATTRIBUTE].numpy().reshape(-1).astype(np.int64)
    if part_names is None:
        meta = path.parent / "meta.json"
        if not meta.exists():
            raise MapLoadError(str(path), "part names unknown: pass part_names or put meta.json next to it")
        try:
            part_names = list(json.loads(meta.read_text())["part_names"])
        except (ValueError, KeyError) as exc:
            raise MapLoadError(str(meta), f"no readable 'part_names': {exc}") from None
    return GroundTruthSurface(pts, idx, list(part_names))
