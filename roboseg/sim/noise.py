"""Sensor realism for the twin: a stereo depth-noise model and the kinematic camera-pose error.

Depth (D435i-like active stereo):
  1. invalid where the true depth jumps by more than a threshold to a 4-neighbour (or to "nothing hit"):
     stereo matching fails at occlusion boundaries;
  2. invalid at grazing incidence, from normals estimated on the depth image itself;
  3. axial Gaussian noise sigma_z = sigma_disparity_px * z^2 / (fx * baseline): disparity noise mapped to depth;
  4. quantisation to the sensor's depth unit (1 mm);
  5. random dropout and the measurable range [min_range, max_range].

Pose: joint readings carry fresh encoder noise per read; the believed hand-eye transform differs from the true
camera mount by one rigid error drawn once per run.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from roboseg.camera.intrinsics import CameraIntrinsics
from roboseg.geometry.transforms import Transform
from roboseg.sim.config import DepthNoiseConfig, PoseErrorConfig

# Independent random streams derived from one run seed: np.random.default_rng([seed, STREAM]).
STREAM_DEPTH = 1
STREAM_JOINTS = 2
STREAM_HAND_EYE = 3


def rng_for(seed: int, stream: int) -> np.random.Generator:
    """The generator of one named stream of a seeded run."""
    return np.random.default_rng([int(seed), int(stream)])


def stereo_sigma_m(z_m: np.ndarray | float, cfg: DepthNoiseConfig, fx_px: float) -> np.ndarray | float:
    """Axial depth-noise standard deviation (m) at depth ``z_m`` (m) for a stereo pair of focal ``fx_px``."""
    return cfg.sigma_disparity_px * np.square(z_m) / (fx_px * cfg.baseline_m)


def depth_discontinuities(depth: np.ndarray, threshold_m: float) -> np.ndarray:
    """Pixels whose depth differs from a 4-neighbour by more than ``threshold_m``; 0 (nothing) counts as far."""
    z = np.where(depth > 0, depth, np.inf).astype(np.float64)
    bad = np.zeros(depth.shape, dtype=bool)
    with np.errstate(invalid="ignore"):  # inf - inf where two "nothing" pixels meet
        dv = np.abs(np.diff(z, axis=0)) > threshold_m
        dh = np.abs(np.diff(z, axis=1)) > threshold_m
    bad[:-1, :] |= dv
    bad[1:, :] |= dv
    bad[:, :-1] |= dh
    bad[:, 1:] |= dh
    return bad & (depth > 0)


def _diff_u(a: np.ndarray) -> np.ndarray:
    g = np.empty_like(a)
    g[:, 1:-1] = (a[:, 2:] - a[:, :-2]) * 0.5
    g[:, 0] = a[:, 1] - a[:, 0]
    g[:, -1] = a[:, -1] - a[:, -2]
    return g


def _diff_v(a: np.ndarray) -> np.ndarray:
    g = np.empty_like(a)
    g[1:-1] = (a[2:] - a[:-2]) * 0.5
    g[0] = a[1] - a[0]
    g[-1] = a[-1] - a[-2]
    return g


def _normal_terms(depth: np.ndarray, intrinsics: CameraIntrinsics):
    """Unnormalised normals (nx, ny, nz) from central differences of the back-projected points, the ray
    components (xr, yr, 1) and where the normal is defined (the pixel and its 4-neighbours have depth)."""
    h, w = depth.shape
    xr = ((np.arange(w, dtype=np.float32) - intrinsics.cx) / intrinsics.fx)[None, :]
    yr = ((np.arange(h, dtype=np.float32) - intrinsics.cy) / intrinsics.fy)[:, None]
    z = depth.astype(np.float32)
    x, y = z * xr, z * yr
    xu, yu, zu = _diff_u(x), _diff_u(y), _diff_u(z)
    xv, yv, zv = _diff_v(x), _diff_v(y), _diff_v(z)
    nx = yu * zv - zu * yv
    ny = zu * xv - xu * zv
    nz = xu * yv - yu * xv
    valid = depth > 0
    ok = valid.copy()
    ok[1:, :] &= valid[:-1, :]
    ok[:-1, :] &= valid[1:, :]
    ok[:, 1:] &= valid[:, :-1]
    ok[:, :-1] &= valid[:, 1:]
    return (nx, ny, nz), (xr, yr), ok


def depth_normals(depth: np.ndarray, intrinsics: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Unit surface normals (H, W, 3) in the camera frame from a depth image (m), facing the camera,
    and a mask of pixels where they are defined (the pixel and its 4-neighbours have depth)."""
    (nx, ny, nz), (xr, yr), ok = _normal_terms(depth, intrinsics)
    n = np.stack([nx, ny, nz], axis=-1).astype(np.float64)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    n /= np.maximum(norm, 1e-12)
    facing_away = (nx * xr + ny * yr + nz) > 0  # the view ray is +P: normals must point against it
    n[facing_away] *= -1.0
    return n, ok & (norm[..., 0] > 0)


