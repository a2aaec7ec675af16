"""Built-in antipodal grasp proposer for parallel-jaw grippers (works on any cloud: simulated or real).

Pipeline (all vectorised with NumPy, one KD-tree for the cloud):
1. Drop table points (z below ``table_z + table_band``), thin the cloud to ``voxel_m`` (Open3D) and estimate
   normals (Open3D, hybrid radius search) unless the caller supplies them. Normals need no consistent sign.
2. Contact seeds: one random point per ``seed_spacing_m`` cell, so small parts (handles) get seeds as well as
   large ones; at most ``max_seeds`` cells, drawn with a weight that grows with how much the normals turn inside
   the cell (a handle tube beside a large smooth pot wall keeps its seeds), topped up with random points on small
   objects (seeded generator: the result is deterministic for a seed).
3. Contact axes: march from each seed along +n and -n; the first surface met (KD-tree nearest point within a
   voxel of the ray) is the opposite contact q if both normals lie in the friction cone about the axis p->q and
   the gripper can open that wide ("pair"); the last surface met within reach, past a gap, gives a grasp that
   clamps everything in between ("outer": both arms of a loop handle). Thin parts (blades, rims) also get a
   candidate across their local centroid ("thin") and edge to edge ("edge"). Seeds on tilted flanks (hexagonal or
   chamfered handles, cones) get a level axis clamped at the object's extremes along it ("level"). Level axes too
   low for a top-down grasp over the table are also tried higher up the same flanks ("+lift").
4. Frames: for every contact axis, ``approach_directions`` approach directions around it (the first one as close
   to top-down as the axis allows) and each of ``insertion_depths_m`` (fingertips that far past the contact line).
5. Rejection: the space each finger goes into must be free, not the inside of a solid (from there, some ray must
   leave the cloud's bounding box without crossing the dilated occupied voxels); the fingers must keep
   ``fingertip_clearance_m`` from the table, the palm and wrist ``table_clearance_m``; both fingers need contacts
   (at least ``contact_overlap_m`` behind the fingertips, ``edge_contact_overlap_m`` on a sheet's edge); then, for
   those frames only, the palm and wrist (snug spheres looked up in the cloud's Euclidean distance field) and the fingers (an
   exact box test, as the motion planner's collision checker does it) must keep ``collision_margin_m`` from the
   cloud outside the closing region.
6. Score in [0, 1] = weighted antipodality (share of the points at both fingers whose normals lie in the friction
   cone), contact support (such points at both fingers) and clearance (gap around the fingers), times the torque
   term (``_torque_score``): the weight's torque about an off-centre grasp (centre of mass: the cloud centroid)
   against what the pads resist, the pressure couple over the spread of their contact points and torsional
   friction. A bar whose own axis is the torque axis rolls between flat pads (a pot held by the middle of its side
   handle tips away); one clamped across it does not. The same term ranks the frames of each axis before the
   collision tests.
7. Greedy pose NMS (translation and rotation radius; a grasp turned half a turn about its approach is the same
   grasp), refilled with a smaller radius when fewer than ``min_candidates`` survive, and the top N, best first.

Known limits: on a single-sided (partial) view of a solid the unseen inside looks free, so thin-part candidates can
sit there, and surfaces the scan never saw (the underside of an arch handle) cannot be avoided; full scans (the
mapper's) have fewer such holes. Nothing beyond the table and the cloud is known.
"""

from __future__ import annotations

import itertools
import logging
import time

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from roboseg.grasping.config import GraspConfig
from roboseg.grasping.grasp import BASE_FRAME, GRASP_FRAME, Grasp, frame_from_axes
from roboseg.grasping.proposer import GraspProposer, check_points
from roboseg.geometry.transforms import Transform

log = logging.getLogger(__name__)

# Fewer points than this after table removal and thinning cannot carry a grasp.
MIN_CLOUD_POINTS = 10
# Ray marching step along contact normals, in voxels; the KD-tree hit radius, in voxels (covers the gaps of a
# voxel-thinned surface, whose points are at most a voxel diagonal apart).
RAY_STEP_VOXELS = 0.5
RAY_HIT_RADIUS_VOXELS = 0.8
# A sheet point is on the sheet's edge when its neighbours' centroid is this fraction of the radius off it.
EDGE_OFFSET_FRACTION = 0.25
# Candidates narrower than this are widened to it (a sheet has no measurable thickness) [m].
MIN_CONTACT_WIDTH_M = 0.002
# Opening beyond the contacts that must remain on each side, past the contact tolerance [m].
MIN_FINGER_GAP_M = 0.002
# Gripper boxes are covered by spheres about this far apart (fingers / palm and wrist) [m]; the distance field
# of the cloud then checks them cheaply.
FINGER_SPHERE_SPACING_M = 0.010
PALM_SPHERE_SPACING_M = 0.02
WRIST_SPHERE_SPACING_M = 0.03
# Free-space test: occupancy-grid dilation (cells) and escape directions (unit vectors, both signs of these).
ESCAPE_DILATION_CELLS = 1
_ESCAPE_AXES = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1], [1, 1, -1], [1, -1, 1], [1, -1, -1]], float)
ESCAPE_DIRECTIONS = np.concatenate([_ESCAPE_AXES, -_ESCAPE_AXES]) / np.linalg.norm(
    np.concatenate([_ESCAPE_AXES, -_ESCAPE_AXES]), axis=1, keepdims=True)
ESCAPE_DIRECTIONS = ESCAPE_DIRECTIONS[np.argsort(-ESCAPE_DIRECTIONS[:, 2], kind="stable")]  # upwards first
# Expected contact support: this fraction of a fully sampled finger pad counts as full support.
SUPPORT_REFERENCE_FRACTION = 0.25
# Closing axes within this angle of vertical start their approach directions along the clamped bar [rad]; a patch
# counts as a bar above this elongation [-].
VERTICAL_AXIS_RAD = np.radians(30.0)
MIN_BAR_ELONGATION = 0.5
# Seed cells are drawn with weight SEED_FLAT_WEIGHT + (1 - largest eigenvalue of the cell's normal scatter): a
# flat cell has weight SEED_FLAT_WEIGHT, a cell on a 6 mm handle tube ~0.2 [-].
SEED_FLAT_WEIGHT = 0.02
# Lifted contact lines clear the table by this much more than the minimum [m].
LIFT_SLACK_M = 0.0005
# Axis kinds are short strings ("pair", "outer", "thin", "edge", "level", with "+lift" for lifted copies).
KIND_DTYPE = "<U16"
# A contact patch counts as at least this long in the torque term (a point contact still holds a little) [m].
MIN_PATCH_EXTENT_M = 0.001
# Chunk size (pairs) of the vectorised per-candidate neighbourhoods, to bound memory.
PAIR_CHUNK = 2_000_000


def _normalise(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)


