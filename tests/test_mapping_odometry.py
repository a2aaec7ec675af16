"""Pose sources of the geometry stream: kinematic pass-through, seeded odometry, the fused gate."""

import functools

import numpy as np

from roboseg.camera.intrinsics import D435I_COLOR_640x480
from roboseg.mapping.config import MapperConfig, OdometryConfig
from roboseg.mapping.odometry import PoseTracker
from roboseg.mapping.synthetic import orbit_poses, pose_error, pot_scene, render_scan

INTR = D435I_COLOR_640x480.scaled(0.25)
CROP = MapperConfig().tsdf.crop_box_m
# The synthetic checker texture has no moving shadows: the hybrid loss works here.
ODO = OdometryConfig(scale=1.0, iterations=(6, 3), method="hybrid", reference_interval=1, solve_every=1)


@functools.lru_cache(maxsize=None)
def _frames():
    rng = np.random.default_rng(2)
    err = pose_error(0.0015, np.radians(0.3), rng)
    poses = orbit_poses(40, radius_m=0.35, turns=0.25)  # 2.25 deg per frame
    return render_scan(pot_scene(), poses, INTR, rng=rng, depth_noise_at_1m_m=0.002, hand_eye_error=err)


def _point_error_mm(T, f):
    p = np.array([0.0, 0.0, 0.35])
    return 1e3 * np.linalg.norm(T.apply(p) - f.T_base_cam_true.apply(p))


def test_kinematic_is_the_frame_pose():
    tr = PoseTracker("kinematic", ODO, CROP, 0.15, 1.0)
    for f in _frames()[:3]:
        est = tr.update(f)
        assert est.status == "kinematic" and est.T_base_cam == f.T_base_cam


def test_fused_tracks_as_well_as_kinematic():
    frames = _frames()
    kin = np.mean([_point_error_mm(f.T_base_cam, f) for f in frames])
    tr = PoseTracker("fused", ODO, CROP, 0.15, 1.0)
    errs = [_point_error_mm(tr.update(f).T_base_cam, f) for f in frames]
    assert tr.accepted > 0.8 * (len(frames) - 1) and tr.failed == 0
    assert np.mean(errs) < kin + 0.5, (np.mean(errs), kin)


def test_gate_rejects_and_counts_corrections_beyond_the_bounds():
    frames = _frames()[:10]
    # The hand-eye error makes every solved pose differ from the kinematic one by ~1-2 mm: with bounds of
    # 0.1 mm / 0.01 deg each is rejected, counted, and replaced by the kinematic prior.
    tight = ODO.model_copy(update={"max_correction_m": 1e-4, "max_correction_deg": 0.01})
    for source in ("fused", "odometry"):
        tr = PoseTracker(source, tight, CROP, 0.15, 1.0)
        out = [tr.update(f) for f in frames]
        assert [e.status for e in out[1:]] == ["rejected"] * 9 and tr.rejected == 9
        assert all(e.T_base_cam == f.T_base_cam for e, f in zip(out, frames))
        assert all(e.correction_m > 1e-4 or e.correction_rad > np.radians(0.01) for e in out[1:])
    loose = PoseTracker("fused", ODO, CROP, 0.15, 1.0)
    [loose.update(f) for f in frames]
    assert loose.rejected == 0 and loose.accepted == 9


def test_solve_every_propagates_between_solves():
    cfg = ODO.model_copy(update={"solve_every": 3, "reference_interval": 6})
    tr = PoseTracker("fused", cfg, CROP, 0.15, 1.0)
    statuses = [tr.update(f).status for f in _frames()[:13]]
    assert statuses[0] == "kinematic"
    assert statuses[1:7] == ["propagated", "propagated", "odometry", "propagated", "propagated", "odometry"]
    assert tr.propagated == statuses.count("propagated")
