"""Geometry of part-labelled objects: piece meshes, signed distances, volumes, bounds and ground-truth surfaces.

Everything here is in the object frame (origin at the footprint centre on the table, z up), metres.
A :class:`~roboseg.objects.spec.ConvexPiece` follows MuJoCo's size convention; its ``pos``/``quat`` place the
piece frame in the object frame (``T_obj_piece``).

The ground-truth surface (:func:`sample_surface`) is sampled on the *exact* piece shapes (analytic primitives,
flat hull faces for mesh pieces), area-weighted, and keeps only the outer surface of the union of an object's
pieces: points strictly inside another piece are dropped, and so are points on faces two pieces share
(opposite normals: an internal contact face) or duplicate (same normal: kept once, on the lower piece index).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import ConvexHull

from roboseg.geometry.transforms import Transform
from roboseg.objects.spec import ConvexPiece, ObjectSpec, PartSpec

log = logging.getLogger(__name__)

# A point within this distance (m) of a piece's boundary counts as "on" it, not inside.
SURFACE_TOL_M = 1e-6
# Normals whose dot product exceeds this are treated as parallel (coincident faces) or anti-parallel.
PARALLEL_COS = 0.9
# Finite-difference step (m) for the gradient of a signed distance (piece normals away from sampled faces).
GRADIENT_STEP_M = 1e-6
# Tessellation of round pieces in exported meshes: cylinder sections (max radial error r·(1-cos(pi/n)),
# 0.13 mm for r = 0.11 m) and icosphere subdivisions for spheres/ellipsoids/capsule caps.
CYLINDER_SECTIONS = 64
SPHERE_SUBDIVISIONS = 3
# trimesh's capsule stops being watertight above this many sections (trimesh 4.x).
MAX_CAPSULE_SECTIONS = 64
# Ellipsoid areas (sampling weights) are measured on a finer icosphere (relative error ~1e-4).
ELLIPSOID_AREA_SUBDIVISIONS = 5
# Rejection-sampling rounds before giving up on an object whose exposed surface is (almost) empty.
MAX_SAMPLING_ROUNDS = 60


# --------------------------------------------------------------------------------------------------
# poses
# --------------------------------------------------------------------------------------------------
def quat_to_matrix(quat_wxyz) -> np.ndarray:
    """Rotation matrix of a (w, x, y, z) quaternion (normalised here)."""
    w, x, y, z = (float(v) for v in quat_wxyz)
    n = np.sqrt(w * w + x * x + y * y + z * z)
    if n < 1e-12:
        raise ValueError(f"zero quaternion {quat_wxyz}")
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quat(r: np.ndarray) -> tuple[float, float, float, float]:
    """(w, x, y, z) quaternion of a rotation matrix, w >= 0."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(np.asarray(r, dtype=np.float64)).as_quat()
    q = np.array([w, x, y, z])
    if q[0] < 0:
        q = -q
    return tuple(float(v) for v in q)


def piece_pose(piece: ConvexPiece) -> np.ndarray:
    """``T_obj_piece`` (4x4): maps piece-frame coordinates into the object frame."""
    m = np.eye(4)
    m[:3, :3] = quat_to_matrix(piece.quat)
    m[:3, 3] = piece.pos
    return m


def _to_local(piece: ConvexPiece, points: np.ndarray) -> np.ndarray:
    r = quat_to_matrix(piece.quat)
    return (np.asarray(points, dtype=np.float64) - np.asarray(piece.pos)) @ r


def _to_object(piece: ConvexPiece, points: np.ndarray, normals: np.ndarray | None = None):
    r = quat_to_matrix(piece.quat)
    p = points @ r.T + np.asarray(piece.pos)
    return p if normals is None else (p, normals @ r.T)


# --------------------------------------------------------------------------------------------------
# meshes
# --------------------------------------------------------------------------------------------------
def _hull_mesh(vertices: np.ndarray) -> trimesh.Trimesh:
    return trimesh.Trimesh(vertices=np.asarray(vertices, dtype=np.float64), process=True).convex_hull


