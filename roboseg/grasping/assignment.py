"""Part assignment of grasp candidates: which map instance lies between the fingers.

For every candidate, the cloud points inside its closing region (grasp frame ``x in [-depth, 0]``,
``|y| <= width / 2``, ``|z| <= height / 2``; see ``roboseg.grasping.grasp``) vote with their instance id. The
dominant instance wins if it holds at least ``min_share`` of *all* points in the region (unlabelled points count
against it, so a grasp over unlabelled surface stays unknown) and at least ``min_labelled_points`` votes; otherwise
the candidate is "unknown" (instance -1, part None).

Speed: the cloud is sorted once into a hashed grid of ``grid_cell_m`` cells (the spatial index, built in
``PartIndex``). For all candidates at once, the cells of each region's axis-aligned bounding box are enumerated and
kept where the cell can touch the region (separating-axis test on the box axes, and the cell centre within half a
cell diagonal of the box); the points of the kept cells are gathered as contiguous runs of the sorted cloud (float32,
relative to the grid corner: ~10 nm rounding at the box faces), tested against the box in the grasp frame (one
small matrix product per candidate) and counted with one ``bincount``. No per-point Python objects are made, so
the cost grows with the number of (candidate, nearby point) pairs only. The result does not depend on the cell
size; ``tests/test_grasp.py`` checks it against a brute-force box test.
"""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass

import numpy as np

from roboseg.grasping.config import AssignmentConfig
from roboseg.grasping.grasp import Grasp, grasp_matrices

log = logging.getLogger(__name__)

UNKNOWN_INSTANCE = -1
# Relative slack of the cell-near-box test (floating point): a cell is never dropped by rounding.
_NEAR_SLACK = 1e-9


@dataclass(frozen=True)
class AssignmentArrays:
    """Per-candidate results. instance: winning instance id or -1; share: its share of region points [-];
    n_points: points in the closing region; n_labelled: labelled points among them."""

    instance: np.ndarray
    share: np.ndarray
    n_points: np.ndarray
    n_labelled: np.ndarray


