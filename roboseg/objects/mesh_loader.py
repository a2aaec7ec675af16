"""Bring your own object: load a GLB/GLTF/OBJ file as a part-labelled :class:`ObjectSpec`.

Parts are the file's named sub-meshes: the scene's geometry (glTF mesh/primitive, OBJ ``o`` object) names, or its
material names where the file splits by material only. Each part is decomposed into convex pieces with CoACD (a
part that is already convex is kept as its hull), so the simulator collides with its real, possibly concave shape.

Conventions: glTF is +Y up (its specification), OBJ is taken as +Z up; override with ``up_axis``. Lengths are
multiplied by ``scale`` to get metres. The object is re-centred so its footprint centre is the origin and its lowest
point is z = 0, like the library objects. Mass is split over the parts in proportion to their volumes.
"""

from __future__ import annotations

import logging
import re
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import trimesh

from roboseg.errors import MeshLoadError
from roboseg.objects.geometry import bounds, piece_volume
from roboseg.objects.spec import ConvexPiece, ObjectSpec, PartSpec

log = logging.getLogger(__name__)

SUPPORTED_SUFFIXES = (".glb", ".gltf", ".obj")
# Plausible tabletop object sizes (largest extent, m); outside them the units are probably wrong.
MAX_OBJECT_SIZE_M = 1.0
MIN_OBJECT_SIZE_M = 0.005
# Density (kg/m^3) used when no total mass is given: a solid plastic / hardwood-like average.
DEFAULT_DENSITY_KG_M3 = 700.0
DEFAULT_FRICTION = 0.6
# CoACD defaults: concavity threshold (smaller = more, tighter pieces) and a cap on pieces per part.
DEFAULT_COACD_THRESHOLD = 0.05
DEFAULT_MAX_PIECES_PER_PART = 8
# More pieces than this in one object slow the simulator noticeably (a warning, not an error).
MANY_PIECES = 40
# A part whose volume is within this fraction of its convex hull's is already convex: no decomposition.
CONVEX_VOLUME_RATIO = 0.99
# Parts whose thinnest oriented extent exceeds the gripper stroke (m) are marked not graspable.
GRIPPER_STROKE_M = 0.085
# A mesh piece needs at least this many distinct hull vertices (a tetrahedron).
MIN_HULL_VERTICES = 4
# Colours for parts whose file gives none (RGBA).
FALLBACK_PALETTE = ((0.85, 0.33, 0.10, 1.0), (0.00, 0.45, 0.74, 1.0), (0.47, 0.67, 0.19, 1.0),
                    (0.93, 0.69, 0.13, 1.0), (0.49, 0.18, 0.56, 1.0), (0.30, 0.75, 0.93, 1.0))

# Rotation taking +Y-up coordinates to +Z-up (x stays, y -> z, z -> -y).
_Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
# Suffixes that name a material rather than a part ("handle_mat" -> "handle") and numbering added by exporters
# for duplicate names ("pot handle.001", "pot handle_1" -> "pot handle": same part name, another instance).
_MATERIAL_SUFFIX = re.compile(r"[\s_.-]*(mat|mtl|material)$", re.IGNORECASE)
_DUPLICATE_SUFFIX = re.compile(r"([._]\d{1,3})+$")


def _human(name: str) -> str:
    """'watering_can-Handle.001' -> 'watering can handle' (lowercase words separated by single spaces)."""
    name = _DUPLICATE_SUFFIX.sub("", name.strip())
    name = _MATERIAL_SUFFIX.sub("", name)
    return " ".join(re.split(r"[\s_\-.]+", name)).strip().lower()


def part_name_for(raw: str, object_name: str) -> str:
    """A self-contained part name: the cleaned sub-mesh name, prefixed with the object name if it lacks it."""
    name = _human(raw) or "part"
    obj = _human(object_name)
    if obj and not name.startswith(obj) and obj not in name:
        name = f"{obj} {name}"
    return name


def _colour_of(geom: trimesh.Trimesh, index: int) -> tuple[float, float, float, float]:
    """The part's base colour from its material or vertex/face colours, else a palette colour."""
    visual = geom.visual
    try:
        material = getattr(visual, "material", None)
        rgba = None
        if material is not None:
            rgba = getattr(material, "baseColorFactor", None)
            if rgba is None:
                rgba = getattr(material, "main_color", None)
        elif getattr(visual, "kind", None) in ("vertex", "face"):
            rgba = visual.main_color
        if rgba is not None:
            c = np.asarray(rgba, dtype=np.float64).ravel()
            if c.size >= 3:
                c = c / 255.0 if c.max() > 1.0 else c
                return (float(c[0]), float(c[1]), float(c[2]), float(c[3]) if c.size > 3 else 1.0)
    except (AttributeError, ValueError, TypeError):
        pass
    return FALLBACK_PALETTE[index % len(FALLBACK_PALETTE)]


