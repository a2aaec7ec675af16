"""Part assignment of grasp candidates: which map instance lies between the fingers.

For every candidate, the cloud points inside its closing region (grasp frame ``x in [-depth, 0]``,
``|y| <= width / 2``, ``|z| <= height / 2``; see ``roboseg.grasping.grasp``) vote with their instance id. The
dominant instance wins if it holds at least ``min_share`` of *all* points in the region (unlabelled points count
against it, so a grasp over unlabelled surface stays unknown) and at least ``min_labelled_points`` votes; otherwise
the candidate is "unknown" (instance -1, part None). One KD-tree ball query per candidate finds the points near
its region (the box is cut into slices along y, one small ball per slice); the box test and the vote are
vectorised over all candidates at once.
"""

from __future__ import annotations

import itertools
import logging
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from roboseg.grasping.config import AssignmentConfig
from roboseg.grasping.grasp import Grasp, grasp_matrices

log = logging.getLogger(__name__)

UNKNOWN_INSTANCE = -1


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
        self.tree = cKDTree(self.points) if len(self.points) else None
        unnamed = sorted(set(np.unique(self.instance_ids[self.instance_ids >= 0]).tolist())
                         - set(self.part_of_instance))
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
        empty = AssignmentArrays(np.full(m, UNKNOWN_INSTANCE, np.int64), np.zeros(m), np.zeros(m, np.int64),
                                 np.zeros(m, np.int64))
        if m == 0 or self.tree is None:
            return empty
        R = T[:, :3, :3]
        origin = T[:, :3, 3]
        # cover each (long, flat) box with slices along y, one small ball query per slice; a point counts only in
        # the slice its y falls in, so nothing is counted twice
        n_sl = np.maximum(1, np.ceil(w / np.maximum(np.maximum(d, h), 1e-6))).astype(np.int64)
        cand_sl = np.repeat(np.arange(m), n_sl)
        j = np.arange(len(cand_sl)) - np.repeat(np.cumsum(n_sl) - n_sl, n_sl)
        sl_w = w[cand_sl] / n_sl[cand_sl]
        y0 = -w[cand_sl] / 2.0 + j * sl_w
        centre = (origin[cand_sl] - R[cand_sl, :, 0] * (d[cand_sl] / 2.0)[:, None]
                  + R[cand_sl, :, 1] * (y0 + sl_w / 2.0)[:, None])
        radius = 0.5 * np.sqrt(sl_w ** 2 + d[cand_sl] ** 2 + h[cand_sl] ** 2) + 1e-9
        hits = self.tree.query_ball_point(centre, radius, return_sorted=False)
        counts = np.fromiter((len(x) for x in hits), dtype=np.int64, count=len(hits))
        if counts.sum() == 0:
            return empty
        sl = np.repeat(np.arange(len(hits)), counts)
        idx = np.fromiter(itertools.chain.from_iterable(hits), dtype=np.int64, count=int(counts.sum()))
        cand = cand_sl[sl]
        local = np.einsum("pi,pij->pj", self.points[idx] - origin[cand], R[cand])
        last = j[sl] == n_sl[cand] - 1
        inside = ((local[:, 0] >= -d[cand]) & (local[:, 0] <= 0.0) & (np.abs(local[:, 2]) <= h[cand] / 2.0)
                  & (local[:, 1] >= y0[sl]) & ((local[:, 1] < y0[sl] + sl_w[sl]) | (last & (local[:, 1] <= w[cand]
                                                                                         / 2.0))))
        cand, idx = cand[inside], idx[inside]
        n_points = np.bincount(cand, minlength=m)
        ids = self.instance_ids[idx]
        lab = ids >= 0
        n_labelled = np.bincount(cand[lab], minlength=m)
        instance = np.full(m, UNKNOWN_INSTANCE, np.int64)
        share = np.zeros(m)
        if lab.any():
            c, i = cand[lab], ids[lab]
            key = c * (int(i.max()) + 1) + i
            uniq, votes = np.unique(key, return_counts=True)
            kc, ki = uniq // (int(i.max()) + 1), uniq % (int(i.max()) + 1)
            # best instance per candidate: most votes, ties to the lower id (deterministic)
            order = np.lexsort((ki, -votes, kc))
            kc, ki, votes = kc[order], ki[order], votes[order]
            first = np.ones(len(kc), bool)
            first[1:] = kc[1:] != kc[:-1]
            kc, ki, votes = kc[first], ki[first], votes[first]
            s = votes / np.maximum(n_points[kc], 1)
            ok = (s >= self.cfg.min_share) & (votes >= self.cfg.min_labelled_points)
            named = np.fromiter((int(x) in self.part_of_instance for x in ki), dtype=bool, count=len(ki))
            ok &= named
            share[kc] = s
            instance[kc[ok]] = ki[ok]
        return AssignmentArrays(instance, share, n_points, n_labelled)

    def assign(self, grasps: list[Grasp]) -> list[Grasp]:
        """The candidates with ``part``, ``instance_id`` and ``part_share`` filled in (same order)."""
        if not grasps:
            return []
        res = self.assign_arrays(grasp_matrices(grasps), [g.width_m for g in grasps],
                                 [g.depth_m for g in grasps], [g.height_m for g in grasps])
        out = []
        for g, inst, s in zip(grasps, res.instance, res.share):
            if inst == UNKNOWN_INSTANCE:
                out.append(replace(g, part=None, instance_id=None, part_share=float(s)))
            else:
                out.append(replace(g, part=self.part_of_instance[int(inst)], instance_id=int(inst),
                                   part_share=float(s)))
        return out


def coverage(grasps: list[Grasp]) -> float:
    """Share of candidates assigned to a known part [-] (0 for no candidates)."""
    if not grasps:
        return 0.0
    return sum(g.part is not None for g in grasps) / len(grasps)
