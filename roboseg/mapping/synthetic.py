"""Synthetic part-labelled scenes rendered by ray casting: a test fixture for the mapper without the twin.

A :class:`SyntheticScene` is a set of triangle meshes in the base frame, each carrying a part index (or -1 for
the table / background), rendered with Open3D's ``RaycastingScene`` into exact depth, part-label images and a
textured colour image (a checker pattern, so intensity-based odometry has something to lock on to).
:func:`orbit_poses` gives camera poses on a sphere around a target, and :func:`render_scan` produces
:class:`RGBDFrame` sequences with optional depth noise and a kinematic pose error (a fixed hand-eye offset),
exactly the inputs the twin produces. Everything here is simulated; it exists so that TSDF fusion, voting,
the service and the metrics can be checked on scenes whose answer is known.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from roboseg.camera.frame import RGBDFrame
from roboseg.camera.intrinsics import CameraIntrinsics
from roboseg.geometry.transforms import Transform, look_at

BACKGROUND_PART = -1
# Side of one square of the procedural checker texture (m).
CHECKER_SIZE_M = 0.015
# Brightness of the dark checker squares relative to the light ones.
CHECKER_DARK_FACTOR = 0.6
# Phase of the checker grid (in squares), so faces at round coordinates (z = 0) do not sit on a cell edge.
CHECKER_PHASE = 0.37


@dataclass
class LabelledMesh:
    """A triangle mesh (base frame, m) of one part (``part`` = index into ``part_names``; -1 = background)."""

    vertices: np.ndarray
    triangles: np.ndarray
    part: int
    rgb: tuple[int, int, int] = (180, 180, 180)


@dataclass
class SyntheticScene:
    """Labelled meshes plus the part names they index. ``part_names`` may repeat (two "pot handle" parts)."""

    meshes: list[LabelledMesh]
    part_names: list[str]
    name: str = "synthetic"
    _scene: object = field(default=None, init=False, repr=False)
    _geom_part: np.ndarray | None = field(default=None, init=False, repr=False)
    _geom_rgb: np.ndarray | None = field(default=None, init=False, repr=False)

    def _build(self):
        import open3d as o3d

        scene = o3d.t.geometry.RaycastingScene()
        parts, rgbs = [], []
        for m in self.meshes:
            mesh = o3d.t.geometry.TriangleMesh()
            mesh.vertex.positions = o3d.core.Tensor(np.asarray(m.vertices, dtype=np.float32))
            mesh.triangle.indices = o3d.core.Tensor(np.asarray(m.triangles, dtype=np.int32))
            gid = scene.add_triangles(mesh)
            assert gid == len(parts)
            parts.append(m.part)
            rgbs.append(m.rgb)
        self._scene = scene
        self._geom_part = np.array(parts + [BACKGROUND_PART], dtype=np.int32)
        self._geom_rgb = np.array(rgbs + [(0, 0, 0)], dtype=np.float32)

    def render(self, T_base_cam: Transform, intrinsics: CameraIntrinsics,
               max_range_m: float = 3.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exact (depth (H, W) float32 m, labels (H, W) int32, colour (H, W, 3) uint8) seen from ``T_base_cam``.

        Pixels with no hit or beyond ``max_range_m`` get depth 0 and label -1.
        """
        import open3d as o3d

        if self._scene is None:
            self._build()
        h, w = intrinsics.height, intrinsics.width
        v, u = np.mgrid[0:h, 0:w].astype(np.float64)
        d_cam = np.stack([(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy,
                          np.ones_like(u)], axis=-1)  # z = 1, so the hit distance is the z-depth
        d_base = d_cam @ T_base_cam.rotation.T
        origin = np.broadcast_to(T_base_cam.translation, d_base.shape)
        rays = np.concatenate([origin, d_base], axis=-1).astype(np.float32)
        hit = self._scene.cast_rays(o3d.core.Tensor(rays))
        t = hit["t_hit"].numpy()
        gid = hit["geometry_ids"].numpy().astype(np.int64)
        ok = np.isfinite(t) & (t <= max_range_m)
        gid = np.where(ok, gid, len(self._geom_part) - 1)
        depth = np.where(ok, t, 0.0).astype(np.float32)
        labels = self._geom_part[gid]
        # Procedural checker texture in base coordinates: intensity odometry needs image gradients.
        p = T_base_cam.translation + d_base * np.where(ok, t, 0.0)[..., None]
        cells = np.floor(p / CHECKER_SIZE_M + CHECKER_PHASE).astype(np.int64).sum(axis=-1)
        shade = np.where(cells % 2 == 0, 1.0, CHECKER_DARK_FACTOR)
        colour = np.clip(self._geom_rgb[gid] * shade[..., None], 0, 255).astype(np.uint8)
        return depth, labels.astype(np.int32), colour

    def sample_surface(self, n: int, rng: np.random.Generator,
                       include_background: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Area-uniform surface samples: (points (n, 3) m, part index (n,)). Background meshes excluded by default."""
        tris, parts = [], []
        for m in self.meshes:
            if m.part == BACKGROUND_PART and not include_background:
                continue
            t = np.asarray(m.vertices, dtype=np.float64)[np.asarray(m.triangles)]
            tris.append(t)
            parts.append(np.full(len(t), m.part, dtype=np.int32))
        tri = np.concatenate(tris)
        part = np.concatenate(parts)
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        idx = rng.choice(len(tri), size=n, p=area / area.sum())
        r1, r2 = rng.random(n), rng.random(n)
        s = np.sqrt(r1)
        a, b, c = 1 - s, s * (1 - r2), s * r2
        pts = a[:, None] * tri[idx, 0] + b[:, None] * tri[idx, 1] + c[:, None] * tri[idx, 2]
        return pts, part[idx]


def _trimesh_to_labelled(mesh, part: int, rgb) -> LabelledMesh:
    return LabelledMesh(np.asarray(mesh.vertices), np.asarray(mesh.faces), part, tuple(int(c) for c in rgb))


def mug_scene(centre_xy=(0.45, 0.10), table: bool = True) -> SyntheticScene:
    """A mug: a closed cylinder body (r 40 mm, h 100 mm) and a ring handle on the +x side."""
    import trimesh

    cx, cy = centre_xy
    body = trimesh.creation.cylinder(radius=0.04, height=0.10, sections=48)
    body.apply_translation([cx, cy, 0.05])
    handle = trimesh.creation.annulus(r_min=0.022, r_max=0.032, height=0.014, sections=32)
    handle.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    handle.apply_translation([cx + 0.052, cy, 0.055])
    # Cut the annulus where it enters the body: keep the outer half only.
    keep = handle.triangles_center[:, 0] > cx + 0.036
    handle.update_faces(keep)
    meshes = [_trimesh_to_labelled(body, 0, (200, 60, 50)), _trimesh_to_labelled(handle, 1, (60, 90, 200))]
    if table:
        meshes.append(table_mesh())
    return SyntheticScene(meshes, ["mug body", "mug handle"], name="synthetic mug")


def pot_scene(centre_xy=(0.45, 0.10), table: bool = True) -> SyntheticScene:
    """A pot: a cylinder body (r 70 mm, h 90 mm) with two box handles on opposite sides, both "pot handle"."""
    import trimesh

    cx, cy = centre_xy
    body = trimesh.creation.cylinder(radius=0.07, height=0.09, sections=64)
    body.apply_translation([cx, cy, 0.045])
    meshes = [_trimesh_to_labelled(body, 0, (150, 150, 160))]
    for i, sgn in enumerate((1.0, -1.0)):
        h = trimesh.creation.box(extents=[0.05, 0.03, 0.015])
        h.apply_translation([cx + sgn * (0.07 + 0.025), cy, 0.08])
        meshes.append(_trimesh_to_labelled(h, 1 + i, (40, 40, 40)))
    if table:
        meshes.append(table_mesh())
    return SyntheticScene(meshes, ["pot body", "pot handle", "pot handle"], name="synthetic pot")


def table_mesh(size_m: float = 1.2, centre_xy=(0.45, 0.10)) -> LabelledMesh:
    """The table top (z = 0) as a background mesh."""
    import trimesh

    slab = trimesh.creation.box(extents=[size_m, size_m, 0.02])
    slab.apply_translation([centre_xy[0], centre_xy[1], -0.01])
    return _trimesh_to_labelled(slab, BACKGROUND_PART, (170, 150, 120))


def orbit_poses(n: int, target=(0.45, 0.10, 0.05), radius_m: float = 0.40, elevation_deg=(35.0, 60.0),
                turns: float = 1.0, start_azimuth_rad: float = 0.0) -> list[Transform]:
    """``n`` camera poses (T_base_cam, optical convention) on a sphere around ``target``, looking at it.

    The azimuth sweeps ``turns`` full circles while the elevation goes linearly through ``elevation_deg``.
    """
    target = np.asarray(target, dtype=np.float64)
    s = np.linspace(0.0, 1.0, n, endpoint=False) if n > 1 else np.zeros(1)
    az = start_azimuth_rad + 2 * np.pi * turns * s
    el = np.radians(elevation_deg[0] + (elevation_deg[1] - elevation_deg[0]) * s)
    poses = []
    for a, e in zip(az, el):
        eye = target + radius_m * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
        poses.append(look_at(eye, target))
    return poses


def pose_error(translation_m: float, rotation_rad: float, rng: np.random.Generator) -> Transform:
    """A rigid error of exactly the given magnitudes in random directions (T_cam_camerr, applied on the right)."""
    t = rng.normal(size=3)
    t *= translation_m / max(np.linalg.norm(t), 1e-12)
    axis = rng.normal(size=3)
    axis /= max(np.linalg.norm(axis), 1e-12)
    return Transform.from_rotvec(axis * rotation_rad, t, "cam", "cam")


def render_scan(scene: SyntheticScene, poses: list[Transform], intrinsics: CameraIntrinsics, *,
                rng: np.random.Generator | None = None, depth_noise_at_1m_m: float = 0.0,
                hand_eye_error: Transform | None = None, fps: float = 30.0) -> list[RGBDFrame]:
    """Render frames from ``poses`` (true poses). Returns RGBDFrames with labels and T_base_cam_true set.

    depth_noise_at_1m_m: axial Gaussian depth noise sigma at 1 m; it grows with z^2 like a stereo sensor.
    hand_eye_error: constant error composed on the right of the true pose to form the kinematic T_base_cam.
    """
    rng = rng or np.random.default_rng(0)
    frames = []
    for i, T in enumerate(poses):
        depth, labels, colour = scene.render(T, intrinsics)
        if depth_noise_at_1m_m > 0:
            valid = depth > 0
            noise = rng.normal(size=depth.shape).astype(np.float32) * depth_noise_at_1m_m * depth ** 2
            depth = np.where(valid, depth + noise, 0.0).astype(np.float32)
        T_kin = T @ hand_eye_error if hand_eye_error is not None else T
        frames.append(RGBDFrame(colour=colour, depth=depth, intrinsics=intrinsics, timestamp=i / fps,
                                joint_positions=np.zeros(6), T_base_cam=T_kin.renamed("base", "cam"), index=i,
                                labels=labels, T_base_cam_true=T))
    return frames