def piece_local_mesh(piece: ConvexPiece, *, sections: int = CYLINDER_SECTIONS,
                     subdivisions: int = SPHERE_SUBDIVISIONS) -> trimesh.Trimesh:
    """Triangle mesh of a piece in its own frame (round shapes tessellated, vertices on the true surface)."""
    s = piece.size
    if piece.kind == "box":
        return trimesh.creation.box(extents=2.0 * np.asarray(s))
    if piece.kind == "cylinder":
        return trimesh.creation.cylinder(radius=s[0], height=2.0 * s[1], sections=sections)
    if piece.kind == "capsule":
        n = min(sections, MAX_CAPSULE_SECTIONS)
        return trimesh.creation.capsule(height=2.0 * s[1], radius=s[0], count=[n, n])
    if piece.kind == "sphere":
        return trimesh.creation.icosphere(subdivisions=subdivisions, radius=s[0])
    if piece.kind == "ellipsoid":
        m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=1.0)
        m.apply_scale(np.asarray(s))
        return m
    if piece.kind == "mesh":
        return _hull_mesh(piece.vertices)
    raise ValueError(f"unknown piece kind {piece.kind!r}")


def piece_mesh(piece: ConvexPiece, **kw) -> trimesh.Trimesh:
    """Triangle mesh of a piece in the object frame."""
    m = piece_local_mesh(piece, **kw)
    m.apply_transform(piece_pose(piece))
    return m


def part_mesh(part: PartSpec, **kw) -> trimesh.Trimesh:
    """All pieces of a part as one mesh (object frame); pieces are concatenated, not boolean-merged."""
    return trimesh.util.concatenate([piece_mesh(p, **kw) for p in part.pieces])


def part_meshes(spec: ObjectSpec, **kw) -> list[trimesh.Trimesh]:
    """One mesh per part, in part-index order (object frame)."""
    return [part_mesh(p, **kw) for p in spec.parts]


def object_mesh(spec: ObjectSpec, **kw) -> trimesh.Trimesh:
    """The whole object as one mesh (object frame), pieces concatenated."""
    return trimesh.util.concatenate(part_meshes(spec, **kw))


def flat_pieces(spec: ObjectSpec) -> list[tuple[int, ConvexPiece]]:
    """Every piece of the object with its part index, in order (the global piece index is the list index)."""
    return [(i, piece) for i, part in enumerate(spec.parts) for piece in part.pieces]


# --------------------------------------------------------------------------------------------------
# signed distance / inside tests
# --------------------------------------------------------------------------------------------------
def hull_planes(vertices: np.ndarray) -> np.ndarray:
    """Half-spaces (M, 4) ``[n, c]`` of a convex hull: a point x is inside where ``n·x + c <= 0`` for all rows."""
    return ConvexHull(np.asarray(vertices, dtype=np.float64)).equations


def _box_sdf(p, half):
    q = np.abs(p) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    return outside + np.minimum(q.max(axis=1), 0.0)