def _read_scene(path: Path) -> trimesh.Scene:
    try:
        loaded = trimesh.load(str(path), force="scene", split_objects=True, group_material=True)
    except Exception as exc:  # trimesh raises many types for corrupt files; report them all the same way
        raise MeshLoadError(str(path), f"not a readable {path.suffix.lstrip('.').upper()} file "
                                       f"({type(exc).__name__}: {exc})") from exc
    if not isinstance(loaded, trimesh.Scene):
        raise MeshLoadError(str(path), f"trimesh returned a {type(loaded).__name__}, not a scene")
    return loaded


def _named_meshes(scene: trimesh.Scene, path: Path, up: np.ndarray) -> list[tuple[str, trimesh.Trimesh]]:
    """(raw name, mesh in the file's world frame, z up) for every triangle geometry instance of the scene."""
    out = []
    file_order = _obj_name_order(path) if path.suffix.lower() == ".obj" else {}
    file_order = file_order or {g: k for k, g in enumerate(scene.geometry)}
    for node in sorted(scene.graph.nodes_geometry, key=lambda n: (file_order.get(scene.graph[n][1], 0), str(n))):
        transform, geom_name = scene.graph[node]
        geom = scene.geometry.get(geom_name)
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue  # point clouds, paths and empty meshes carry no volume
        mesh = geom.copy()
        mesh.apply_transform(up @ transform)
        # Prefer the geometry name; fall back to the node name when the geometry is anonymous.
        raw = geom_name if not re.fullmatch(r"(geometry|mesh)?[_\s]*\d*", geom_name.lower()) else node
        out.append((raw, mesh))
    if not out:
        raise MeshLoadError(str(path), "the file contains no triangle meshes (empty, or only points/lines)")
    # Exporters number the primitives of one mesh that differ by material ("cup", "cup_1"): name those parts
    # by their materials instead, when that tells them apart.
    cleaned = [_human(raw) for raw, _ in out]
    materials = [_material_name(m) for _, m in out]
    for k, (raw, mesh) in enumerate(out):
        same = [j for j, c in enumerate(cleaned) if c == cleaned[k]]
        mats = {materials[j] for j in same}
        if len(same) > 1 and None not in mats and len(mats) == len(same):
            out[k] = (materials[k], mesh)
    return out


def _obj_name_order(path: Path) -> dict[str, int]:
    """First-appearance order of object/group/material names in an OBJ file (trimesh does not keep it)."""
    order: dict[str, int] = {}
    with open(path, "r", errors="replace") as f:
        for line in f:
            if line[:2] in ("o ", "g ") or line.startswith("usemtl "):
                order.setdefault(line.split(maxsplit=1)[1].strip() if " " in line.strip() else "", len(order))
    return order


def _material_name(mesh: trimesh.Trimesh) -> str | None:
    material = getattr(mesh.visual, "material", None)
    name = getattr(material, "name", None) if material is not None else None
    return name if name and _human(name) else None



def _decompose(mesh: trimesh.Trimesh, *, threshold: float, max_pieces: int, resolution: int, seed: int,
               label: str, options: Mapping[str, Any]) -> list[np.ndarray]:
    """Convex pieces (vertex arrays, object frame) that cover ``mesh``."""
    hull = mesh.convex_hull
    if mesh.is_watertight and mesh.volume > 0 and mesh.volume >= CONVEX_VOLUME_RATIO * hull.volume:
        log.debug("part %s is convex: kept as its hull", label)
        return [np.asarray(hull.vertices)]
    if not mesh.is_watertight:
        # CoACD first remeshes open surfaces into thin closed shells, which take many cuts (minutes for a tray).
        log.warning("part %s is not a closed surface; CoACD will remesh it and may take minutes (raise "
                    "coacd_threshold or pass coacd_options={'preprocess_resolution': 20} to speed it up)", label)
    try:
        import coacd
    except ImportError as exc:  # a core dependency, but say so clearly if the wheel is missing
        from roboseg.errors import MissingDependencyError

        raise MissingDependencyError("coacd", backend="mesh loader", install="pip install coacd") from exc
    coacd.set_log_level("error")
    t0 = time.perf_counter()
    settings = dict(threshold=threshold, max_convex_hull=max_pieces, resolution=resolution, seed=seed)
    settings.update(options)
    try:
        parts = coacd.run_coacd(coacd.Mesh(np.asarray(mesh.vertices, dtype=np.float64),
                                           np.asarray(mesh.faces, dtype=np.int32)), **settings)
    except TypeError as exc:  # an unknown key in coacd_options
        raise ValueError(f"bad CoACD option in {dict(options)}: {exc}") from exc
    log.debug("CoACD split %s into %d pieces in %.2f s", label, len(parts), time.perf_counter() - t0)
    pieces = [np.asarray(v, dtype=np.float64) for v, _ in parts if len(v) >= MIN_HULL_VERTICES]
    if not pieces:
        log.warning("CoACD returned no pieces for %s; using its convex hull", label)
        return [np.asarray(hull.vertices)]
    return pieces


