"""Ground-truth-derived labelled clouds: a simulated stand-in for mapper output, for tests and benchmarks.

The object's exact surface (``roboseg.objects.sample_surface``) placed on the table, Gaussian noise, a partial
view (only points facing at least one of a few camera directions survive, as a scan from those sides would see),
a ring of unlabelled table points, and one instance per part (instance id = part index). It is labelled as
ground truth in logs; real maps come from ``roboseg map``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from roboseg.cell import TABLE_TOP_Z_M
from roboseg.geometry.transforms import Transform
from roboseg.objects import ObjectSpec, sample_surface
from roboseg.objects.placement import random_placement

log = logging.getLogger(__name__)

UNLABELLED = -1
# Default camera directions (unit vectors from the object towards the camera): a scan cap above the object.
DEFAULT_VIEW_ELEVATION_RAD = np.radians(45.0)
DEFAULT_VIEW_AZIMUTHS = 5
# A surface point is seen from a view if its normal is within this angle of the view direction.
VISIBLE_ANGLE_RAD = np.radians(80.0)
TABLE_COLOUR = (120, 110, 100)


@dataclass
class LabelledCloud:
    """points/normals (N, 3) base frame [m]; instance_ids (N,) int32 (-1 table); colours (N, 3) uint8."""

    points: np.ndarray
    normals: np.ndarray
    instance_ids: np.ndarray
    colours: np.ndarray
    part_of_instance: dict[int, str]
    T_base_obj: Transform
    spec: ObjectSpec

    def to_map_data(self):
        from roboseg.mapping.io import InstanceInfo, MapData

        instances = {}
        for i, name in self.part_of_instance.items():
            n = int(np.count_nonzero(self.instance_ids == i))
            if n:
                instances[i] = InstanceInfo(i, name, n, n)
        return MapData(self.points, self.colours, self.instance_ids, instances,
                       {"source": "ground-truth surface sample (simulated stand-in for a mapper output)"})


def view_directions(n_azimuths: int = DEFAULT_VIEW_AZIMUTHS,
                    elevation_rad: float = DEFAULT_VIEW_ELEVATION_RAD) -> np.ndarray:
    """Unit vectors towards cameras on a ring at ``elevation_rad``, plus one straight above."""
    az = 2 * np.pi * np.arange(n_azimuths) / max(n_azimuths, 1)
    ring = np.stack([np.cos(az) * np.cos(elevation_rad), np.sin(az) * np.cos(elevation_rad),
                     np.full_like(az, np.sin(elevation_rad))], axis=1)
    return np.concatenate([ring, [[0.0, 0.0, 1.0]]])


def labelled_object_cloud(spec: ObjectSpec, n_points: int, rng: np.random.Generator, *,
                          T_base_obj: Transform | None = None, noise_m: float = 0.001,
                          views: np.ndarray | None = None, table_margin_m: float = 0.05,
                          table_spacing_m: float = 0.005) -> LabelledCloud:
    """A labelled cloud of ``spec`` (about ``n_points`` object points before the view cut), see module docstring.

    views: (V, 3) directions towards the cameras (default :func:`view_directions`); None-like empty -> all points.
    """
    T = T_base_obj if T_base_obj is not None else random_placement(spec, rng)
    s = sample_surface(spec, n_points, rng).transformed(T)
    views = view_directions() if views is None else np.asarray(views, dtype=np.float64).reshape(-1, 3)
    keep = np.ones(len(s), bool)
    if len(views):
        v = views / np.linalg.norm(views, axis=1, keepdims=True)
        keep = (s.normals @ v.T).max(axis=1) >= np.cos(VISIBLE_ANGLE_RAD)
    pts = s.points[keep] + rng.normal(0.0, noise_m, (int(keep.sum()), 3))
    nrm = s.normals[keep]
    ids = s.part_index[keep].astype(np.int32)
    cols = np.array([[int(255 * c) for c in spec.parts[i].rgba[:3]] for i in ids], dtype=np.uint8).reshape(-1, 3)
    # table ring around the footprint, unlabelled
    lo, hi = s.points[:, :2].min(axis=0) - table_margin_m, s.points[:, :2].max(axis=0) + table_margin_m
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0], table_spacing_m), np.arange(lo[1], hi[1], table_spacing_m))
    table = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, TABLE_TOP_Z_M)], axis=1)
    table = table + rng.normal(0.0, noise_m, table.shape)
    out = LabelledCloud(np.concatenate([pts, table]),
                        np.concatenate([nrm, np.tile([0.0, 0.0, 1.0], (len(table), 1))]),
                        np.concatenate([ids, np.full(len(table), UNLABELLED, np.int32)]),
                        np.concatenate([cols, np.tile(np.array(TABLE_COLOUR, np.uint8), (len(table), 1))]),
                        {i: p.name for i, p in enumerate(spec.parts)}, T, spec)
    log.info("ground-truth labelled cloud of %s: %d object points (%d views), %d table points", spec.name,
             len(pts), len(views), len(table))
    return out