def piece_signed_distance(piece: ConvexPiece, points) -> np.ndarray:
    """Signed distance (m) of object-frame points to a piece: negative inside, 0 on the surface.

    Exact for box, cylinder, capsule and sphere. For an ellipsoid the sign and zero set are exact and the value
    is a first-order approximation away from the surface. For a mesh piece the value is exact inside (distance to
    the nearest hull face) and a lower bound outside (largest face-plane distance).
    """
    p = _to_local(piece, np.atleast_2d(points))
    s = piece.size
    if piece.kind == "box":
        return _box_sdf(p, np.asarray(s))
    if piece.kind == "cylinder":
        d = np.stack([np.linalg.norm(p[:, :2], axis=1) - s[0], np.abs(p[:, 2]) - s[1]], axis=1)
        return np.linalg.norm(np.maximum(d, 0.0), axis=1) + np.minimum(d.max(axis=1), 0.0)
    if piece.kind == "capsule":
        c = np.zeros_like(p)
        c[:, 2] = np.clip(p[:, 2], -s[1], s[1])
        return np.linalg.norm(p - c, axis=1) - s[0]
    if piece.kind == "sphere":
        return np.linalg.norm(p, axis=1) - s[0]
    if piece.kind == "ellipsoid":
        r = np.asarray(s)
        k0 = np.linalg.norm(p / r, axis=1)
        k1 = np.linalg.norm(p / (r * r), axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = k0 * (k0 - 1.0) / k1
        return np.where(k1 > 0, d, -min(r))
    if piece.kind == "mesh":
        planes = hull_planes(piece.vertices)
        return (p @ planes[:, :3].T + planes[:, 3]).max(axis=1)
    raise ValueError(f"unknown piece kind {piece.kind!r}")


def piece_normals(piece: ConvexPiece, points) -> np.ndarray:
    """Outward unit normals (object frame) of a piece's signed-distance field at points (central differences)."""
    p = np.atleast_2d(np.asarray(points, dtype=np.float64))
    g = np.zeros_like(p)
    for k in range(3):
        e = np.zeros(3)
        e[k] = GRADIENT_STEP_M
        g[:, k] = piece_signed_distance(piece, p + e) - piece_signed_distance(piece, p - e)
    n = np.linalg.norm(g, axis=1, keepdims=True)
    return g / np.maximum(n, 1e-15)


def points_inside_piece(piece: ConvexPiece, points, tol: float = SURFACE_TOL_M) -> np.ndarray:
    """Boolean (N,): points strictly inside the piece (deeper than ``tol`` m). Exact for all kinds."""
    return piece_signed_distance(piece, points) < -tol


def points_inside_object(spec: ObjectSpec, points, tol: float = SURFACE_TOL_M) -> np.ndarray:
    """Boolean (N,): points strictly inside any piece of the object."""
    p = np.atleast_2d(np.asarray(points, dtype=np.float64))
    inside = np.zeros(len(p), dtype=bool)
    for _, piece in flat_pieces(spec):
        inside |= points_inside_piece(piece, p, tol)
    return inside


# --------------------------------------------------------------------------------------------------
# volumes, areas, bounds
# --------------------------------------------------------------------------------------------------
def piece_volume(piece: ConvexPiece) -> float:
    """Volume (m^3) of one piece."""
    s = piece.size
    if piece.kind == "box":
        return 8.0 * s[0] * s[1] * s[2]
    if piece.kind == "cylinder":
        return np.pi * s[0] ** 2 * 2.0 * s[1]
    if piece.kind == "capsule":
        return np.pi * s[0] ** 2 * 2.0 * s[1] + 4.0 / 3.0 * np.pi * s[0] ** 3
    if piece.kind == "sphere":
        return 4.0 / 3.0 * np.pi * s[0] ** 3
    if piece.kind == "ellipsoid":
        return 4.0 / 3.0 * np.pi * s[0] * s[1] * s[2]
    if piece.kind == "mesh":
        return float(ConvexHull(np.asarray(piece.vertices, dtype=np.float64)).volume)
    raise ValueError(f"unknown piece kind {piece.kind!r}")


def piece_area(piece: ConvexPiece) -> float:
    """Surface area (m^2) of one piece (ellipsoid: measured on a fine tessellation)."""
    s = piece.size
    if piece.kind == "box":
        a, b, c = (2.0 * v for v in s)
        return 2.0 * (a * b + b * c + a * c)
    if piece.kind == "cylinder":
        return 2.0 * np.pi * s[0] * 2.0 * s[1] + 2.0 * np.pi * s[0] ** 2
    if piece.kind == "capsule":
        return 2.0 * np.pi * s[0] * 2.0 * s[1] + 4.0 * np.pi * s[0] ** 2
    if piece.kind == "sphere":
        return 4.0 * np.pi * s[0] ** 2
    if piece.kind == "ellipsoid":
        m = trimesh.creation.icosphere(subdivisions=ELLIPSOID_AREA_SUBDIVISIONS, radius=1.0)
        m.apply_scale(np.asarray(s))
        return float(m.area)
    if piece.kind == "mesh":
        return float(ConvexHull(np.asarray(piece.vertices, dtype=np.float64)).area)
    raise ValueError(f"unknown piece kind {piece.kind!r}")


def piece_masses(part: PartSpec) -> list[float]:
    """The part's mass (kg) split over its pieces in proportion to piece volume (overlaps counted twice)."""
    vols = np.array([piece_volume(p) for p in part.pieces])
    return [float(v) for v in part.mass_kg * vols / vols.sum()]


def piece_centroid(piece: ConvexPiece) -> np.ndarray:
    """Centre of volume (3,) of a piece in the object frame (m)."""
    if piece.kind == "mesh":
        local = np.asarray(_hull_mesh(piece.vertices).center_mass)
        return _to_object(piece, local[None, :])[0]
    return np.asarray(piece.pos, dtype=np.float64)  # primitives are symmetric about their frame origin


def center_of_mass(spec: ObjectSpec) -> np.ndarray:
    """Centre of mass (3,) of the object in its frame (m), each part's mass spread over its pieces by volume."""
    total, moment = 0.0, np.zeros(3)
    for part in spec.parts:
        for piece, m in zip(part.pieces, piece_masses(part)):
            total += m
            moment += m * piece_centroid(piece)
    return moment / total


def piece_aabb(piece: ConvexPiece) -> np.ndarray:
    """Axis-aligned bounds (2, 3) ``[min, max]`` of a piece in the object frame (exact)."""
    r = quat_to_matrix(piece.quat)
    c = np.asarray(piece.pos, dtype=np.float64)
    s = np.asarray(piece.size, dtype=np.float64)
    if piece.kind == "box":
        ext = np.abs(r) @ s
    elif piece.kind in ("cylinder", "capsule"):
        axis = r[:, 2]
        radial = s[0] * np.sqrt(np.clip(1.0 - axis ** 2, 0.0, None))
        ext = np.abs(axis) * s[1] + (s[0] if piece.kind == "capsule" else radial)
    elif piece.kind == "sphere":
        ext = np.full(3, s[0])
    elif piece.kind == "ellipsoid":
        ext = np.sqrt(((r * s) ** 2).sum(axis=1))
    elif piece.kind == "mesh":
        v = np.asarray(piece.vertices, dtype=np.float64) @ r.T + c
        return np.stack([v.min(axis=0), v.max(axis=0)])
    else:
        raise ValueError(f"unknown piece kind {piece.kind!r}")
    return np.stack([c - ext, c + ext])


def bounds(spec: ObjectSpec) -> np.ndarray:
    """Axis-aligned bounding box (2, 3) ``[min, max]`` of the object in its frame (m)."""
    boxes = np.array([piece_aabb(p) for _, p in flat_pieces(spec)])
    return np.stack([boxes[:, 0].min(axis=0), boxes[:, 1].max(axis=0)])


def height(spec: ObjectSpec) -> float:
    """Height (m) of the object's top above its lowest point."""
    b = bounds(spec)
    return float(b[1, 2] - b[0, 2])


def footprint_radius(spec: ObjectSpec) -> float:
    """Radius (m) of the smallest vertical cylinder about the object-frame z axis that contains the object."""
    r = 0.0
    for _, piece in flat_pieces(spec):
        v = piece_mesh(piece).vertices
        r = max(r, float(np.linalg.norm(v[:, :2], axis=1).max()))
    return r


# --------------------------------------------------------------------------------------------------
# surface sampling
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SurfaceSample:
    """Ground-truth surface points with outward normals and the part (and piece) each lies on."""

    points: np.ndarray       # (N, 3) m, in ``frame``
    normals: np.ndarray      # (N, 3) unit outward normals
    part_index: np.ndarray   # (N,) int, index into ObjectSpec.parts
    piece_index: np.ndarray  # (N,) int, index into flat_pieces(spec)
    frame: str = "obj"

    def __len__(self) -> int:
        return len(self.points)

    def transformed(self, T: Transform) -> "SurfaceSample":
        """The sample expressed in ``T.parent`` (``T`` is ``T_parent_obj``, e.g. ``T_base_obj``)."""
        if T.child not in ("?", self.frame):
            raise ValueError(f"transform {T.name} does not map from frame {self.frame!r}")
        return SurfaceSample(T.apply(self.points), T.apply_vector(self.normals), self.part_index,
                             self.piece_index, T.parent)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _sample_piece_local(piece: ConvexPiece, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` area-uniform points (and outward normals) on the exact surface of a piece, in its own frame."""
    s = np.asarray(piece.size, dtype=np.float64)
    if n == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    if piece.kind == "box":
        face_areas = np.array([s[1] * s[2], s[1] * s[2], s[0] * s[2], s[0] * s[2], s[0] * s[1], s[0] * s[1]])
        face = rng.choice(6, size=n, p=face_areas / face_areas.sum())
        axis, sign = face // 2, np.where(face % 2 == 0, 1.0, -1.0)
        p = rng.uniform(-1.0, 1.0, size=(n, 3)) * s
        nrm = np.zeros((n, 3))
        rows = np.arange(n)
        p[rows, axis] = sign * s[axis]
        nrm[rows, axis] = sign
        return p, nrm
    if piece.kind == "cylinder":
        r, h = s
        side, cap = 2.0 * np.pi * r * 2.0 * h, np.pi * r * r
        which = rng.choice(3, size=n, p=np.array([side, cap, cap]) / (side + 2 * cap))
        phi = rng.uniform(0.0, 2.0 * np.pi, n)
        rad = np.where(which == 0, r, r * np.sqrt(rng.uniform(0.0, 1.0, n)))
        z = np.where(which == 0, rng.uniform(-h, h, n), np.where(which == 1, h, -h))
        p = np.stack([rad * np.cos(phi), rad * np.sin(phi), z], axis=1)
        nrm = np.where((which == 0)[:, None], np.stack([np.cos(phi), np.sin(phi), np.zeros(n)], axis=1),
                       np.stack([np.zeros(n), np.zeros(n), np.where(which == 1, 1.0, -1.0)], axis=1))
        return p, nrm
    if piece.kind == "capsule":
        r, h = s
        side, caps = 2.0 * np.pi * r * 2.0 * h, 4.0 * np.pi * r * r
        on_side = rng.uniform(0.0, side + caps, n) < side
        phi = rng.uniform(0.0, 2.0 * np.pi, n)
        d_side = np.stack([np.cos(phi), np.sin(phi), np.zeros(n)], axis=1)
        d_cap = _unit(rng.normal(size=(n, 3)))
        nrm = np.where(on_side[:, None], d_side, d_cap)
        zc = np.where(on_side, rng.uniform(-h, h, n), np.where(d_cap[:, 2] >= 0, h, -h))
        p = nrm * r
        p[:, 2] += zc
        return p, nrm
    if piece.kind == "sphere":
        nrm = _unit(rng.normal(size=(n, 3)))
        return nrm * s[0], nrm
    if piece.kind == "ellipsoid":
        # Map the unit sphere onto the ellipsoid and accept with probability proportional to the area stretch.
        out_p, out_n, have = [], [], 0
        g_max = max(s[1] * s[2], s[0] * s[2], s[0] * s[1])
        while have < n:
            u = _unit(rng.normal(size=(2 * (n - have) + 16, 3)))
            g = np.sqrt((s[1] * s[2] * u[:, 0]) ** 2 + (s[0] * s[2] * u[:, 1]) ** 2 + (s[0] * s[1] * u[:, 2]) ** 2)
            keep = rng.uniform(0.0, g_max, len(u)) < g
            u = u[keep]
            out_p.append(u * s)
            out_n.append(_unit(u / s))
            have += len(u)
        return np.concatenate(out_p)[:n], np.concatenate(out_n)[:n]
    if piece.kind == "mesh":
        hull = _hull_mesh(piece.vertices)
        tri = hull.triangles
        face = rng.choice(len(tri), size=n, p=hull.area_faces / hull.area_faces.sum())
        a, b = rng.uniform(size=(2, n))
        flip = a + b > 1.0
        a, b = np.where(flip, 1.0 - a, a), np.where(flip, 1.0 - b, b)
        t = tri[face]
        p = t[:, 0] + a[:, None] * (t[:, 1] - t[:, 0]) + b[:, None] * (t[:, 2] - t[:, 0])
        return p, hull.face_normals[face]
    raise ValueError(f"unknown piece kind {piece.kind!r}")


def sample_piece_surface(piece: ConvexPiece, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` area-uniform points and outward normals on a piece's exact surface, in the object frame."""
    p, nrm = _sample_piece_local(piece, n, rng)
    return _to_object(piece, p, nrm)


def exposed_mask(pieces: list[ConvexPiece], points: np.ndarray, normals: np.ndarray, piece_index: np.ndarray,
                 tol: float = SURFACE_TOL_M) -> np.ndarray:
    """Boolean (N,): which surface points of ``pieces[piece_index]`` are on the outer surface of their union.

    A point is hidden when it lies strictly inside another piece, on a face it shares with another piece
    (anti-parallel normals: internal contact), or on a coincident face of a piece with a lower index
    (parallel normals: that piece keeps the point, so the density stays uniform).
    """
    keep = np.ones(len(points), dtype=bool)
    for j, other in enumerate(pieces):
        box = piece_aabb(other)
        cand = np.flatnonzero(keep & (piece_index != j)
                              & np.all(points >= box[0] - tol, axis=1) & np.all(points <= box[1] + tol, axis=1))
        if cand.size == 0:
            continue
        d = piece_signed_distance(other, points[cand])
        keep[cand[d < -tol]] = False
        touch = cand[np.abs(d) <= tol]
        if touch.size:
            cos = np.einsum("ij,ij->i", normals[touch], piece_normals(other, points[touch]))
            hidden = (cos < -PARALLEL_COS) | ((cos > PARALLEL_COS) & (j < piece_index[touch]))
            keep[touch[hidden]] = False
    return keep


def sample_surface(spec: ObjectSpec, n_points: int, rng: np.random.Generator | int | None = None) -> SurfaceSample:
    """``n_points`` points spread uniformly (by area) over the object's outer surface, object frame.

    ``rng`` is a ``np.random.Generator`` or a seed. Candidates are drawn on every piece in proportion to its
    area; those hidden by other pieces (see :func:`exposed_mask`) are discarded and more are drawn until
    ``n_points`` remain. Raises ``ValueError`` if the object has (almost) no exposed surface.
    """
    if n_points <= 0:
        raise ValueError(f"n_points must be positive, got {n_points}")
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    flat = flat_pieces(spec)
    pieces = [p for _, p in flat]
    part_of_piece = np.array([i for i, _ in flat])
    areas = np.array([piece_area(p) for p in pieces])
    probs = areas / areas.sum()
    got_p, got_n, got_i, have = [], [], [], 0
    accept = 1.0
    for _ in range(MAX_SAMPLING_ROUNDS):
        m = int(np.ceil((n_points - have) / max(accept, 0.02) * 1.1)) + 16
        counts = rng.multinomial(m, probs)
        pts, nrm, idx = [], [], []
        for j, (piece, c) in enumerate(zip(pieces, counts)):
            if c:
                p, nn = sample_piece_surface(piece, int(c), rng)
                pts.append(p)
                nrm.append(nn)
                idx.append(np.full(int(c), j))
        pts, nrm, idx = np.concatenate(pts), np.concatenate(nrm), np.concatenate(idx)
        keep = exposed_mask(pieces, pts, nrm, idx)
        accept = max(keep.mean(), 1e-3)
        # Shuffle so truncation to n_points does not favour low piece indices.
        order = rng.permutation(np.flatnonzero(keep))
        got_p.append(pts[order])
        got_n.append(nrm[order])
        got_i.append(idx[order])
        have += order.size
        if have >= n_points:
            break
    else:
        raise ValueError(f"object {spec.name!r}: only {have} of {n_points} surface points are exposed after "
                         f"{MAX_SAMPLING_ROUNDS} rounds; are its pieces all inside one another?")
    pts = np.concatenate(got_p)[:n_points]
    nrm = np.concatenate(got_n)[:n_points]
    idx = np.concatenate(got_i)[:n_points]
    return SurfaceSample(pts, nrm, part_of_piece[idx], idx, "obj")
