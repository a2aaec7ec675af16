"""Object library, object geometry, ground-truth surfaces, the mesh loader and placement."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest
import trimesh

from roboseg.errors import MeshLoadError, UnknownObjectError
from roboseg.objects import get_object, list_objects, load_object, sample_surface
from roboseg.objects import geometry as geo
from roboseg.objects.mesh_loader import load_mesh_file, load_object_file
from roboseg.objects.placement import random_placement
from roboseg.objects.spec import ConvexPiece, ObjectSpec, PartSpec

EXPECTED_PARTS = {
    "mug": ["mug body", "mug handle"],
    "big_pot": ["big pot body", "big pot side handle", "big pot side handle"],
    "double_handle_pot": ["pot body", "pot handle", "pot handle"],
    "hammer": ["hammer handle", "hammer head"],
    "kitchen_knife": ["knife handle", "knife blade"],
    "watering_can": ["watering can body", "watering can handle", "watering can spout"],
    "screwdriver": ["screwdriver handle", "screwdriver shaft"],
    "kettle": ["kettle body", "kettle handle", "kettle spout"],
    "bottle": ["bottle body", "bottle cap"],
}
ON_SURFACE_M = 0.5e-3        # sampled points lie this close to their part's mesh
INSIDE_TOL_M = 1e-6          # "strictly inside" another piece means deeper than this
GRIPPER_STROKE_M = 0.085
MAX_OBJECT_SIZE_M = 0.30
MAX_PIECES = 40
N_SAMPLES = 4000
MIN_SUPPORT_MARGIN_M = 0.004  # a nudge of a few mm must not tip an object over


def _distance_to_mesh(mesh: trimesh.Trimesh, points: np.ndarray, signed: bool = False) -> np.ndarray:
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                        o3d.core.Tensor(mesh.faces.astype(np.uint32)))
    q = o3d.core.Tensor(points.astype(np.float32))
    return (scene.compute_signed_distance(q) if signed else scene.compute_distance(q)).numpy()


@pytest.fixture(scope="module")
def samples():
    return {name: sample_surface(get_object(name), N_SAMPLES, np.random.default_rng(7)) for name in list_objects()}


# --------------------------------------------------------------------------------------------------
# library
# --------------------------------------------------------------------------------------------------
def test_library_lists_the_nine_objects():
    assert set(EXPECTED_PARTS) <= set(list_objects())


@pytest.mark.parametrize("name", list(EXPECTED_PARTS))
def test_object_builds_with_its_parts(name):
    spec = get_object(name)
    assert spec.name == name
    assert spec.part_names == EXPECTED_PARTS[name]
    assert all(p.mass_kg > 0 and p.friction > 0 for p in spec.parts)
    assert sum(len(p.pieces) for p in spec.parts) <= MAX_PIECES
    b = geo.bounds(spec)
    # Frame convention: lowest point on the table (z = 0), footprint centred on the origin.
    assert b[0, 2] == pytest.approx(0.0, abs=1e-9)
    assert np.allclose((b[0, :2] + b[1, :2]) / 2.0, 0.0, atol=1e-9)
    assert 0.02 < np.max(b[1] - b[0]) <= MAX_OBJECT_SIZE_M
    assert geo.height(spec) == pytest.approx(b[1, 2])
    # Distinct part colours (instances of one part may differ too; no two parts identical).
    colours = [p.rgba for p in spec.parts]
    assert len(set(colours)) == len(colours)
    # Every part declared graspable fits between the fingers across its thinnest direction.
    for part in spec.parts:
        if part.graspable:
            thinnest = min(geo.part_mesh(part).bounding_box_oriented.primitive.extents)
            assert thinnest < GRIPPER_STROKE_M, f"{part.name} is {thinnest:.3f} m thick"


def test_hammer_handle_is_red_and_pot_bodies_not_graspable():
    r, g, b, _ = get_object("hammer").parts[0].rgba
    assert r > 0.6 and g < 0.3 and b < 0.3
    assert not get_object("big_pot").parts[0].graspable
    assert not get_object("double_handle_pot").parts[0].graspable


def test_concave_parts_are_several_convex_pieces():
    mug = get_object("mug")
    assert len(mug.parts[0].pieces) >= 8 and len(mug.parts[1].pieces) >= 3
    # The cup is open: the axis above the bottom is outside every piece, the wall itself is solid.
    axis = np.array([[0.0, 0.0, z] for z in np.linspace(0.02, 0.09, 8)])
    assert not geo.points_inside_object(mug, axis).any()
    assert geo.points_inside_object(mug, np.array([[0.0, 0.0, 0.003]])).all()


@pytest.mark.parametrize("name", ["mug", "big_pot", "double_handle_pot"])
def test_containers_have_an_empty_cavity(name):
    """Nothing (handle ends included) pokes into the cup: the cavity inside the wall ring is free."""
    body = get_object(name).parts[0]
    walls = [p for p in body.pieces if p.kind == "box"]
    disc = next(p for p in body.pieces if p.kind == "cylinder")
    axis = np.mean([p.pos for p in walls], axis=0)
    r_in = min(np.linalg.norm(np.asarray(p.pos[:2]) - axis[:2]) - p.size[0] for p in walls)
    z_lo, z_hi = disc.pos[2] + disc.size[1], max(p.pos[2] + p.size[2] for p in walls)
    rng = np.random.default_rng(0)
    n = 20000
    r = (r_in - 1e-4) * np.sqrt(rng.uniform(size=n))
    phi = rng.uniform(0, 2 * np.pi, n)
    pts = np.stack([axis[0] + r * np.cos(phi), axis[1] + r * np.sin(phi), rng.uniform(z_lo + 1e-4, z_hi, n)], 1)
    assert not geo.points_inside_object(get_object(name), pts, tol=0.0).any()
    # ... while the wall ring and the bottom are closed: points just outside the cavity are inside the wall.
    r_mid = r_in + min(p.size[0] for p in walls)  # mid-wall: beyond the inner polygon's corners
    rim = np.stack([axis[0] + r_mid * np.cos(phi), axis[1] + r_mid * np.sin(phi),
                    rng.uniform(z_lo, z_hi, n)], 1)
    assert geo.points_inside_object(get_object(name), rim).all()


def test_long_tools_lie_flat_with_liftable_handles():
    for name in ("hammer", "kitchen_knife", "screwdriver"):
        spec = get_object(name)
        ext = geo.bounds(spec)[1] - geo.bounds(spec)[0]
        assert ext[2] < 0.035 and ext[0] > 0.2, f"{name} should lie flat along x, extents {ext}"
        handle = spec.parts[0]
        hb = np.array([geo.piece_aabb(p) for p in handle.pieces])
        assert hb[:, 1, 2].max() >= 0.015  # at least 15 mm of handle height for the fingers


@pytest.mark.parametrize("name", list(EXPECTED_PARTS))
def test_object_rests_stably_on_the_table(name, samples):
    """The centre of mass projects inside the support polygon (surface touching the table) with a margin."""
    from scipy.spatial import ConvexHull

    spec = get_object(name)
    s = sample_surface(spec, 20000, np.random.default_rng(2))
    foot = s.points[s.points[:, 2] < 3e-4, :2]
    hull = ConvexHull(foot)
    com = geo.center_of_mass(spec)
    margin = -(hull.equations[:, :2] @ com[:2] + hull.equations[:, 2]).max()
    assert margin > MIN_SUPPORT_MARGIN_M, f"{name}: centre of mass only {margin * 1e3:.1f} mm inside its support"
    assert 0.0 < com[2] < geo.height(spec)


def test_unknown_object_lists_valid_names():
    with pytest.raises(UnknownObjectError) as info:
        get_object("spoon")
    msg = str(info.value)
    assert "spoon" in msg and all(n in msg for n in EXPECTED_PARTS)
    assert set(info.value.valid_names) == set(list_objects())


def test_load_object_needs_exactly_one_source(tmp_path):
    assert load_object(name="mug") is get_object("mug")
    with pytest.raises(ValueError, match="exactly one"):
        load_object()
    with pytest.raises(ValueError, match="exactly one"):
        load_object(name="mug", path=tmp_path / "x.obj")


# --------------------------------------------------------------------------------------------------
# ground-truth surface
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(EXPECTED_PARTS))
def test_surface_points_lie_on_their_part(name, samples):
    spec, s = get_object(name), samples[name]
    assert s.points.shape == (N_SAMPLES, 3) and s.normals.shape == (N_SAMPLES, 3)
    assert np.allclose(np.linalg.norm(s.normals, axis=1), 1.0, atol=1e-6)
    for k, part in enumerate(spec.parts):
        pts = s.points[s.part_index == k]
        assert len(pts) >= 10, f"{part.name} got only {len(pts)} surface points"
        d = _distance_to_mesh(geo.part_mesh(part), pts)
        assert d.max() < ON_SURFACE_M, f"{part.name}: a point is {d.max() * 1e3:.2f} mm off its mesh"


@pytest.mark.parametrize("name", list(EXPECTED_PARTS))
def test_no_surface_point_inside_another_piece(name, samples):
    spec, s = get_object(name), samples[name]
    for j, (_, piece) in enumerate(geo.flat_pieces(spec)):
        others = s.piece_index != j
        d = geo.piece_signed_distance(piece, s.points[others])
        assert d.min() >= -INSIDE_TOL_M, f"piece {j} ({piece.kind}) hides a point {-d.min() * 1e3:.3f} mm deep"
    # Normals point out of the object: a step along them leaves every piece.
    outside = ~geo.points_inside_object(spec, s.points + 2e-4 * s.normals, tol=0.0)
    assert outside.mean() > 0.995


def test_double_handle_pot_has_two_pot_handle_instances(samples):
    spec = get_object("double_handle_pot")
    idx = spec.part_indices("pot handle")
    assert idx == [1, 2]
    s = samples["double_handle_pot"]
    centres = [s.points[s.part_index == i].mean(axis=0) for i in idx]
    assert all((s.part_index == i).sum() > 20 for i in idx)
    assert np.linalg.norm(centres[0] - centres[1]) > 0.15  # on opposite sides of the pot


def test_union_surface_of_overlapping_boxes_is_uniform():
    # Two 10 cm cubes overlapping by half: the union is a 15 x 10 x 10 cm box (area 0.08 m^2).
    a = ConvexPiece("box", (0.05, 0.05, 0.05), (0.05, 0.05, 0.05))
    b = ConvexPiece("box", (0.05, 0.05, 0.05), (0.10, 0.05, 0.05))
    spec = ObjectSpec("two boxes", (PartSpec("box a", (a,), 1.0), PartSpec("box b", (b,), 1.0)))
    s = sample_surface(spec, 20000, np.random.default_rng(0))
    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([0.15, 0.1, 0.1])
    on_face = np.isclose(s.points, lo, atol=1e-9) | np.isclose(s.points, hi, atol=1e-9)
    assert on_face.any(axis=1).all()  # no interior point (the hidden faces at x = 0.05 and 0.10 are gone)
    end_face = np.isclose(s.points[:, 0], 0.15).mean()
    assert end_face == pytest.approx(0.01 / 0.08, abs=0.01)
    # Coincident top faces over the overlap are counted once: same density over the whole top face.
    top = s.points[np.isclose(s.points[:, 2], 0.1)]
    assert np.mean(top[:, 0] < 0.075) == pytest.approx(0.5, abs=0.03)


def test_sampling_is_seeded_and_transformable():
    spec = get_object("mug")
    a = sample_surface(spec, 500, np.random.default_rng(3))
    b = sample_surface(spec, 500, 3)
    assert np.array_equal(a.points, b.points) and np.array_equal(a.part_index, b.part_index)
    T = random_placement(spec, 11)
    moved = a.transformed(T)
    assert moved.frame == "base"
    assert np.allclose(moved.points, T.apply(a.points))


@pytest.mark.parametrize("kind,size", [("box", (0.03, 0.02, 0.01)), ("cylinder", (0.02, 0.04)),
                                       ("capsule", (0.015, 0.03)), ("sphere", (0.025,)),
                                       ("ellipsoid", (0.03, 0.02, 0.015))])
def test_signed_distance_matches_mesh(kind, size):
    piece = ConvexPiece(kind, size, (0.01, -0.02, 0.03), (0.9, 0.1, -0.3, 0.2))
    mesh = geo.piece_mesh(piece, sections=128, subdivisions=6)
    assert mesh.is_watertight  # the reference signed distance needs a closed mesh
    rng = np.random.default_rng(1)
    pts = rng.uniform(-0.06, 0.06, size=(2000, 3)) + piece.pos
    ref = _distance_to_mesh(mesh, pts, signed=True)
    ours = geo.piece_signed_distance(piece, pts)
    assert np.array_equal(ours < 0, ref < 0) or np.mean((ours < 0) != (ref < 0)) < 0.002
    near = np.abs(ref) < 0.002  # the ellipsoid distance is only first-order away from the surface
    assert np.abs(ours[near] - ref[near]).max() < 2e-4
    if kind != "ellipsoid":
        assert np.abs(ours - ref).max() < 2e-4
    # Exact AABB: contains the mesh and touches it.
    box = geo.piece_aabb(piece)
    assert np.allclose(box, np.stack([mesh.vertices.min(0), mesh.vertices.max(0)]), atol=2e-4)
    # Volume and area against the fine mesh.
    assert geo.piece_volume(piece) == pytest.approx(mesh.volume, rel=2e-3)
    assert geo.piece_area(piece) == pytest.approx(mesh.area, rel=2e-3)


# --------------------------------------------------------------------------------------------------
# mesh loader
# --------------------------------------------------------------------------------------------------
VOXEL_M = 0.01


def _voxel_solid(occupancy: np.ndarray, origin) -> trimesh.Trimesh:
    """A watertight mesh of the union of filled voxels (exposed voxel faces only)."""
    occ = np.asarray(occupancy, dtype=bool)
    pad = np.pad(occ, 1)
    verts, faces = [], []
    for idx in np.argwhere(occ):
        for axis in range(3):
            for sign in (1, -1):
                nb = idx + 1
                nb[axis] += sign
                if pad[tuple(nb)]:
                    continue
                c = idx + 0.5
                c[axis] += 0.5 * sign
                u, v = [a for a in range(3) if a != axis]
                quad = []
                for du, dv in ((-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)):
                    p = c.astype(float).copy()
                    p[u] += du
                    p[v] += dv
                    quad.append(p)
                n0 = len(verts)
                verts += quad
                faces += [[n0, n0 + 1, n0 + 2], [n0, n0 + 2, n0 + 3]]
    mesh = trimesh.Trimesh(np.array(verts) * VOXEL_M + np.asarray(origin), np.array(faces))
    mesh.merge_vertices()
    trimesh.repair.fix_normals(mesh)
    assert mesh.is_watertight
    return mesh


def _test_meshes() -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """A U-shaped 'basket' (concave, 8 x 2 x 6 cm, z up) and a convex 'lid' box sitting next to it."""
    occ = np.zeros((8, 2, 6), dtype=bool)
    occ[:, :, :2] = True
    occ[:2] = True
    occ[-2:] = True
    u_shape = _voxel_solid(occ, (0.0, 0.0, 0.0))
    lid = trimesh.creation.box(extents=(0.03, 0.02, 0.02))
    lid.apply_translation((0.04, 0.05, 0.01))
    return u_shape, lid


Z_UP_TO_Y_UP = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]], dtype=float)


def _write(tmp_path, suffix: str):
    u_shape, lid = _test_meshes()
    path = tmp_path / f"basket{suffix}"
    scene = trimesh.Scene()
    for mesh, name in ((u_shape, "basket_body"), (lid, "lid")):
        m = mesh.copy()
        if suffix == ".glb":
            m.apply_transform(Z_UP_TO_Y_UP)  # glTF is y up
        scene.add_geometry(m, geom_name=name, node_name=name)
    scene.export(str(path))
    return path, (u_shape, lid)


@pytest.mark.parametrize("suffix", [".glb", ".obj"])
def test_mesh_loader_keeps_parts_and_covers_the_volume(tmp_path, suffix):
    path, originals = _write(tmp_path, suffix)
    loaded = load_mesh_file(path, mass_kg=0.2, coacd_threshold=0.05, max_pieces_per_part=6)
    spec = loaded.spec
    assert spec.name == "basket"
    assert spec.part_names == ["basket body", "basket lid"]  # the stem is prefixed where a name lacks it
    assert spec.source == str(path)
    assert spec.mass_kg == pytest.approx(0.2)
    vols = np.array([m.volume for m in originals])
    assert [p.mass_kg for p in spec.parts] == pytest.approx(list(0.2 * vols / vols.sum()), rel=1e-6)
    assert len(spec.parts[0].pieces) >= 2  # the U is not one hull
    assert len(spec.parts[1].pieces) == 1  # a box is already convex
    assert all(len(p.pieces) <= 6 for p in spec.parts)
    b = geo.bounds(spec)
    assert b[0, 2] == pytest.approx(0.0, abs=1e-9) and np.allclose((b[0, :2] + b[1, :2]) / 2, 0.0, atol=1e-9)
    assert np.allclose(b[1] - b[0], (0.08, 0.06, 0.06), atol=1e-3)  # z up in both formats
    # Our z-up test meshes -> file coordinates -> object frame.
    T_obj_ours = loaded.T_obj_file @ (Z_UP_TO_Y_UP if suffix == ".glb" else np.eye(4))
    rng = np.random.default_rng(0)
    for part, original in zip(spec.parts, originals):
        moved = original.copy()
        moved.apply_transform(T_obj_ours)
        pts, _ = trimesh.sample.sample_surface(moved, 2000, seed=int(rng.integers(1 << 31)))
        # Every point of the original surface is covered by some piece, to within a few mm.
        sdf = np.min([_distance_to_mesh(geo.piece_mesh(p), pts, signed=True) for p in part.pieces], axis=0)
        assert sdf.max() < 3e-3, f"{part.name}: original surface uncovered by {sdf.max() * 1e3:.1f} mm"
        # ... and the pieces do not bloat the part: the U's notch stays (mostly) empty.
        pieces_volume = sum(geo.piece_volume(p) for p in part.pieces)
        assert pieces_volume < 1.15 * original.volume
    notch_centre = T_obj_ours @ np.array([0.04, 0.01, 0.04, 1.0])
    assert not geo.points_inside_object(spec, notch_centre[None, :3]).any()
    # The loaded object works with the ground-truth sampler like a library object.
    s = sample_surface(spec, 1000, 0)
    assert set(np.unique(s.part_index)) == {0, 1}


def test_mesh_loader_splits_by_material(tmp_path):
    u_shape, lid = _test_meshes()
    (tmp_path / "toy.mtl").write_text("newmtl handle_mat\nKd 0.9 0.1 0.1\nnewmtl toy_head_mat\nKd 0.1 0.1 0.9\n")
    lines = ["mtllib toy.mtl"]
    lines += [f"v {x} {y} {z}" for x, y, z in np.vstack([u_shape.vertices, lid.vertices])]
    n = len(u_shape.vertices)
    lines += ["usemtl handle_mat"] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in u_shape.faces]
    lines += ["usemtl toy_head_mat"] + [f"f {a + n + 1} {b + n + 1} {c + n + 1}" for a, b, c in lid.faces]
    (tmp_path / "toy.obj").write_text("\n".join(lines) + "\n")
    spec = load_object_file(tmp_path / "toy.obj", max_pieces_per_part=4)
    assert sorted(spec.part_names) == ["toy handle", "toy head"]
    handle = spec.parts[spec.part_names.index("toy handle")]
    assert handle.rgba[0] > 0.8 and handle.rgba[2] < 0.2  # colour from the material
    assert spec.mass_kg > 0


def test_mesh_loader_numbered_duplicates_are_instances_of_one_part(tmp_path):
    scene = trimesh.Scene()
    for name, x in (("body", 0.0), ("Handle.001", 0.06), ("Handle.002", -0.06)):
        box = trimesh.creation.box(extents=(0.04 if name == "body" else 0.02, 0.03, 0.03))
        box.apply_translation((x, 0.0, 0.015))
        box.apply_transform(Z_UP_TO_Y_UP)
        scene.add_geometry(box, geom_name=name, node_name=name)
    scene.export(str(tmp_path / "pan.glb"))
    spec = load_object(path=tmp_path / "pan.glb", object_name="frying_pan", mass_kg=0.5)
    assert spec.name == "frying_pan"
    assert spec.part_names == ["frying pan body", "frying pan handle", "frying pan handle"]
    assert spec.part_indices("frying pan handle") == [1, 2]
    assert np.allclose(geo.bounds(spec)[1] - geo.bounds(spec)[0], (0.14, 0.03, 0.03), atol=1e-9)


def test_mesh_loader_rejects_bad_files(tmp_path):
    with pytest.raises(MeshLoadError, match="no such file"):
        load_object_file(tmp_path / "missing.glb")
    empty = tmp_path / "empty.obj"
    empty.write_bytes(b"")
    with pytest.raises(MeshLoadError, match="empty"):
        load_object_file(empty)
    garbage = tmp_path / "garbage.glb"
    garbage.write_bytes(b"\x00\x01not a gltf at all" * 10)
    with pytest.raises(MeshLoadError, match="readable") as info:
        load_object_file(garbage)
    assert info.value.path == str(garbage)
    no_faces = tmp_path / "points.obj"
    no_faces.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(MeshLoadError, match="no triangle meshes"):
        load_object_file(no_faces)
    wrong = tmp_path / "notes.txt"
    wrong.write_text("hello")
    with pytest.raises(MeshLoadError, match="unsupported format"):
        load_object_file(wrong)


def test_mesh_loader_flags_millimetre_files(tmp_path):
    path, _ = _write(tmp_path, ".obj")
    with pytest.raises(MeshLoadError, match="scale=0.001"):
        load_object_file(path, scale=1000.0)  # as if the file were written in millimetres
    spec = load_object_file(path, scale=2.0, max_pieces_per_part=4)
    assert np.allclose(geo.bounds(spec)[1] - geo.bounds(spec)[0], (0.16, 0.12, 0.12), atol=2e-3)


# --------------------------------------------------------------------------------------------------
# placement
# --------------------------------------------------------------------------------------------------
def test_random_placement_is_seeded_and_inside_the_region():
    from roboseg.cell import OBJECT_REGION_CENTRE_XY_M, OBJECT_REGION_HALF_SIZE_XY_M, TABLE_TOP_Z_M

    spec = get_object("kettle")
    poses = [random_placement(spec, np.random.default_rng(s)) for s in range(20)]
    assert random_placement(spec, np.random.default_rng(5)) == poses[5]
    xy = np.array([T.translation[:2] for T in poses])
    assert np.all(np.abs(xy - OBJECT_REGION_CENTRE_XY_M) <= np.asarray(OBJECT_REGION_HALF_SIZE_XY_M) + 1e-12)
    assert all(T.parent == "base" and T.child == "obj" for T in poses)
    assert all(T.translation[2] == TABLE_TOP_Z_M and np.allclose(T.rotation[:, 2], (0, 0, 1)) for T in poses)
    yaws = np.array([np.arctan2(T.rotation[1, 0], T.rotation[0, 0]) for T in poses])
    assert np.ptp(yaws) > 2.0  # the yaw really varies