def _ball_pairs(tree: cKDTree, centres: np.ndarray, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(centre index, point index) for all points within radii[k] of centres[k]."""
    if len(centres) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    hits = tree.query_ball_point(centres, radii, return_sorted=False)
    counts = np.fromiter((len(h) for h in hits), dtype=np.int64, count=len(hits))
    total = int(counts.sum())
    idx = np.fromiter(itertools.chain.from_iterable(hits), dtype=np.int64, count=total)
    return np.repeat(np.arange(len(centres)), counts), idx


def _cover_box(centre, half, spacing: float, snug: bool = False) -> tuple[np.ndarray, float]:
    """Sphere centres (n, 3) and one radius covering the box (centre, half-extents) [m], one sphere per sub-box of
    about ``spacing``. The radius is the sub-box half-diagonal (the union contains the box), or with ``snug`` the
    half-diagonal of its two smaller sides (faces bulge less; the sub-box corners are left out)."""
    half = np.asarray(half, dtype=np.float64)
    n = np.maximum(1, np.round(2.0 * half / spacing)).astype(int)
    axes = [np.linspace(-h + h / k, h - h / k, k) for h, k in zip(half, n)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3) + np.asarray(centre)
    sub = half / n
    return grid, float(np.linalg.norm(np.sort(sub)[:2]) if snug else np.linalg.norm(sub))


def _gripper_spheres(g) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Gripper collision spheres in (u from the fingertips along the approach, y, z) [m].

    Fingers: on the finger mid-plane, y = +1 / -1 (scaled by the mid-plane offset per candidate); the exact box
    test (``AntipodalProposer._fingers_clear``) has the last word on them. Palm and wrist: absolute y, snug spheres
    (a bulging cover would reject grasps whose palm passes close to the object, as beside a pot's side handle).
    Returns finger centres (F, 3), radii (F,), body centres (B, 3), radii (B,).
    """
    f, fr = _cover_box((-g.finger_depth_m / 2, 0.0, 0.0), (g.finger_depth_m / 2, 0.0, g.finger_height_m / 2),
                       FINGER_SPHERE_SPACING_M)
    fr = float(np.hypot(fr, g.finger_thickness_m / 2))
    f = np.concatenate([f + [0, 1, 0], f + [0, -1, 0]])  # y = 0 +/- 1 (scaled by the mid-plane offset)
    palm, pr = _cover_box((-g.finger_depth_m - g.palm_depth_m / 2, 0.0, 0.0),
                          (g.palm_depth_m / 2, g.palm_width_m / 2, g.palm_height_m / 2), PALM_SPHERE_SPACING_M,
                          snug=True)
    body = [palm]
    radii = [np.full(len(palm), pr)]
    if g.wrist_length_m > 0:
        wrist, wr = _cover_box((-g.finger_depth_m - g.palm_depth_m - g.wrist_length_m / 2, 0.0, 0.0),
                               (g.wrist_length_m / 2, g.wrist_width_m / 2, g.wrist_width_m / 2),
                               WRIST_SPHERE_SPACING_M, snug=True)
        body.append(wrist)
        radii.append(np.full(len(wrist), wr))
    return f, np.full(len(f), fr), np.concatenate(body), np.concatenate(radii)


class _Grid:
    """Occupancy grid of a cloud with its distance field (m) and a free-space (escape) test.

    Lookups go through ``scipy.ndimage.map_coordinates`` (order 0: the value of the cell a point falls in)."""

    def __init__(self, P: np.ndarray, cell: float, pad: float, floor_z: float):
        self.cell = cell
        self.floor_z = floor_z
        self.lo = P.min(axis=0) - pad
        self.dims = np.ceil((P.max(axis=0) + pad - self.lo) / cell).astype(int) + 1
        occ = np.zeros(self.dims, bool)
        ijk = np.floor((P - self.lo) / cell).astype(int)
        occ[ijk[:, 0], ijk[:, 1], ijk[:, 2]] = True
        self.edt = (ndimage.distance_transform_edt(~occ) * cell).astype(np.float32)
        self.solid = ndimage.binary_dilation(occ, iterations=ESCAPE_DILATION_CELLS).astype(np.uint8)

    def _lookup(self, volume: np.ndarray, q: np.ndarray, outside: float) -> np.ndarray:
        coords = ((q.reshape(-1, 3) - self.lo) / self.cell - 0.5).T  # cell centres sit at integer coordinates
        return ndimage.map_coordinates(volume, coords, order=0, mode="constant", cval=outside, prefilter=False)

    def distance(self, q: np.ndarray) -> np.ndarray:
        """Distance (m) from each query point's cell to the nearest occupied cell; inf outside the grid (the grid
        pad exceeds every collision sphere, so outside means free)."""
        return self._lookup(self.edt, q, np.inf).reshape(q.shape[:-1])

    def escape_free(self, test: np.ndarray) -> np.ndarray:
        """True where a test point is outside the solid: it is not in an occupied (dilated) cell and some ray from
        it leaves the grid without entering one or going below the floor (the table is solid too)."""
        free = np.zeros(len(test), bool)
        if len(test) == 0:
            return free
        step = self.cell * (2 * ESCAPE_DILATION_CELLS)  # the dilated shell is thicker than a step
        ts = np.arange(0, int(np.ceil(np.linalg.norm(self.dims) * self.cell / step)) + 1) * step
        free = self._lookup(self.solid, test, 0) == 0  # not in an occupied cell
        open_ = np.nonzero(free)[0]
        free[:] = False
        # one direction at a time, only for the points no earlier direction let out (most leave upwards)
        for direction in ESCAPE_DIRECTIONS:
            if len(open_) == 0:
                break
            samp = test[open_, None, :] + direction[None, None, :] * ts[None, :, None]
            hit = self._lookup(self.solid, samp, 0).reshape(samp.shape[:-1]).astype(bool)
            hit |= samp[..., 2] < self.floor_z
            out = ~hit.any(axis=1)
            free[open_[out]] = True
            open_ = open_[~out]
        return free


class AntipodalProposer(GraspProposer):
    """Antipodal contact-pair sampling with gripper collision checks (module docstring)."""

    name = "antipodal"

    def __init__(self, cfg: GraspConfig | None = None):
        super().__init__(cfg)
        self.last_timing: dict[str, float] = {}
        self.last_counts: dict[str, int] = {}

    # ------------------------------------------------------------------------------------------
    def propose(self, points, colours=None, *, normals=None, rng: np.random.Generator | None = None) -> list[Grasp]:
        t0 = time.perf_counter()
        a = self.cfg.antipodal
        rng = rng if rng is not None else np.random.default_rng(self.cfg.seed)
        pts, _, nrm = check_points(points, colours, normals)
        above = pts[:, 2] > self.cfg.table_z_m + a.table_band_m
        pts = pts[above]
        nrm = None if nrm is None else nrm[above]
        if len(pts) < MIN_CLOUD_POINTS:
            log.info("antipodal: %d points above the table, too few for a grasp", len(pts))
            return []
        P, N = self._prepare(pts, nrm)
        if len(P) < MIN_CLOUD_POINTS:
            return []
        tree = cKDTree(P)
        f_uyz, f_r, b_uyz, b_r = _gripper_spheres(self.cfg.gripper)
        grid = _Grid(P, a.voxel_m, pad=float(max(f_r.max(), b_r.max())) + 2 * a.voxel_m, floor_z=self.cfg.table_z_m)
        t1 = time.perf_counter()
        seeds = self._seeds(P, N, rng)
        C1, Y1, W1, outer = self._pairs(P, N, tree, seeds)
        (C2, Y2, W2), (C3, Y3, W3, E3) = self._thin(P, N, tree, seeds)
        C4, Y4, W4, E4 = self._level(P, N, tree, seeds)
        C = np.concatenate([C1, C2, C3, C4])
        Y = np.concatenate([Y1, Y2, Y3, Y4])
        level = np.abs(Y[:, 2]) < np.sin(a.level_snap_rad)
        Y[level, 2] = 0.0
        Y = _normalise(Y)
        Wp = np.concatenate([W1, W2, W3, W4])
        kind = np.concatenate([np.where(outer, "outer", "pair"), np.full(len(C2), "thin"), np.full(len(C3), "edge"),
                               np.full(len(C4), "level")]).astype(KIND_DTYPE)
        # antipodality decided per axis (edge and level axes), NaN = from the contact points' normals
        axis_cos = np.concatenate([np.full(len(C1) + len(C2), np.nan), E3, E4])
        C, Y, Wp, kind, axis_cos = self._lifted(C, Y, Wp, kind, axis_cos)
        t2 = time.perf_counter()
        self.last_counts = {"points": len(P), "seeds": len(seeds), "pairs": len(C1) - int(outer.sum()),
                            "outer": int(outer.sum()), "thin": len(C2), "edge": len(C3), "level": len(C4),
                            "lifted": int(np.count_nonzero(np.char.endswith(kind, "+lift")))}
        grasps = self._evaluate(P, N, tree, grid, C, Y, Wp, kind, axis_cos)
        t3 = time.perf_counter()
        self.last_timing = {"prepare_s": t1 - t0, "contacts_s": t2 - t1, "evaluate_s": t3 - t2,
                            "total_s": t3 - t0}
        log.info("antipodal: %d points -> %d thinned, %d seeds, %d contact axes (%d pairs, %d thin), "
                 "%d grasps in %.3f s", len(pts), len(P), len(seeds), len(C), len(C1), len(C2), len(grasps),
                 t3 - t0)
        return grasps

    # --- 1. cloud preparation -------------------------------------------------------------------
    def _prepare(self, pts: np.ndarray, nrm: np.ndarray | None):
        import open3d as o3d

        a = self.cfg.antipodal
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
        if nrm is not None:
            pcd.normals = o3d.utility.Vector3dVector(_normalise(np.asarray(nrm, dtype=np.float64)))
        down = pcd.voxel_down_sample(a.voxel_m)
        if nrm is None:
            down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=a.normal_radius_m,
                                                                      max_nn=a.normal_max_nn))
        return np.asarray(down.points), _normalise(np.asarray(down.normals))

    # --- 2. seeds ----------------------------------------------------------------------------
    def _seeds(self, P: np.ndarray, N: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Seed point indices: one random point per ``seed_spacing_m`` cell. With more cells than ``max_seeds``,
        cells are drawn with a weight that grows with how much the surface normal turns inside them (handles,
        rims, edges and other thin or curved parts, where parallel jaws find a hold), so a large smooth wall does
        not take the seeds a small handle needs; fewer cells are topped up with random points."""
        a = self.cfg.antipodal
        cell = np.floor(P / a.seed_spacing_m).astype(np.int64)
        cell -= cell.min(axis=0)
        span = cell.max(axis=0) + 1
        # one integer per cell, in the lexicographic (x, y, z) order np.unique(axis=0) would give, but faster
        _, inv = np.unique((cell[:, 0] * span[1] + cell[:, 1]) * span[2] + cell[:, 2], return_inverse=True)
        inv = inv.reshape(-1)
        order = np.lexsort((rng.random(len(P)), inv))
        first = np.ones(len(order), bool)
        first[1:] = inv[order][1:] != inv[order][:-1]
        seeds = order[first]  # one per cell, cell order
        if len(seeds) > a.max_seeds:
            n_cells = len(seeds)
            count = np.bincount(inv, minlength=n_cells).astype(np.float64)
            # normal scatter per cell (sign-free): its largest eigenvalue is 1 on a flat patch, less where the
            # normals turn; 1 - largest is the cell's curvature weight
            scatter = np.empty((n_cells, 3, 3))
            for r, c in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)):
                scatter[:, r, c] = scatter[:, c, r] = np.bincount(inv, weights=N[:, r] * N[:, c], minlength=n_cells)
            turn = 1.0 - np.linalg.eigvalsh(scatter / count[:, None, None])[:, -1]
            w = SEED_FLAT_WEIGHT + np.clip(turn, 0.0, None)
            return np.sort(rng.choice(seeds, a.max_seeds, replace=False, p=w / w.sum()))
        seeds = np.sort(seeds)
        # small objects: top up with further random points, so they get as many tries as large ones
        rest = np.setdiff1d(np.arange(len(P)), seeds)
        extra = min(len(rest), a.max_seeds - len(seeds))
        if extra > 0:
            seeds = np.sort(np.concatenate([seeds, rng.choice(rest, extra, replace=False)]))
        return seeds

    def _max_contact_width(self) -> float:
        a, g = self.cfg.antipodal, self.cfg.gripper
        return g.max_opening_m - 2.0 * (a.contact_tolerance_m + MIN_FINGER_GAP_M)

    # --- 3. contact axes -----------------------------------------------------------------------
    def _pairs(self, P, N, tree, seeds):
        a = self.cfg.antipodal
        w_max = self._max_contact_width()
        step = a.voxel_m * RAY_STEP_VOXELS
        ts = np.arange(a.min_width_m, w_max + step, step)
        p, n = P[seeds], N[seeds]
        dirs = np.stack([n, -n], axis=1)  # (S, 2, 3)
        samples = p[:, None, None, :] + dirs[:, :, None, :] * ts[None, None, :, None]
        dist, j = tree.query(samples.reshape(-1, 3), k=1, distance_upper_bound=a.voxel_m * RAY_HIT_RADIUS_VOXELS)
        S, T = len(seeds), len(ts)
        hit = np.isfinite(dist).reshape(S, 2, T)
        j = np.where(hit.reshape(-1), j, 0).reshape(S, 2, T)
        # opposite contacts: the first surface met along each ray, and ("outer") the last one within the gripper's
        # reach when a gap lies between them: the fingers then clamp everything in between (both arms of a loop
        # handle, a stack of parts); the free-space and collision tests reject it where a finger would be inside
        first = hit.argmax(axis=2)  # (S, 2)
        last = T - 1 - hit[..., ::-1].argmax(axis=2)
        any_hit = hit.any(axis=2)
        after = ~hit & (np.arange(T) > first[..., None])
        gap = after.any(axis=2) & (after.argmax(axis=2) < last)
        cos_cone = np.cos(a.friction_cone_rad)
        out_c, out_y, out_w, out_outer = [], [], [], []
        for sel, is_outer in ((first, False), (last, True)):
            q_idx = np.take_along_axis(j, sel[..., None], axis=2)[..., 0]
            d = P[q_idx] - p[:, None, :]
            length = np.linalg.norm(d, axis=-1)
            dh = d / np.maximum(length, 1e-12)[..., None]
            ok = (any_hit & (length >= a.min_width_m) & (length <= w_max)
                  & (np.abs(np.sum(n[:, None, :] * dh, axis=-1)) >= cos_cone)
                  & (np.abs(np.sum(N[q_idx] * dh, axis=-1)) >= cos_cone))
            if is_outer:
                ok &= gap
            s_i, d_i = np.nonzero(ok)
            out_c.append(0.5 * (p[s_i] + P[q_idx[s_i, d_i]]))
            out_y.append(dh[s_i, d_i])
            out_w.append(length[s_i, d_i])
            out_outer.append(np.full(len(s_i), is_outer))
        return (np.concatenate(out_c), np.concatenate(out_y), np.concatenate(out_w), np.concatenate(out_outer))

    def _level(self, P, N, tree, seeds):
        """Level contact axes for parallel flat pads on tilted surfaces (prisms, chamfered bars, cones).

        Flat pads closing along a horizontal axis touch the object where it sticks out furthest along that axis
        (a hexagonal handle's edges, a chamfered bar's flats), whatever the surface normals are there. For each
        seed whose normal is tilted between ``level_snap_rad`` and ``level_max_tilt_rad`` from horizontal, the
        horizontal projection h of the normal is the axis; the object's points in a tube of ``level_tube_m``
        around the horizontal line through the seed give the extremes along h (the two contacts, within the
        gripper's reach and ``finger_clearance_m`` of the first surface met along the line). The axis carries its
        own antipodality: the angle between h and the line joining the two extreme contact patches (they must lie
        within the friction cone of each other, as for any two-contact grasp).

        Returns (centres, axes, widths, axis_cos).
        """
        a = self.cfg.antipodal
        empty = (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0))
        p, n = P[seeds], N[seeds]
        tilt = np.abs(n[:, 2])
        sel = np.nonzero((tilt > np.sin(a.level_snap_rad)) & (tilt < np.sin(a.level_max_tilt_rad)))[0]
        if len(sel) == 0:
            return empty
        p = p[sel]
        h = _normalise(np.concatenate([n[sel, :2], np.zeros((len(sel), 1))], axis=1))
        w_max = self._max_contact_width()
        step = a.voxel_m * RAY_STEP_VOXELS
        ts = np.arange(a.min_width_m, w_max + step, step)
        dirs = np.stack([h, -h], axis=1)
        samples = p[:, None, None, :] + dirs[:, :, None, :] * ts[None, None, :, None]
        dist, _ = tree.query(samples.reshape(-1, 3), k=1, distance_upper_bound=a.voxel_m * RAY_HIT_RADIUS_VOXELS)
        hit = np.isfinite(dist).reshape(len(sel), 2, len(ts))
        side = hit.any(axis=2)
        # the ray into the object: the one that meets a surface first (if both do)
        first = np.where(side, hit.argmax(axis=2), len(ts))
        into = np.argmin(first, axis=1)
        reach = ts[np.minimum(first[np.arange(len(sel)), into], len(ts) - 1)]
        ok = side.any(axis=1)
        if not ok.any():
            return empty
        p, h, reach = p[ok], h[ok] * np.where(into[ok] == 0, 1.0, -1.0)[:, None], reach[ok]
        # the tube: points within level_tube_m of the line, from finger_clearance_m behind the seed to that much
        # beyond the first surface met
        ext = a.finger_clearance_m
        centre = p + h * (reach / 2.0)[:, None]
        radius = np.sqrt((reach / 2.0 + ext) ** 2 + 2.0 * a.level_tube_m ** 2)
        k, idx = _ball_pairs(tree, centre, radius)
        rel = P[idx] - p[k]
        t = np.einsum("ij,ij->i", rel, h[k])
        perp = rel - t[:, None] * h[k]
        inside = (np.abs(perp[:, 2]) <= a.level_tube_m) & (np.linalg.norm(perp[:, :2], axis=1) <= a.level_tube_m)
        inside &= (t >= -ext) & (t <= reach[k] + ext)
        k, idx, t = k[inside], idx[inside], t[inside]
        m = len(p)
        lo, hi = np.full(m, np.inf), np.full(m, -np.inf)
        np.minimum.at(lo, k, t)
        np.maximum.at(hi, k, t)
        band = max(a.contact_tolerance_m, a.voxel_m)
        at_lo = t <= lo[k] + band
        at_hi = t >= hi[k] - band

        def centroid(mask):
            cnt = np.bincount(k[mask], minlength=m).astype(np.float64)
            c = np.stack([np.bincount(k[mask], weights=P[idx[mask], d], minlength=m) for d in range(3)], axis=1)
            return c / np.maximum(cnt, 1.0)[:, None], cnt

        c_lo, n_lo = centroid(at_lo)
        c_hi, n_hi = centroid(at_hi)
        width = hi - lo
        good = ((n_lo >= a.min_contact_points) & (n_hi >= a.min_contact_points) & np.isfinite(width)
                & (width >= a.min_width_m) & (width <= w_max))
        if not good.any():
            return empty
        join = c_hi[good] - c_lo[good]
        axis_cos = np.abs(np.sum(_normalise(join) * h[good], axis=1))
        keep = axis_cos >= np.cos(a.friction_cone_rad)
        centres = 0.5 * (c_lo[good] + c_hi[good])[keep]
        return centres, h[good][keep], width[good][keep], axis_cos[keep]

    def _lifted(self, C, Y, Wp, kind, axis_cos):
        """Add lifted copies of level axes that sit too low for a top-down grasp over the table.

        On an object lying flat (a knife handle, a screwdriver), the contact line found at a seed's height may be so
        low that even the shallowest fingertip insertion would put the fingertips closer to the table than
        ``fingertip_clearance_m``. The same flanks can be clamped higher up: the copy moves the contact line up to
        where the shallowest insertion just clears the table (at most ``max_lift_m``); the contact counts of
        the closing region then decide whether there is still something to clamp there.
        """
        a = self.cfg.antipodal
        d_min = min(a.insertion_depths_m)
        need = self.cfg.table_z_m + a.fingertip_clearance_m + d_min + LIFT_SLACK_M - C[:, 2]
        lift = (np.abs(Y[:, 2]) < 1e-9) & (need > 0.0) & (need <= a.max_lift_m)
        if not lift.any():
            return C, Y, Wp, kind, axis_cos
        up = C[lift].copy()
        up[:, 2] += need[lift]
        return (np.concatenate([C, up]), np.concatenate([Y, Y[lift]]), np.concatenate([Wp, Wp[lift]]),
                np.concatenate([kind, np.char.add(kind[lift], "+lift")]).astype(KIND_DTYPE),
                np.concatenate([axis_cos, axis_cos[lift]]))

    def _thin(self, P, N, tree, seeds):
        """Candidates on thin structures (local extent along the normal below ``thin_max_width_m``).

        * across the sheet, through its local centroid ("thin"; flat faces of solids qualify too, and the free-space
          test rejects them, since one finger would be inside);
        * across the sheet's width, edge to edge ("edge"; a blade lying flat): at a sheet boundary the neighbours'
          centroid is off the seed in the tangent plane, the edge normal points away from it, and the opposite edge
          is where the sheet ends when marching across it. Point normals of a sheet say nothing about its edges,
          so these axes carry their own antipodality (edge normals at both ends vs. the axis).

        Returns (centres, axes, widths) of the thin ones and (centres, axes, widths, edge_cos) of the edge ones.
        """
        a = self.cfg.antipodal
        p, n = P[seeds], N[seeds]
        S = len(seeds)
        k, idx = _ball_pairs(tree, p, np.full(S, a.normal_radius_m))
        rel = P[idx] - p[k]
        proj = np.sum(rel * n[k], axis=1)
        lo = np.full(S, np.inf)
        hi = np.full(S, -np.inf)
        np.minimum.at(lo, k, proj)
        np.maximum.at(hi, k, proj)
        thickness = hi - lo
        sheet = thickness <= a.thin_max_width_m
        sel = np.nonzero(sheet)[0]
        thin = (p[sel] + n[sel] * (0.5 * (hi[sel] + lo[sel]))[:, None], n[sel].copy(),
                np.maximum(thickness[sel], MIN_CONTACT_WIDTH_M))

        # edges: in-plane offset of the neighbours' centroid
        count = np.bincount(k, minlength=S).astype(np.float64)
        tangent = rel - proj[:, None] * n[k]
        off = np.stack([np.bincount(k, weights=tangent[:, d], minlength=S) for d in range(3)], axis=1)
        off /= np.maximum(count, 1)[:, None]
        off_len = np.linalg.norm(off, axis=1)
        edge = sheet & (off_len > EDGE_OFFSET_FRACTION * a.normal_radius_m)
        e_idx = np.nonzero(edge)[0]
        empty = (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0))
        if len(e_idx) == 0:
            return thin, empty
        e_out = -off[e_idx] / off_len[e_idx, None]  # outward edge normal at the seed
        w_max = self._max_contact_width()
        step = a.voxel_m * RAY_STEP_VOXELS
        ts = np.arange(step, w_max + step, step)
        samples = p[e_idx, None, :] - e_out[:, None, :] * ts[None, :, None]
        dist, j = tree.query(samples.reshape(-1, 3), k=1, distance_upper_bound=a.voxel_m * RAY_HIT_RADIUS_VOXELS)
        hit = np.isfinite(dist).reshape(len(e_idx), len(ts))
        first_miss = np.where((~hit).any(axis=1), (~hit).argmax(axis=1), len(ts))
        ok = (first_miss >= 2) & (first_miss < len(ts))  # the sheet ends within the gripper's reach
        ok &= ts[np.maximum(first_miss - 1, 0)] >= a.min_width_m
        if not ok.any():
            return thin, empty
        e_idx, e_out, first_miss = e_idx[ok], e_out[ok], first_miss[ok]
        j = j.reshape(-1, len(ts))[ok]
        q = P[j[np.arange(len(e_idx)), first_miss - 1]]
        # edge normal at the far end, from its own neighbourhood, flattened into the seed's sheet plane
        kq, iq = _ball_pairs(tree, q, np.full(len(q), a.normal_radius_m))
        nq = n[e_idx]
        relq = P[iq] - q[kq]
        tq = relq - np.sum(relq * nq[kq], axis=1)[:, None] * nq[kq]
        cq = np.stack([np.bincount(kq, weights=tq[:, d], minlength=len(q)) for d in range(3)], axis=1)
        e_far = _normalise(-cq)
        axis = _normalise(q - p[e_idx])  # from the seed's edge across the sheet to the far edge
        edge_cos = np.minimum(np.abs(np.sum(e_out * axis, axis=1)), np.abs(np.sum(e_far * axis, axis=1)))
        width = np.linalg.norm(q - p[e_idx], axis=1)
        return thin, (0.5 * (p[e_idx] + q), axis, width, edge_cos)

    # --- 4.-7. frames, checks, score, NMS --------------------------------------------------------
    def _evaluate(self, P, N, tree, grid: "_Grid", C, Y, Wp, kind, axis_cos) -> list[Grasp]:
        a, g = self.cfg.antipodal, self.cfg.gripper
        tol = a.contact_tolerance_m
        clearance = np.minimum(a.finger_clearance_m, (g.max_opening_m - Wp) / 2.0)
        w_open = Wp + 2.0 * clearance
        # the fingers go into free space (not the inside of a solid), and the gripper can open wide enough
        offs = (w_open / 2.0 + g.finger_thickness_m / 2.0)[:, None]
        free = grid.escape_free(np.concatenate([C + Y * offs, C - Y * offs]))
        ok_axis = (free[: len(C)] & free[len(C):]) & (clearance >= tol + MIN_FINGER_GAP_M)
        ok_axis &= ~(axis_cos < np.cos(a.friction_cone_rad))  # edge axes whose edges are not antipodal
        C, Y, Wp, w_open, kind, axis_cos = (C[ok_axis], Y[ok_axis], Wp[ok_axis], w_open[ok_axis], kind[ok_axis],
                                            axis_cos[ok_axis])
        K = len(C)
        self.last_counts["axes_free"] = K
        if K == 0:
            return []
        depths = np.sort(np.asarray(a.insertion_depths_m, dtype=np.float64))
        n_phi, n_d = a.approach_directions, len(depths)
        phis = 2.0 * np.pi * np.arange(n_phi) / n_phi
        h2 = g.finger_height_m / 2.0
        margin = max(a.finger_clearance_m, 1e-6)  # clearance scoring range

        # basis around each axis: e1 = the world "down" direction projected off the axis (phi = 0 is top-down)
        down = np.array([0.0, 0.0, -1.0])
        e1 = down - (Y @ down)[:, None] * Y
        degenerate = np.linalg.norm(e1, axis=1) < 1e-3
        alt = np.array([1.0, 0.0, 0.0])
        e1[degenerate] = alt - (Y[degenerate] @ alt)[:, None] * Y[degenerate]
        # a (near-)vertical closing axis has no top-down approach: start the approaches along the clamped bar
        # instead, so that one runs along it and one across it (along a pot's side handle, past its arms)
        bar, elongation = self._bars(P, tree, C)
        along_bar = bar - np.sum(bar * Y, axis=1)[:, None] * Y
        use_bar = ((np.abs(Y[:, 2]) > np.cos(VERTICAL_AXIS_RAD)) & (elongation > MIN_BAR_ELONGATION)
                   & (np.linalg.norm(along_bar, axis=1) > 0.5))
        e1[use_bar] = along_bar[use_bar]
        e1 = _normalise(e1)
        e2 = np.cross(Y, e1)

        # --- grasped surface near the two contacts: the points that can lie in a finger's contact band, from one
        # small ball at each contact (on its own side of the contact centre, so nothing is counted twice)
        band = max(tol, a.voxel_m)
        radius = np.full(K, float(np.sqrt((band + tol) ** 2 + depths.max() ** 2 + h2 ** 2)))
        ks, js, sides = [], [], []
        for sign in (1.0, -1.0):
            k, j = _ball_pairs(tree, C + Y * (sign * Wp / 2.0)[:, None], radius)
            ks.append(k)
            js.append(j)
            sides.append(np.full(len(k), sign))
        k_idx, j_idx, side = np.concatenate(ks), np.concatenate(js), np.concatenate(sides)
        rel = P[j_idx] - C[k_idx]
        yv = np.einsum("ij,ij->i", rel, Y[k_idx])
        own = np.where(side > 0, yv > 0, yv <= 0)
        k_idx, j_idx, rel, yv = k_idx[own], j_idx[own], rel[own], yv[own]
        order = np.argsort(k_idx, kind="stable")  # grouped by axis, as one ball query per axis would give
        k_idx, j_idx, rel, yv = k_idx[order], j_idx[order], rel[order], yv[order]
        av = np.einsum("ij,ij->i", rel, e1[k_idx])
        bv = np.einsum("ij,ij->i", rel, e2[k_idx])
        ny = np.abs(np.einsum("ij,ij->i", N[j_idx], Y[k_idx]))
        in_y = np.abs(yv) <= (Wp / 2.0 + tol)[k_idx]
        plus = in_y & (yv >= (Wp / 2.0 - band)[k_idx])
        minus = in_y & (yv <= -(Wp / 2.0 - band)[k_idx])
        # contact points: in the band at a finger and with a normal inside the friction cone about the axis
        aligned = ny >= np.cos(a.friction_cone_rad)

        cs, sn = np.cos(phis), np.sin(phis)
        # --- contact counts per frame: band points at each finger inside the closing region. Along the approach a
        # contact must lie at least contact_overlap_m behind the fingertips (a pad grazing a surface with its tip
        # edge holds nothing; noise alone puts points there). A point that counts at one depth counts at every
        # larger one: bin it at the smallest, then cumsum.
        u_s = cs[:, None] * av[None] + sn[:, None] * bv[None]  # (n_phi, pairs), towards the fingertips
        overlap = np.where(np.char.startswith(kind, "edge"), min(a.edge_contact_overlap_m, a.contact_overlap_m),
                           a.contact_overlap_m)[k_idx]
        u = np.maximum(-u_s, u_s + overlap[None])
        in_z = np.abs(sn[:, None] * av[None] - cs[:, None] * bv[None]) <= h2
        d_first = np.searchsorted(depths, u, side="left")
        inside = in_z & (d_first < n_d)
        key = (np.arange(n_phi)[:, None] * K + k_idx[None]) * n_d + d_first

        def count(mask):
            m = inside & mask[None]
            c = np.bincount(key[m], minlength=n_phi * K * n_d).reshape(n_phi, K, n_d).cumsum(axis=2)
            return c.transpose(0, 2, 1).astype(np.float64)

        n_plus, n_minus = count(plus), count(minus)
        s_plus, s_minus = count(plus & aligned), count(minus & aligned)
        # edge and level axes: every band point at each finger is a contact (their normals say nothing there)
        by_axis = np.isfinite(axis_cos)[None, None, :]
        s_plus = np.where(by_axis, n_plus, s_plus)
        s_minus = np.where(by_axis, n_minus, s_minus)
        # torque the weight puts on each frame, and the pads' resistance to it from the spread of their contacts
        s_torque = self._torque_score(P, C, Y, rel, k_idx, plus, minus, aligned | np.isfinite(axis_cos)[k_idx],
                                      inside, key, (n_phi, K, n_d), counts=(s_plus, s_minus))
        table_ok = self._table_ok(C, Y, e1, e2, phis, depths, w_open)
        contact_ok = (s_plus >= a.min_contact_points) & (s_minus >= a.min_contact_points)

        # --- gripper as spheres (fingers, palm, wrist), checked against the cloud's distance field, only for the
        # frames that clear the table and have contacts at both fingers (the costly part), and of those only the
        # best frames_per_axis of each axis by their score so far (every axis keeps its chances, so small parts
        # keep theirs)
        antip0 = np.minimum(s_plus / np.maximum(n_plus, 1), s_minus / np.maximum(n_minus, 1))
        antip0 = np.where(by_axis, 1.0, antip0)
        prelim = np.where(table_ok & contact_ok, antip0 * s_torque + np.minimum(s_plus, s_minus) / np.maximum(
            a.min_contact_points, 1) * 1e-3, -np.inf)  # antipodality (torque-weighted) first, support breaks ties
        flat = prelim.reshape(n_phi * n_d, K)
        n_keep = min(a.frames_per_axis, flat.shape[0])
        best = np.argpartition(-flat, n_keep - 1, axis=0)[:n_keep] if n_keep < flat.shape[0] else \
            np.broadcast_to(np.arange(flat.shape[0])[:, None], flat.shape)
        sel = np.zeros_like(flat, dtype=bool)
        np.put_along_axis(sel, best, True, axis=0)
        sel &= np.isfinite(flat)
        pi, di, ki = np.nonzero(sel.reshape(n_phi, n_d, K))
        self.last_counts.update(frames=int(table_ok.size), table_clear=int(table_ok.sum()),
                                contacts=int(contact_ok.sum()), checked=len(ki))
        if len(ki) == 0:
            return []
        f_uyz, f_r, b_uyz, b_r = _gripper_spheres(g)
        n_f = len(f_r)
        sph_u = np.concatenate([f_uyz[:, 0], b_uyz[:, 0]])
        sph_z = np.concatenate([f_uyz[:, 2], b_uyz[:, 2]])
        sph_r = np.concatenate([f_r, b_r])
        y_finger = w_open / 2.0 + g.finger_thickness_m / 2.0  # finger mid-plane, per axis
        sph_y = np.concatenate([f_uyz[None, :, 1] * y_finger[:, None], np.broadcast_to(b_uyz[:, 1], (K, len(b_r)))],
                               axis=1)  # (K, S)
        xf = cs[pi, None] * e1[ki] + sn[pi, None] * e2[ki]  # (F, 3) approach of each checked frame
        zf = sn[pi, None] * e1[ki] - cs[pi, None] * e2[ki]
        origin = C[ki] + xf * depths[di][:, None]  # fingertips
        clear = np.empty((len(ki), len(sph_r)))
        for c0 in range(0, len(ki), max(1, PAIR_CHUNK // (3 * len(sph_r)))):
            sl = slice(c0, c0 + max(1, PAIR_CHUNK // (3 * len(sph_r))))
            centres = (origin[sl, None, :] + sph_u[None, :, None] * xf[sl, None, :]
                       + sph_y[ki[sl], :, None] * Y[ki[sl], None, :] + sph_z[None, :, None] * zf[sl, None, :])
            clear[sl] = grid.distance(centres) - sph_r
        slack = grid.cell / 2.0  # distance-field quantisation
        # fingers: the field only rejects what surely collides (it can be off by a cell diagonal); the exact test
        # below decides the rest. Palm and wrist: the field with the margin.
        field_err = grid.cell * np.sqrt(3.0)
        collide = ((clear[:, :n_f].min(axis=-1) < a.collision_margin_m - field_err)
                   | (clear[:, n_f:].min(axis=-1) < a.collision_margin_m - slack))
        min_gap = np.clip(clear[:, :n_f].min(axis=-1) + slack, 0.0, margin)
        self.last_counts["cloud_clear"] = int((~collide).sum())
        pi, di, ki, min_gap = pi[~collide], di[~collide], ki[~collide], min_gap[~collide]
        xf, zf, origin = xf[~collide], zf[~collide], origin[~collide]
        ok = self._fingers_clear(P, tree, origin, xf, Y[ki], zf, w_open[ki])
        self.last_counts["valid"] = int(ok.sum())
        pi, di, ki, min_gap, xf, origin = pi[ok], di[ok], ki[ok], min_gap[ok], xf[ok], origin[ok]
        if len(ki) == 0:
            return []

        # --- score of the valid frames
        sp, sm = s_plus[pi, di, ki], s_minus[pi, di, ki]
        npl, nmi = n_plus[pi, di, ki], n_minus[pi, di, ki]
        # antipodality: the share of band points whose normals lie in the cone, the worse finger counts
        s_antip = np.minimum(sp / np.maximum(npl, 1), sm / np.maximum(nmi, 1))
        edge_antip = np.clip(1.0 - np.arccos(np.clip(np.nan_to_num(axis_cos, nan=1.0), -1, 1))
                             / a.friction_cone_rad, 0.0, 1.0)
        s_antip = np.where(np.isfinite(axis_cos[ki]), edge_antip[ki], s_antip)
        area = 2.0 * depths[di] * g.finger_height_m
        n_ref = np.maximum(a.min_contact_points, SUPPORT_REFERENCE_FRACTION * area / a.voxel_m ** 2)
        s_support = np.clip(np.minimum(sp, sm) / n_ref, 0.0, 1.0)
        s_clear = min_gap / margin
        wts = np.asarray(a.weights, dtype=np.float64)
        wts = wts / wts.sum()
        s_torque = s_torque[pi, di, ki]
        sc = (wts[0] * s_antip + wts[1] * s_support + wts[2] * s_clear) * s_torque
        T = frame_from_axes(xf, Y[ki], origin)
        keep = self._nms(T, C[ki], sc)
        out = []
        for m in keep:
            k = ki[m]
            out.append(Grasp(Transform(T[m], BASE_FRAME, GRASP_FRAME), float(w_open[k]), float(2 * depths[di[m]]),
                             float(g.finger_height_m), float(sc[m]), self.name,
                             meta={"kind": str(kind[k]), "contact_width_m": float(Wp[k]),
                                   "antipodality": float(s_antip[m]), "support": float(s_support[m]),
                                   "clearance": float(s_clear[m]), "torque": float(s_torque[m])}))
        return out

    def _fingers_clear(self, P, tree, origin, x, y, z, w_open) -> np.ndarray:
        """Exact finger test, as the motion planner's collision checker does it: no cloud point outside the
        closing region (widened by the contact tolerance across the pads and the margin along them) may come
        closer than ``collision_margin_m`` to either finger box. Frames given by fingertip origin and axes (F, 3)."""
        a, g = self.cfg.antipodal, self.cfg.gripper
        F = len(origin)
        if F == 0:
            return np.zeros(0, bool)
        m = a.collision_margin_m
        half = np.array([g.finger_depth_m / 2.0, g.finger_thickness_m / 2.0, g.finger_height_m / 2.0])
        mid = w_open / 2.0 + half[1]  # finger mid-plane offset along the closing axis
        ok = np.ones(F, bool)
        for sign in (1.0, -1.0):
            centres = origin - x * half[0] + y * (sign * mid)[:, None]
            f, j = _ball_pairs(tree, centres, np.full(F, float(np.linalg.norm(half)) + m))
            rel = P[j] - origin[f]
            lx = np.einsum("ij,ij->i", rel, x[f])
            ly = np.einsum("ij,ij->i", rel, y[f])
            lz = np.einsum("ij,ij->i", rel, z[f])
            between = ((lx >= -g.finger_depth_m) & (lx <= 0.0) & (np.abs(ly) <= w_open[f] / 2.0 + a.contact_tolerance_m)
                       & (np.abs(lz) <= half[2] + m))
            q = np.stack([np.abs(lx + half[0]) - half[0], np.abs(ly - sign * mid[f]) - half[1],
                          np.abs(lz) - half[2]], axis=1)
            dist = np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)
            hit = ~between & (dist < m)
            ok &= np.bincount(f[hit], minlength=F) == 0
        return ok

    def _bars(self, P, tree, C) -> tuple[np.ndarray, np.ndarray]:
        """Local bar direction (unit (K, 3)) and elongation in [0, 1] of the surface within ``torque_radius_m`` of
        each contact centre: its principal axis, and 1 - (second / first eigenvalue) of its scatter (0 for a flat
        or bulky patch, near 1 for a handle's tube)."""
        a = self.cfg.antipodal
        K = len(C)
        k, j = _ball_pairs(tree, C, np.full(K, a.torque_radius_m))
        cnt = np.bincount(k, minlength=K).astype(np.float64)
        mean = np.stack([np.bincount(k, weights=P[j, d], minlength=K) for d in range(3)], axis=1)
        mean /= np.maximum(cnt, 1.0)[:, None]
        rel = P[j] - mean[k]
        cov = np.zeros((K, 3, 3))
        for r in range(3):
            for c in range(r, 3):
                cov[:, r, c] = cov[:, c, r] = np.bincount(k, weights=rel[:, r] * rel[:, c], minlength=K)
        evals, evecs = np.linalg.eigh(cov / np.maximum(cnt, 1.0)[:, None, None])  # ascending
        elongation = np.where(cnt >= 3, 1.0 - evals[:, 1] / np.maximum(evals[:, 2], 1e-12), 0.0)
        return evecs[:, :, 2], elongation

    def _torque_score(self, P, C, Y, rel, k_idx, plus, minus, contact, inside, key, shape,
                      counts=None) -> np.ndarray:
        """Resistance of every frame to the torque of the object's weight, in (0, 1], shape (n_phi, n_depth, K).

        Lifting by a grasp a horizontal lever ``l`` from the centre of mass (estimated as the centroid of the
        voxel-thinned cloud, i.e. of its surface) loads the pads with the torque ``W * l`` about the horizontal
        axis t perpendicular to the lever. Its part about the closing axis y is held by the pads' torsional
        friction (``torsion_arm_m`` per newton of grip per pad); its part in the pad plane by the pressure
        couple: each pad can shift its centre of pressure across its contact patch, along d = y x t, so the
        couple is at most ``F * (e+ + e-) / 2`` with e the patch extent along d (sqrt(12) x the standard deviation
        of the contact points along d: the length of a uniform patch). A bar clamped across its length resists
        (pot handle held by its arm), one whose own axis is t rolls between the pads (pot held by the middle of
        its side handle). Utilisation u = W l |t_pad| / (F (e+ + e-) / 2) + W l |t_y| / (2 F torsion_arm_m), with
        W / F = ``torque_weight_ratio``; score = 1 / max(1, u).

        Contact points are counted at the smallest depth they fall in (``key``), then accumulated over depth,
        as the contact counts are; ``counts`` (plus, minus), when given, are those counts (n_phi, n_depth, K).
        """
        a = self.cfg.antipodal
        n_phi, K, n_d = shape
        lever = P.mean(axis=0)[None, :] - C
        lever[:, 2] = 0.0
        lever_len = np.linalg.norm(lever, axis=1)
        t = _normalise(np.cross(lever, [0.0, 0.0, 1.0]))
        t_y = np.sum(t * Y, axis=1)
        t_pad = t - t_y[:, None] * Y
        t_pad_len = np.linalg.norm(t_pad, axis=1)
        d = _normalise(np.cross(Y, t_pad))
        pd = np.einsum("ij,ij->i", rel, d[k_idx])

        def spread(mask, n):
            m = inside & mask[None]
            w = np.broadcast_to(pd, m.shape)[m]
            bins = key[m]
            size = n_phi * K * n_d

            def acc(weights):
                c = np.bincount(bins, weights=weights, minlength=size).reshape(n_phi, K, n_d).cumsum(axis=2)
                return c.transpose(0, 2, 1)

            n = acc(None) if n is None else n
            s1, s2 = acc(w), acc(w * w)
            var = np.maximum(s2 / np.maximum(n, 1.0) - (s1 / np.maximum(n, 1.0)) ** 2, 0.0)
            return np.where(n >= 2, np.sqrt(12.0 * var), 0.0)

        n_plus, n_minus = (None, None) if counts is None else counts
        extent = 0.5 * (spread(plus & contact, n_plus) + spread(minus & contact, n_minus))  # (n_phi, n_d, K)
        load = a.torque_weight_ratio * lever_len
        u = (load * t_pad_len)[None, None, :] / np.maximum(extent, MIN_PATCH_EXTENT_M) \
            + (load * np.abs(t_y) / (2.0 * a.torsion_arm_m))[None, None, :]
        return 1.0 / np.maximum(1.0, u)

    def _table_ok(self, C, Y, e1, e2, phis, depths, w_open) -> np.ndarray:
        """(n_phi, n_depth, K) True where every gripper box stays above the table plus its clearance: the fingers
        ``fingertip_clearance_m`` (narrow, force-limited pads may come close: a blade or a flat tool lying on the
        table is only reachable that way), the palm and wrist ``table_clearance_m``."""
        a, g = self.cfg.antipodal, self.cfg.gripper
        finger_limit = self.cfg.table_z_m + a.fingertip_clearance_m
        body_limit = self.cfg.table_z_m + a.table_clearance_m
        yz = np.abs(Y[:, 2])
        out = np.ones((len(phis), len(depths), len(C)), bool)
        for i, phi in enumerate(phis):
            c, s = np.cos(phi), np.sin(phi)
            xz = c * e1[:, 2] + s * e2[:, 2]
            zz = s * e1[:, 2] - c * e2[:, 2]
            for di, dep in enumerate(depths):
                boxes = [  # (centre along x, centre along y, half x, half y, half z, table limit)
                    (dep - g.finger_depth_m / 2, w_open / 2 + g.finger_thickness_m / 2, g.finger_depth_m / 2,
                     g.finger_thickness_m / 2, g.finger_height_m / 2, finger_limit),
                    (dep - g.finger_depth_m - g.palm_depth_m / 2, 0.0, g.palm_depth_m / 2, g.palm_width_m / 2,
                     g.palm_height_m / 2, body_limit),
                    (dep - g.finger_depth_m - g.palm_depth_m - g.wrist_length_m / 2, 0.0, g.wrist_length_m / 2,
                     g.wrist_width_m / 2, g.wrist_width_m / 2, body_limit),
                ]
                ok = np.ones(len(C), bool)
                for cx, cy, hx, hy, hz, limit in boxes:
                    base = C[:, 2] + cx * xz
                    spread = hx * np.abs(xz) + hy * yz + hz * np.abs(zz)
                    # fingers sit on both sides of the axis: the lower one counts
                    ok &= base - np.abs(cy * Y[:, 2]) - spread >= limit
                out[i, di] = ok
        return out

    def _nms(self, T: np.ndarray, centres: np.ndarray, score: np.ndarray) -> list[int]:
        """Greedy pose NMS, best score first. When fewer than ``min_candidates`` survive (small or flat objects,
        whose few graspable spots lie close together), a second pass fills up with the best of the suppressed
        ones that are at least ``nms_fill_distance_m`` from every kept grasp of similar rotation."""
        a = self.cfg.antipodal
        order = np.argsort(-score, kind="stable")
        keep = self._greedy(T, centres, order, a.nms_distance_m)
        if len(keep) < min(a.min_candidates, a.top_n) and a.nms_fill_distance_m < a.nms_distance_m:
            kept = set(keep)
            refill = np.concatenate([np.asarray(keep, dtype=np.int64),
                                     np.asarray([m for m in order if m not in kept], dtype=np.int64)])
            keep = self._greedy(T, centres, refill, a.nms_fill_distance_m)
            keep = sorted(keep, key=lambda m: (-score[m], m))
        return keep

    def _greedy(self, T: np.ndarray, centres: np.ndarray, order: np.ndarray, distance_m: float) -> list[int]:
        a = self.cfg.antipodal
        R = T[:, :3, :3]
        alive = np.ones(len(order), bool)
        keep: list[int] = []
        cos_lim = np.cos(a.nms_angle_rad)
        Rs, cs = R[order], centres[order]
        for n, m in enumerate(order):
            if not alive[n]:
                continue
            keep.append(int(m))
            if len(keep) >= a.top_n:
                break
            rest = slice(n + 1, None)
            close = np.linalg.norm(cs[rest] - cs[n], axis=1) < distance_m
            # rotation angle via trace; a half turn about x (fingers swapped) is the same grasp
            tr = np.einsum("ij,kij->k", Rs[n], Rs[rest])
            tr_flip = tr - 2.0 * (np.einsum("i,ki->k", Rs[n][:, 1], Rs[rest][:, :, 1])
                                  + np.einsum("i,ki->k", Rs[n][:, 2], Rs[rest][:, :, 2]))
            cos_a = (np.maximum(tr, tr_flip) - 1.0) / 2.0
            alive[rest] &= ~(close & (cos_a >= cos_lim))
        return keep
