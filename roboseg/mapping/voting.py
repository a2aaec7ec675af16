"""Top-K voxel voting: temporal consensus of part masks over keyframes.

Votes are keyed by the TSDF's global voxel coordinate ``round(p / voxel_size)`` (the VoxelBlockGrid samples its
signed distance at integer multiples of the voxel size, so a surface point and the TSDF voxel nearest to it share
one key). They live in their own Open3D hash map ((x, y, z) int32 -> K instance ids + K counts) next to the TSDF rather
than inside the VoxelBlockGrid, so the semantic stream never locks the geometry stream: look-ups and inserts are
batched and O(1) per voxel; the per-voxel work is vectorised numpy on the hash map's value buffers.

Rules, exactly:

- **Instance association.** A mask of part ``l`` covering the voxel set V is absorbed by the existing instance of
  part ``l`` that is the current winner of the most voxels of V, if it wins at least ``min_overlap`` of the voxels
  of V that already have a part label (any part; voxels never voted or won by the background do not count, so a
  view that sees mostly new surface of a known part still joins it) and at least :data:`MIN_OVERLAP_VOXELS`;
  otherwise a new instance id of part ``l`` is allocated. If several same-part instances qualify, the mask spans
  them, so they are one part: all are merged into the one with the most votes (slot counts add up). Two
  separated "pot handle" masks therefore become two instances, one part seen again from a new view stays one
  instance (and one split by a segmenter in its first view heals), and a mask that mostly covers another part
  (a confusion) gets an instance of its own that loses its voxels to the consistent part.
- **One vote per covered voxel.** Each mask votes once in every voxel of V, however many pixels fall into it; two
  masks of one keyframe that land on the same instance still give it one vote per voxel.
- **Table update for instance i in a voxel.** If i holds a slot, its count increments. Otherwise, if a slot is
  free, i takes it with count 1. Otherwise (the table is full) i replaces the weakest slot other than the voxel's
  current winner (lowest count; among ties, the lowest slot index) and starts at 1 vote: the replaced votes are
  forgotten. With K = 1 the only slot is the winner, so the rule reduces to "last label wins".
- **Label.** A voxel's label is its highest-count id; ties go to the instance with more votes in the whole map
  (so a one-off confusion does not keep voxels it shares with the consistent part), the background losing ties,
  then to the lowest slot index. The reserved id
  :data:`BACKGROUND_ID` (votes of valid pixels outside every mask) wins like any other id and means "unlabelled".
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass

import numpy as np

log = logging.getLogger(__name__)

#: Reserved instance id of the background (pixels outside every mask). Part instances start at 1.
BACKGROUND_ID = 0
#: Slot marker of an unused (instance, count) pair.
EMPTY_SLOT = -1
#: Instance id of a point without a label (matches ``roboseg.mapping.io.UNLABELLED``).
NO_LABEL = -1
#: An instance must win at least this many of a mask's voxels to absorb it (whatever the share).
MIN_OVERLAP_VOXELS = 3

# Voxel coordinates are packed into one int64 key: 21 bits per axis, offset to be non-negative.
_BITS = 21
_OFFSET = 1 << (_BITS - 1)
_MASK = (1 << _BITS) - 1
_MAX_COORD = _OFFSET - 1


def pack_voxels(coords: np.ndarray) -> np.ndarray:
    """(N, 3) integer voxel coordinates -> (N,) int64 keys. Raises ValueError beyond +-2^20 voxels."""
    c = np.asarray(coords, dtype=np.int64)
    if c.size and (np.abs(c).max() > _MAX_COORD):
        raise ValueError(f"voxel coordinate beyond +-{_MAX_COORD}: points too far from the base frame origin")
    c = c + _OFFSET
    return (c[:, 0] << (2 * _BITS)) | (c[:, 1] << _BITS) | c[:, 2]


def unpack_voxels(keys: np.ndarray) -> np.ndarray:
    k = np.asarray(keys, dtype=np.int64)
    return np.stack([(k >> (2 * _BITS)) & _MASK, (k >> _BITS) & _MASK, k & _MASK], axis=1) - _OFFSET


@dataclass
class Instance:
    """A part instance: ``part`` name and the total number of votes cast for it."""

    id: int
    part: str
    votes: int = 0
    created_keyframe: int = -1


class VoxelVotes:
    """Per-voxel top-K (instance id, count) tables with instance association. Thread-safe (one internal lock)."""

    def __init__(self, voxel_size_m: float, top_k: int = 3, min_overlap: float = 0.2,
                 initial_capacity: int = 1 << 16):
        import open3d as o3d

        if voxel_size_m <= 0:
            raise ValueError(f"voxel_size_m must be positive, got {voxel_size_m}")
        if top_k < 1:
            raise ValueError(f"top_k must be at least 1, got {top_k}")
        if not 0 < min_overlap <= 1:
            raise ValueError(f"min_overlap must lie in (0, 1], got {min_overlap}")
        self.voxel_size_m = float(voxel_size_m)
        self.top_k = int(top_k)
        self.min_overlap = float(min_overlap)
        self._o3c = o3d.core
        # Keys: int32 (x, y, z) voxel coordinates (Open3D hashes packed int64 keys badly: ~30x slower finds).
        self._map = o3d.core.HashMap(initial_capacity, key_dtype=o3d.core.int32, key_element_shape=(3,),
                                     value_dtypes=(o3d.core.int32, o3d.core.int32),
                                     value_element_shapes=((self.top_k,), (self.top_k,)))
        self.instances: dict[int, Instance] = {}
        self.merged: dict[int, int] = {}  # merged instance id -> the id it was folded into
        self._next_id = BACKGROUND_ID + 1
        self._lock = threading.RLock()

    # --- keys ---------------------------------------------------------------------------------------------
    def voxel_keys(self, points_base: np.ndarray) -> np.ndarray:
        """Unique int64 voxel keys of points (N, 3) m in the base frame."""
        p = np.asarray(points_base, dtype=np.float64).reshape(-1, 3)
        return np.unique(pack_voxels(np.round(p / self.voxel_size_m)))

    def point_keys(self, points_base: np.ndarray) -> np.ndarray:
        """Voxel key of every point (not deduplicated)."""
        p = np.asarray(points_base, dtype=np.float64).reshape(-1, 3)
        return pack_voxels(np.round(p / self.voxel_size_m))

    def __len__(self) -> int:
        return int(self._map.size())

    # --- hash-map plumbing ------------------------------------------------------------------------------
    def _tensor(self, keys: np.ndarray):
        return self._o3c.Tensor(np.ascontiguousarray(unpack_voxels(keys), dtype=np.int32))

    def _rows(self, keys: np.ndarray, insert: bool) -> tuple[np.ndarray, np.ndarray]:
        """Buffer rows of ``keys`` (inserting empty tables for new ones if ``insert``) and a found-mask."""
        if len(keys) == 0:
            return np.zeros(0, np.int64), np.zeros(0, bool)
        t = self._tensor(keys)
        if insert:
            n = len(keys)
            self._map.insert(t, [self._o3c.Tensor(np.full((n, self.top_k), EMPTY_SLOT, np.int32)),
                                 self._o3c.Tensor(np.zeros((n, self.top_k), np.int32))])
        buf, found = self._map.find(t)
        return buf.numpy().astype(np.int64), found.numpy().astype(bool)

    def _tables(self) -> tuple[np.ndarray, np.ndarray]:
        """Views on the (capacity, K) id and count buffers (re-fetched: an insert may reallocate them)."""
        return self._map.value_tensor(0).numpy(), self._map.value_tensor(1).numpy()

    def _active_rows(self) -> np.ndarray:
        return self._map.active_buf_indices().numpy().astype(np.int64)

    def _winner_slot(self, ids: np.ndarray, counts: np.ndarray) -> np.ndarray:
        """Slot of the highest count per row; ties go to the instance with more votes in the whole map (then
        the lowest slot index); the background loses ties."""
        if len(ids) == 0:
            return np.zeros(0, np.int64)
        total = np.zeros(self._next_id + 1, np.float64)
        for i, inst in self.instances.items():
            total[i] = inst.votes
        # A tie-breaker strictly below one vote: counts decide, totals only break ties.
        tb = 0.5 * total / (total.max() + 1.0)
        score = np.where(ids == EMPTY_SLOT, -1.0, counts + tb[np.clip(ids, 0, None)])
        return score.argmax(axis=1)

    # --- voting -------------------------------------------------------------------------------------------
    def new_instance(self, part: str, keyframe: int = -1) -> int:
        with self._lock:
            iid = self._next_id
            self._next_id += 1
            self.instances[iid] = Instance(iid, part, 0, keyframe)
            return iid

    def associate(self, keys: np.ndarray, part: str, keyframe: int = -1) -> int:
        """The instance of ``part`` that absorbs a mask covering ``keys`` (unique), allocating one if none does
        (and merging same-part instances the mask spans, see the module rules)."""
        with self._lock:
            return self._settle(self._qualified(np.asarray(keys, dtype=np.int64), part), part, keyframe)

    def _qualified(self, keys: np.ndarray, part: str) -> list[int]:
        """Same-part instances winning enough of the mask's labelled voxels, most voxels first."""
        if len(keys) == 0:
            return []
        same_part = [i for i, inst in self.instances.items() if inst.part == part]
        if not same_part:
            return []
        rows, found = self._rows(keys, insert=False)
        rows = rows[found]
        if len(rows) == 0:
            return []
        ids, counts = self._tables()
        ids, counts = ids[rows], counts[rows]
        n = np.arange(len(rows))
        slot = self._winner_slot(ids, counts)
        win = ids[n, slot]
        labelled = win[(win > BACKGROUND_ID) & (counts[n, slot] > 0)]
        ours = labelled[np.isin(labelled, same_part)]
        if len(ours) == 0:
            return []
        tally = np.bincount(ours)
        need = max(self.min_overlap * len(labelled), MIN_OVERLAP_VOXELS)
        order = np.argsort(-tally, kind="stable")
        return [int(i) for i in order if tally[i] >= need]

    def _settle(self, qualified: list[int], part: str, keyframe: int) -> int:
        """The id a mask votes for: a new instance if none qualified, else the qualified one with the most votes,
        into which the other qualified instances (spanned by the same mask: one part) are merged."""
        alive = list(dict.fromkeys(self.resolve(i) for i in qualified))
        alive = [i for i in alive if i in self.instances]
        if not alive:
            return self.new_instance(part, keyframe)
        keep = max(alive, key=lambda i: (self.instances[i].votes, -i))
        for other in alive:
            if other != keep:
                self.merge(other, keep)
        return keep

    def resolve(self, instance_id: int) -> int:
        """The surviving id of an instance that may have been merged into another."""
        while instance_id in self.merged:
            instance_id = self.merged[instance_id]
        return instance_id

    def merge(self, source: int, target: int) -> None:
        """Fold instance ``source`` into ``target`` (same part): in every voxel its votes join target's slot."""
        with self._lock:
            if source == target:
                return
            a, b = self.instances[target], self.instances[source]
            if a.part != b.part:
                raise ValueError(f"cannot merge instance {source} ({b.part!r}) into {target} ({a.part!r})")
            rows = self._active_rows()
            ids_all, counts_all = self._tables()
            ids, counts = ids_all[rows], counts_all[rows]
            is_src, is_dst = ids == source, ids == target
            touched = is_src.any(axis=1)
            both = touched & is_dst.any(axis=1)
            n = np.nonzero(both)[0]
            if len(n):
                src_slot, dst_slot = is_src[n].argmax(axis=1), is_dst[n].argmax(axis=1)
                counts[n, dst_slot] += counts[n, src_slot]
                ids[n, src_slot] = EMPTY_SLOT
                counts[n, src_slot] = 0
            only = touched & ~both
            ids[only] = np.where(ids[only] == source, target, ids[only])
            ids_all[rows], counts_all[rows] = ids, counts
            a.votes += b.votes
            del self.instances[source]
            self.merged[source] = target
            log.debug("merged instance %d into %d (%s): one mask spanned both", source, target, a.part)

    def add_votes(self, keys: np.ndarray, instance_id: int) -> None:
        """One vote for ``instance_id`` in every voxel of ``keys`` (must be unique), by the table rule above."""
        with self._lock:
            keys = np.asarray(keys, dtype=np.int64)
            if len(keys) == 0:
                return
            if instance_id != BACKGROUND_ID and instance_id not in self.instances:
                raise KeyError(f"unknown instance id {instance_id}")
            rows, _ = self._rows(keys, insert=True)
            ids_all, counts_all = self._tables()
            ids, counts = ids_all[rows], counts_all[rows]
            n = np.arange(len(rows))
            hit = ids == instance_id
            has = hit.any(axis=1)
            free = ids == EMPTY_SLOT
            has_free = free.any(axis=1)
            if self.top_k > 1:
                # Never evict the current winner when the table is full (K = 1: the only slot is replaced).
                masked = counts.astype(np.int64)
                masked[n, self._winner_slot(ids, counts)] = np.iinfo(np.int64).max
                weakest = masked.argmin(axis=1)
            else:
                weakest = np.zeros(len(rows), np.int64)
            slot = np.where(has, hit.argmax(axis=1), np.where(has_free, free.argmax(axis=1), weakest))
            new_count = np.where(has, counts[n, slot] + 1, 1).astype(np.int32)
            ids[n, slot] = instance_id
            counts[n, slot] = new_count
            ids_all[rows] = ids
            counts_all[rows] = counts
            if instance_id != BACKGROUND_ID:
                self.instances[instance_id].votes += len(keys)

    def vote_masks(self, masks: list[tuple[str, np.ndarray]], background_keys: np.ndarray | None = None,
                   keyframe: int = -1) -> list[int]:
        """Vote one keyframe: ``masks`` = [(part name, unique voxel keys)], associated against the map as it was
        before this keyframe; masks landing on one instance are merged (one vote per voxel). Returns the instance
        id of each mask. ``background_keys`` (voxels seen outside every mask) vote :data:`BACKGROUND_ID`.
        """
        with self._lock:
            plans = [self._qualified(np.asarray(k, np.int64), part) for part, k in masks]
            out = [self._settle(q, part, keyframe) for (part, _), q in zip(masks, plans)]
            out = [self.resolve(i) for i in out]
            for iid in dict.fromkeys(out):
                keys = [np.asarray(k, np.int64) for (_, k), i in zip(masks, out) if i == iid]
                self.add_votes(np.unique(np.concatenate(keys)) if len(keys) > 1 else keys[0], iid)
            if background_keys is not None and len(background_keys):
                self.add_votes(np.asarray(background_keys, np.int64), BACKGROUND_ID)
            return out

    # --- queries ------------------------------------------------------------------------------------------
    def table(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ids (N, K), counts (N, K), found (N,)) for voxel keys; missing voxels read as empty tables."""
        with self._lock:
            keys = np.asarray(keys, dtype=np.int64)
            rows, found = self._rows(keys, insert=False)
            ids_all, counts_all = self._tables()
            ids = np.full((len(keys), self.top_k), EMPTY_SLOT, np.int32)
            counts = np.zeros((len(keys), self.top_k), np.int32)
            ids[found], counts[found] = ids_all[rows[found]], counts_all[rows[found]]
            return ids, counts, found

    def winners(self, keys: np.ndarray, exclude: set[int] | frozenset = frozenset()) -> tuple[np.ndarray, np.ndarray]:
        """Winning (id, count) per voxel key; id -1 / count 0 where the voxel holds no (non-excluded) votes."""
        ids, counts, _ = self.table(keys)
        if exclude:
            drop = np.isin(ids, list(exclude))
            ids = np.where(drop, EMPTY_SLOT, ids)
            counts = np.where(drop, 0, counts)
        n = np.arange(len(ids))
        slot = self._winner_slot(ids, counts)
        win_id, win_count = ids[n, slot], counts[n, slot]
        none = (win_id == EMPTY_SLOT) | (win_count <= 0)
        return np.where(none, NO_LABEL, win_id), np.where(none, 0, win_count)

    def label_points(self, points_base: np.ndarray, *, search_radius_m: float = 0.0,
                     exclude: set[int] | frozenset = frozenset()) -> np.ndarray:
        """Instance id per point (-1 unlabelled, background included).

        A point whose own voxel holds no (non-excluded) votes takes the winner of the nearest voted voxel within
        ``search_radius_m`` (0: none). TSDF surface points can sit a few voxels from every voted voxel where a
        surface was only closed by fusion (the unseen underside of a thin handle); they belong to the part
        around them, or stay unlabelled when the nearest evidence is background.
        """
        from scipy.spatial import cKDTree

        p = np.asarray(points_base, dtype=np.float64).reshape(-1, 3)
        coords = np.round(p / self.voxel_size_m).astype(np.int64)
        win, cnt = self.winners(pack_voxels(coords), exclude)
        miss = np.nonzero(cnt == 0)[0]
        if search_radius_m > 0 and len(miss):
            with self._lock:
                rows = self._active_rows()
                vox = self._map.key_tensor().numpy()[rows].astype(np.int64)
            vwin, vcnt = self.winners(pack_voxels(vox), exclude)
            voted = vcnt > 0
            if voted.any():
                tree = cKDTree(vox[voted] * self.voxel_size_m)
                d, j = tree.query(p[miss], distance_upper_bound=search_radius_m)
                ok = np.isfinite(d)
                win[miss[ok]] = vwin[voted][j[ok]]
        return np.where(win == BACKGROUND_ID, NO_LABEL, win).astype(np.int32)

    def voxel_counts(self, exclude: set[int] | frozenset = frozenset(),
                     min_z_m: float | None = None) -> dict[int, int]:
        """Number of voxels each instance wins (background excluded); only voxels above ``min_z_m`` if given."""
        with self._lock:
            rows = self._active_rows()
            if min_z_m is not None:
                z = self._map.key_tensor().numpy()[rows, 2] * self.voxel_size_m
                rows = rows[z > min_z_m]
            ids_all, counts_all = self._tables()
            ids, counts = ids_all[rows], counts_all[rows]
        if exclude:
            drop = np.isin(ids, list(exclude))
            ids = np.where(drop, EMPTY_SLOT, ids)
            counts = np.where(drop, 0, counts)
        n = np.arange(len(rows))
        slot = self._winner_slot(ids, counts)
        win = ids[n, slot]
        win = win[(win > BACKGROUND_ID) & (counts[n, slot] > 0)]
        tally = np.bincount(win, minlength=self._next_id) if len(win) else np.zeros(self._next_id, np.int64)
        return {i: int(tally[i]) for i in self.instances}

    def small_instances(self, min_voxels: int, min_fraction: float = 0.0,
                        min_z_m: float | None = None) -> set[int]:
        """Instances winning fewer than ``min_voxels`` voxels, or fewer than ``min_fraction`` of the voxels of the
        largest instance of the same part (dropped at export), counting only voxels above ``min_z_m`` (the table
        top: a spurious mask on the table is no object part). Iterated until stable, since dropping one can hand
        its voxels to another."""
        dropped: set[int] = set()
        while True:
            counts = self.voxel_counts(dropped, min_z_m)
            largest: dict[str, int] = {}
            for i, c in counts.items():
                if i not in dropped:
                    part = self.instances[i].part
                    largest[part] = max(largest.get(part, 0), c)
            new = {i for i, c in counts.items() if i not in dropped
                   and (c < min_voxels or c < min_fraction * largest[self.instances[i].part])}
            if not new:
                return dropped
            dropped |= new