def _check_cloud(points, instance_ids) -> tuple[np.ndarray, np.ndarray]:
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must be an (N, 3) array in metres, got shape {pts.shape}")
    ids = np.asarray(instance_ids)
    if ids.shape != (pts.shape[0],):
        raise ValueError(f"instance_ids must have one entry per point ({pts.shape[0]}), got shape {ids.shape}")
    if not np.issubdtype(ids.dtype, np.integer):
        raise ValueError(f"instance_ids must be integers (-1 = unlabelled), got dtype {ids.dtype}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("points contain NaN or infinite coordinates; drop them before indexing grasps")
    return pts, ids.astype(np.int64)


def _ragged(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For groups of the given sizes: (group of each element, index of the element within its group)."""
    total = int(counts.sum())
    owner = np.repeat(np.arange(len(counts)), counts)
    within = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    return owner, within


class _CellGrid:
    """The cloud sorted by grid cell: occupied cell keys (sorted), their first point and point count."""

    def __init__(self, points: np.ndarray, cell_m: float):
        self.cell = float(cell_m)
        self.lo = points.min(axis=0)
        ijk = np.floor((points - self.lo) / self.cell).astype(np.int64)
        self.dims = ijk.max(axis=0) + 1
        key = self.key(ijk[:, 0], ijk[:, 1], ijk[:, 2])
        self.order = np.argsort(key, kind="stable")
        self.keys, self.start, self.count = np.unique(key[self.order], return_index=True, return_counts=True)
        self.points = points[self.order]
        self.points32 = (self.points - self.lo).astype(np.float32)

    def key(self, i, j, k):
        return (i * self.dims[1] + j) * self.dims[2] + k

    def near_cells(self, R: np.ndarray, centre: np.ndarray, half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(candidate, occupied-cell position) pairs, grouped by candidate, for every occupied cell that can touch
        the box of each candidate (rotation R (M, 3, 3) whose columns are the box axes, centre (M, 3), half-extents
        (M, 3) along those axes)."""
        s = self.cell
        reach = np.einsum("mij,mj->mi", np.abs(R), half)  # half-size of each box's axis-aligned bounding box
        c0 = np.maximum(np.floor((centre - reach - self.lo) / s).astype(np.int64), 0)
        c1 = np.minimum(np.floor((centre + reach - self.lo) / s).astype(np.int64), self.dims - 1)
        n = np.maximum(c1 - c0 + 1, 0)
        per = n.prod(axis=1)
        cand, k = _ragged(per)
        nx, ny = np.repeat(n[:, 0], per), np.repeat(n[:, 1], per)
        ix = k % nx
        rest = k // nx
        iy, iz = rest % ny, rest // ny
        # box-frame coordinates of the cell centres: first cell's + ix, iy, iz steps along the base axes
        first = np.einsum("mji,mj->mi", R, self.lo + (c0 + 0.5) * s - centre)
        # a cell can touch the box only if (separating axes) its projection onto every box axis overlaps the
        # box's, and its centre lies within half a cell diagonal of the box
        cube = 0.5 * s * np.abs(R).sum(axis=1) * (1.0 + _NEAR_SLACK)  # the cell's projection radius per box axis
        d2 = np.zeros(len(cand))
        near = np.ones(len(cand), bool)
        for a in range(3):
            la = (np.repeat(first[:, a], per) + ix * np.repeat(s * R[:, 0, a], per)
                  + iy * np.repeat(s * R[:, 1, a], per) + iz * np.repeat(s * R[:, 2, a], per))
            out = np.maximum(np.abs(la) - np.repeat(half[:, a], per), 0.0)
            near &= out <= np.repeat(cube[:, a], per)
            d2 += out * out
        near &= d2 <= 0.75 * s * s * (1.0 + _NEAR_SLACK)
        cand = cand[near]
        key = self.key(np.repeat(c0[:, 0], per)[near] + ix[near], np.repeat(c0[:, 1], per)[near] + iy[near],
                       np.repeat(c0[:, 2], per)[near] + iz[near])
        pos = np.minimum(np.searchsorted(self.keys, key), len(self.keys) - 1)
        occupied = self.keys[pos] == key
        return cand[occupied], pos[occupied]


class PartIndex:
    """A labelled cloud (base frame) prepared for assigning grasps to parts.

    points: (N, 3) metres; instance_ids: (N,) int, -1 = unlabelled; part_of_instance: instance id -> part name.
    """

    def __init__(self, points, instance_ids, part_of_instance: dict[int, str], cfg: AssignmentConfig | None = None):
        self.points, self.instance_ids = _check_cloud(points, instance_ids)
        self.part_of_instance = {int(k): str(v) for k, v in part_of_instance.items()}
        self.cfg = cfg or AssignmentConfig()
        if self.cfg.voxel_m > 0 and len(self.points):
            # one point per voxel (the first in cloud order): shares of a uniformly thinned cloud are unchanged
            key = np.floor(self.points / self.cfg.voxel_m).astype(np.int64)
            _, first = np.unique(key, axis=0, return_index=True)
            first = np.sort(first)
            self.points, self.instance_ids = self.points[first], self.instance_ids[first]
        self.grid = _CellGrid(self.points, self.cfg.grid_cell_m) if len(self.points) else None
        # instance ids as compact labels 1..K in grid order (0 = unlabelled), for one bincount vote
        self.instances = np.unique(self.instance_ids[self.instance_ids >= 0])
        if self.grid is not None:
            ids = self.instance_ids[self.grid.order]
            self._label = np.where(ids >= 0, np.searchsorted(self.instances, ids) + 1, 0)
        unnamed = sorted(set(self.instances.tolist()) - set(self.part_of_instance))
        if unnamed:
            log.warning("instances %s have labelled points but no part name; they count as unknown", unnamed)

    @property
    def n_labelled(self) -> int:
        return int(np.count_nonzero(self.instance_ids >= 0))

    def assign_arrays(self, T_base_grasp: np.ndarray, width_m, depth_m, height_m) -> AssignmentArrays:
        """Vectorised assignment of M candidates given as (M, 4, 4) poses and (M,) region sizes [m]."""
        T = np.asarray(T_base_grasp, dtype=np.float64).reshape(-1, 4, 4)
        m = T.shape[0]
        w, d, h = (np.broadcast_to(np.asarray(v, dtype=np.float64), (m,)) for v in (width_m, depth_m, height_m))
        instance = np.full(m, UNKNOWN_INSTANCE, np.int64)
        empty = AssignmentArrays(instance, np.zeros(m), np.zeros(m, np.int64), np.zeros(m, np.int64))
        if m == 0 or self.grid is None:
            return empty
        R, origin = T[:, :3, :3], T[:, :3, 3]
        half = np.stack([d, w, h], axis=1) / 2.0
        centre = origin - R[:, :, 0] * half[:, :1]  # the closing region's centre
        cand, pos = self.grid.near_cells(R, centre, half)
        runs = self.grid.count[pos]
        n_pairs = np.bincount(cand, weights=runs, minlength=m).astype(np.int64)
        if n_pairs.sum() == 0:
            return empty
        # point index (into the sorted cloud) of every (candidate, nearby point) pair, grouped by candidate
        idx = np.arange(int(runs.sum())) + np.repeat(self.grid.start[pos] - (np.cumsum(runs) - runs), runs)
        bounds = np.concatenate([[0], np.cumsum(n_pairs)])
        # box bounds shifted by the origin in the grasp frame: local = p @ R - origin @ R
        o_local = np.einsum("mi,mij->mj", origin - self.grid.lo, R)
        # float32 coordinates relative to the grid corner halve the memory traffic of the gather (rounding:
        # ~10 nm at the box faces, far below any sensor's resolution)
        lo = (np.stack([-d, -w / 2.0, -h / 2.0], axis=1) + o_local).astype(np.float32)
        hi = (np.stack([np.zeros(m), w / 2.0, h / 2.0], axis=1) + o_local).astype(np.float32)
        near = self.grid.points32[idx]
        R32 = R.astype(np.float32)
        inside = np.empty(len(idx), bool)
        for c in np.nonzero(n_pairs)[0]:  # one small product per candidate: its points in its grasp frame
            a, b = bounds[c], bounds[c + 1]
            local = near[a:b] @ R32[c]
            x, y, z = local[:, 0], local[:, 1], local[:, 2]
            inside[a:b] = ((x >= lo[c, 0]) & (x <= hi[c, 0]) & (y >= lo[c, 1]) & (y <= hi[c, 1])
                           & (z >= lo[c, 2]) & (z <= hi[c, 2]))
        owner = np.repeat(np.arange(m), n_pairs)[inside]
        k1 = len(self.instances) + 1
        votes = np.bincount(owner * k1 + self._label[idx[inside]], minlength=m * k1).reshape(m, k1)
        n_points = votes.sum(axis=1)
        n_labelled = n_points - votes[:, 0]
        share = np.zeros(m)
        if k1 > 1:
            best = votes[:, 1:].argmax(axis=1)  # most votes, ties to the lower instance id
            top = votes[np.arange(m), best + 1]
            share = top / np.maximum(n_points, 1)
            best_id = self.instances[best]
            named = np.isin(best_id, np.fromiter(self.part_of_instance, dtype=np.int64))
            ok = (top > 0) & (share >= self.cfg.min_share) & (top >= self.cfg.min_labelled_points) & named
            instance[ok] = best_id[ok]
        return AssignmentArrays(instance, share, n_points, n_labelled)

    def assign(self, grasps: list[Grasp]) -> list[Grasp]:
        """The candidates with ``part``, ``instance_id`` and ``part_share`` filled in (same order)."""
        if not grasps:
            return []
        res = self.assign_arrays(grasp_matrices(grasps), [g.width_m for g in grasps],
                                 [g.depth_m for g in grasps], [g.height_m for g in grasps])
        out = []
        for g, inst, s in zip(grasps, res.instance.tolist(), res.share.tolist()):
            known = inst != UNKNOWN_INSTANCE
            out.append(_with_part(g, self.part_of_instance[inst] if known else None, inst if known else None, s))
        return out


def _with_part(g: Grasp, part: str | None, instance_id: int | None, share: float) -> Grasp:
    """A copy of an (already validated) grasp with its part fields set; cheaper than ``dataclasses.replace``,
    which re-runs the validation of every field (it dominated the assignment of 1,000 candidates)."""
    out = copy.copy(g)
    object.__setattr__(out, "part", part)
    object.__setattr__(out, "instance_id", instance_id)
    object.__setattr__(out, "part_share", share)
    return out


def coverage(grasps: list[Grasp]) -> float:
    """Share of candidates assigned to a known part [-] (0 for no candidates)."""
    if not grasps:
        return 0.0
    return sum(g.part is not None for g in grasps) / len(grasps)