def incidence_angle(depth: np.ndarray, intrinsics: CameraIntrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Angle (rad) between each pixel's view ray and its surface normal, and where it is defined."""
    (nx, ny, nz), (xr, yr), ok = _normal_terms(depth, intrinsics)
    dot = np.abs(nx * xr + ny * yr + nz).astype(np.float64)
    n2 = (nx * nx + ny * ny + nz * nz).astype(np.float64)
    r2 = (xr * xr + yr * yr + 1.0).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.clip(dot / np.sqrt(n2 * r2), 0.0, 1.0)
    return np.arccos(np.nan_to_num(cos, nan=1.0)), ok & (n2 > 0)


def grazing_mask(depth: np.ndarray, intrinsics: CameraIntrinsics, max_angle_rad: float) -> np.ndarray:
    """Pixels seen at an incidence angle above ``max_angle_rad`` (fast: compares squared cosines, float32)."""
    (nx, ny, nz), (xr, yr), ok = _normal_terms(depth, intrinsics)
    dot = nx * xr + ny * yr + nz
    n2 = nx * nx + ny * ny + nz * nz
    r2 = xr * xr + yr * yr + np.float32(1.0)
    c2 = np.float32(math.cos(max_angle_rad) ** 2)
    return ok & (n2 > 0) & (dot * dot < c2 * n2 * r2)


class DepthNoiseModel:
    """Turns the renderer's exact depth into a stereo sensor's depth (seeded, see the module doc).

    ``fx_px`` is the focal length of the configured sensor (full resolution), so the noise level does not
    change when the twin renders at a reduced scale.
    """

    def __init__(self, cfg: DepthNoiseConfig, rng: np.random.Generator, fx_px: float):
        self.cfg = cfg
        self.rng = rng
        self.fx_px = float(fx_px)

    def invalid_mask(self, depth: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
        """Pixels a stereo sensor would not report (before noise): discontinuities, grazing, out of range."""
        cfg = self.cfg
        bad = depth_discontinuities(depth, cfg.discontinuity_threshold_m)
        bad |= grazing_mask(depth, intrinsics, math.radians(cfg.grazing_angle_deg))
        bad |= (depth > 0) & ((depth < cfg.min_range_m) | (depth > cfg.max_range_m))
        return bad

    def apply(self, depth: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
        """Noisy float32 depth (m, 0 invalid) from exact depth (m, 0 = nothing hit)."""
        depth = np.asarray(depth, dtype=np.float32)
        if not self.cfg.enabled:
            return depth.copy()
        cfg = self.cfg
        bad = self.invalid_mask(depth, intrinsics) | (depth <= 0)
        z = depth.astype(np.float64)
        noisy = z + self.rng.standard_normal(z.shape, dtype=np.float32) * stereo_sigma_m(z, cfg, self.fx_px)
        if cfg.quantisation_m > 0:
            noisy = np.round(noisy / cfg.quantisation_m) * cfg.quantisation_m
        if cfg.dropout_rate > 0:
            bad |= self.rng.random(z.shape, dtype=np.float32) < cfg.dropout_rate
        bad |= (noisy < cfg.min_range_m) | (noisy > cfg.max_range_m)
        noisy[bad] = 0.0
        return noisy.astype(np.float32)


class PoseErrorModel:
    """Encoder noise on joint readings and a fixed hand-eye calibration error (see ``PoseErrorConfig``).

    ``T_cam_camb`` is the error: the believed camera frame expressed in the true one, so the believed mount is
    ``T_flange_cam_believed = T_flange_cam_true @ T_cam_camb``.
    """

    def __init__(self, cfg: PoseErrorConfig, seed: int):
        self.cfg = cfg
        self._joint_rng = rng_for(seed, STREAM_JOINTS)
        he = rng_for(seed, STREAM_HAND_EYE)
        t_dir, r_axis = _unit(he.standard_normal(3)), _unit(he.standard_normal(3))
        if cfg.enabled:
            t = t_dir * cfg.hand_eye_translation_mm * 1e-3
            rv = r_axis * math.radians(cfg.hand_eye_rotation_deg)
        else:
            t, rv = np.zeros(3), np.zeros(3)
        self.T_cam_camb = Transform.from_rt(Rotation.from_rotvec(rv).as_matrix(), t, "cam", "cam")

    def read_joints(self, q_true) -> np.ndarray:
        """An encoder reading (6,) rad of the true joint angles."""
        q = np.asarray(q_true, dtype=np.float64)
        if not self.cfg.enabled or self.cfg.joint_noise_std_rad == 0:
            return q.copy()
        return q + self._joint_rng.standard_normal(q.shape) * self.cfg.joint_noise_std_rad

    def believed_hand_eye(self, T_flange_cam: Transform) -> Transform:
        """The calibrated (erroneous) flange -> camera transform the robot uses, from the true mount."""
        return Transform(T_flange_cam.matrix @ self.T_cam_camb.matrix, T_flange_cam.parent, T_flange_cam.child)

    @property
    def hand_eye_error(self) -> tuple[float, float]:
        """(translation m, rotation rad) of the hand-eye error."""
        return float(np.linalg.norm(self.T_cam_camb.translation)), float(
            np.linalg.norm(Rotation.from_matrix(self.T_cam_camb.rotation).as_rotvec()))


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v)
    return v / n if n > 0 else np.array([1.0, 0.0, 0.0])