def _mesh_piece(vertices: np.ndarray, shift: np.ndarray) -> ConvexPiece:
    v = vertices + shift
    c = v.mean(axis=0)
    local = v - c
    local.setflags(write=False)
    return ConvexPiece("mesh", (), tuple(float(x) for x in c), (1.0, 0.0, 0.0, 0.0), local)


@dataclass(frozen=True)
class LoadedMesh:
    """A loaded mesh file: the object, the transform from file coordinates to the object frame (scale and up axis
    included, so it is a similarity, not rigid, when ``scale != 1``) and each part's original mesh (object frame)."""

    spec: ObjectSpec
    T_obj_file: np.ndarray  # (4, 4)
    part_meshes: tuple[trimesh.Trimesh, ...]


def load_object_file(path: str | Path, **options) -> ObjectSpec:
    """Load a GLB/GLTF/OBJ file as a part-labelled object; see :func:`load_mesh_file` for the options."""
    return load_mesh_file(path, **options).spec


def load_mesh_file(path: str | Path, *, mass_kg: float | None = None, density_kg_m3: float = DEFAULT_DENSITY_KG_M3,
                     friction: float = DEFAULT_FRICTION, scale: float = 1.0,
                     up_axis: Literal["auto", "y", "z"] = "auto", name: str | None = None,
                     coacd_threshold: float = DEFAULT_COACD_THRESHOLD,
                     max_pieces_per_part: int = DEFAULT_MAX_PIECES_PER_PART, coacd_resolution: int = 2000,
                     seed: int = 0, part_names: Sequence[str] | None = None,
                     coacd_options: Mapping[str, Any] | None = None) -> LoadedMesh:
    """Load a GLB/GLTF/OBJ file as a part-labelled object, with its file-to-object transform and source meshes.

    Args:
        path: the mesh file.
        mass_kg: total mass (kg), split over parts by volume; ``None`` uses ``density_kg_m3`` times the volume.
        friction: sliding friction coefficient of every part.
        scale: multiplies file lengths to get metres (e.g. 0.001 for a file in millimetres).
        up_axis: the file's up axis; ``auto`` is ``y`` for glTF (its specification) and ``z`` for OBJ.
        name: object name (default: the file stem); part names lacking it get it as a prefix.
        coacd_threshold: CoACD concavity threshold (0.01-1; smaller gives more, tighter pieces).
        max_pieces_per_part: cap on convex pieces per part (CoACD merges down to it).
        coacd_resolution: CoACD sampling resolution.
        seed: CoACD random seed (the decomposition is deterministic for a seed).
        part_names: optional new names for the parts, in file order (must match their number).
        coacd_options: further ``coacd.run_coacd`` keyword arguments (e.g. ``preprocess_resolution``,
            ``mcts_iterations``), overriding the ones above.

    Raises:
        MeshLoadError: missing/unreadable file, unsupported format, no meshes, or an implausible size.
    """
    t0 = time.perf_counter()
    path = Path(path)
    if not path.is_file():
        raise MeshLoadError(str(path), "no such file")
    if path.suffix.lower() not in SUPPORTED_SUFFIXES:
        raise MeshLoadError(str(path), f"unsupported format {path.suffix!r}; "
                                       f"use one of {', '.join(SUPPORTED_SUFFIXES)}")
    if path.stat().st_size == 0:
        raise MeshLoadError(str(path), "the file is empty (0 bytes)")
    if not scale > 0:
        raise MeshLoadError(str(path), f"scale must be positive, got {scale}")
    if mass_kg is not None and not mass_kg > 0:
        raise MeshLoadError(str(path), f"mass_kg must be positive, got {mass_kg}")
    if not max_pieces_per_part >= 1:
        raise MeshLoadError(str(path), f"max_pieces_per_part must be at least 1, got {max_pieces_per_part}")
    if up_axis == "auto":
        up_axis = "y" if path.suffix.lower() in (".glb", ".gltf") else "z"
    if up_axis not in ("y", "z"):
        raise MeshLoadError(str(path), f"up_axis must be 'auto', 'y' or 'z', got {up_axis!r}")
    object_name = name or _human(path.stem).replace(" ", "_") or "object"

    scene = _read_scene(path)
    up = (_Y_UP_TO_Z_UP if up_axis == "y" else np.eye(4)) @ np.diag([scale, scale, scale, 1.0])
    meshes = _named_meshes(scene, path, up)
    if part_names is not None and len(part_names) != len(meshes):
        raise MeshLoadError(str(path), f"{len(part_names)} part names given for {len(meshes)} parts "
                                       f"({', '.join(n for n, _ in meshes)})")

    all_vertices = np.vstack([m.vertices for _, m in meshes])
    extent = all_vertices.max(axis=0) - all_vertices.min(axis=0)
    if extent.max() > MAX_OBJECT_SIZE_M:
        raise MeshLoadError(str(path), f"the object is {extent.max():.3g} m across (after scale={scale}), larger than "
                                       f"a tabletop object ({MAX_OBJECT_SIZE_M} m): the file is probably in "
                                       f"millimetres or centimetres; pass scale=0.001 or scale=0.01")
    if extent.max() < MIN_OBJECT_SIZE_M:
        raise MeshLoadError(str(path), f"the object is only {extent.max():.3g} m across (after scale={scale}); "
                                       f"pass a scale that gives metres (e.g. scale=1000 for kilometres)")

    decomposed = []
    for k, (raw, mesh) in enumerate(meshes):
        label = part_names[k] if part_names is not None else part_name_for(raw, object_name)
        pieces = _decompose(mesh, threshold=coacd_threshold, max_pieces=max_pieces_per_part,
                            resolution=coacd_resolution, seed=seed, label=label, options=coacd_options or {})
        decomposed.append((label, raw, mesh, pieces))

    # Re-centre on the pieces (they are what the simulator collides with): footprint centre at 0, lowest at z = 0.
    stacked = np.vstack([v for *_, pieces in decomposed for v in pieces])
    lo, hi = stacked.min(axis=0), stacked.max(axis=0)
    shift = np.array([-(lo[0] + hi[0]) / 2.0, -(lo[1] + hi[1]) / 2.0, -lo[2]])

    volumes = []
    for _, _, mesh, pieces in decomposed:
        v = abs(float(mesh.volume)) if mesh.is_watertight else 0.0
        volumes.append(v if v > 0 else sum(float(trimesh.Trimesh(p).convex_hull.volume) for p in pieces))
    volumes = np.array(volumes)
    total_mass = mass_kg if mass_kg is not None else float(density_kg_m3 * volumes.sum())
    masses = total_mass * volumes / volumes.sum()

    parts = []
    for k, ((label, raw, mesh, pieces), m) in enumerate(zip(decomposed, masses)):
        thinnest = float(np.min(mesh.bounding_box_oriented.primitive.extents))
        parts.append(PartSpec(label, tuple(_mesh_piece(p, shift) for p in pieces), float(m), friction,
                              _colour_of(mesh, k), graspable=thinnest <= GRIPPER_STROKE_M))
    spec = ObjectSpec(object_name, tuple(parts), f"loaded from {path.name}", str(path))
    n_pieces = sum(len(p.pieces) for p in parts)
    if n_pieces > MANY_PIECES:
        log.warning("%s: %d convex pieces will slow the simulation; lower max_pieces_per_part (now %d) or raise "
                    "coacd_threshold (now %g)", path, n_pieces, max_pieces_per_part, coacd_threshold)

    size = bounds(spec)
    log.info("loaded %s as object %r: %d parts, %d convex pieces, %.3f x %.3f x %.3f m, %.3f kg (%s) in %.2f s",
             path, object_name, len(parts), sum(len(p.pieces) for p in parts), *(size[1] - size[0]), total_mass,
             "given" if mass_kg is not None else f"{density_kg_m3:g} kg/m^3", time.perf_counter() - t0)
    for (label, raw, _, pieces), part, vol in zip(decomposed, parts, volumes):
        hull_vol = sum(piece_volume(pc) for pc in part.pieces)
        log.info("  part %r (from %r): %d pieces, volume %.1f cm^3 (pieces %.1f cm^3), %.3f kg%s", label, raw,
                 len(pieces), vol * 1e6, hull_vol * 1e6, part.mass_kg, "" if part.graspable else ", not graspable")
    T_obj_file = np.eye(4)
    T_obj_file[:3, 3] = shift
    T_obj_file = T_obj_file @ up
    moved = []
    for _, _, mesh, _ in decomposed:
        m = mesh.copy()
        m.apply_translation(shift)
        moved.append(m)
    return LoadedMesh(spec, T_obj_file, tuple(moved))


__all__ = ["LoadedMesh", "load_mesh_file", "load_object_file", "part_name_for", "SUPPORTED_SUFFIXES"]
