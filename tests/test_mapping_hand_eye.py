"""Online hand-eye refinement: recovers a constant calibration error from the views, refuses an implausible one,
never settles without rotation, and the mapper holds frames back until it settles without losing any."""

import functools
import logging
import time

import numpy as np
import pytest

from roboseg.camera.intrinsics import D435I_COLOR_640x480
from roboseg.geometry.transforms import look_at
from roboseg.mapping.config import HandEyeRefinementConfig, MapperConfig
from roboseg.mapping.hand_eye import HandEyeRefiner
from roboseg.mapping.service import MapperService
from roboseg.mapping.synthetic import orbit_poses, pose_error, pot_scene, render_scan
from roboseg.perception.sim_segmenter import SimSegmenter

INTR = D435I_COLOR_640x480.scaled(0.25)  # 160x120: small renders
TSDF = MapperConfig().tsdf
# The synthetic views carry no per-view pose noise (no encoders), so the per-anchor prior is tight. (At 160x120 the
# default stride of 4 px at 640 px width becomes 1 px.)
HE_OVERRIDES = {"anchor_pose_sd_m": 5e-5, "anchor_pose_sd_deg": 0.01}
HE = HandEyeRefinementConfig(**HE_OVERRIDES)
ERROR_M, ERROR_DEG = 0.002, 0.4
SCAN_DISTANCE_M = 0.35


@functools.lru_cache(maxsize=None)
def _scan(n: int = 18, error_m: float = ERROR_M, error_deg: float = ERROR_DEG):
    rng = np.random.default_rng(4)
    err = pose_error(error_m, np.radians(error_deg), rng)
    poses = orbit_poses(n, radius_m=SCAN_DISTANCE_M, turns=0.5)  # 10 deg of azimuth per view
    return render_scan(pot_scene(), poses, INTR, rng=rng, depth_noise_at_1m_m=0.002, hand_eye_error=err)


def _point_error_mm(T_base_cam, frame) -> float:
    p = np.array([0.0, 0.0, SCAN_DISTANCE_M])
    return 1e3 * float(np.linalg.norm(T_base_cam.apply(p) - frame.T_base_cam_true.apply(p)))


def _refiner(cfg=HE):
    return HandEyeRefiner(cfg, TSDF.crop_box_m, (TSDF.depth_min_m, TSDF.depth_max_m))


def test_recovers_a_constant_hand_eye_error():
    frames = _scan()
    he = _refiner()
    for f in frames:
        he.observe(f)
    assert he.settled and he.correction is not None, he.estimate
    D = he.correction
    kin = np.mean([_point_error_mm(f.T_base_cam, f) for f in frames])
    fixed = np.mean([_point_error_mm(f.T_base_cam @ D, f) for f in frames])
    assert kin > 1.5  # the 2 mm / 0.4 deg error, seen 0.35 m in front of the camera
    assert fixed < 0.25 * kin, (fixed, kin)
    # The frames differ only by the constant error: the remaining error is within the estimate's own sd.
    e = he.estimate
    assert e.sd_m < HE.settle_sd_m and e.anchors >= HE.min_anchors
    assert 0.5 * ERROR_M < e.translation_m < 1.5 * ERROR_M


def test_without_rotation_it_never_settles():
    # A camera sliding sideways without turning: D's translation is unobservable, so nothing is applied.
    base = _scan()[0]
    poses = [look_at(np.array([0.45 + dx, 0.10 - 0.20, 0.30]), np.array([0.45 + dx, 0.10, 0.05]))
             for dx in np.linspace(-0.03, 0.03, 8)]
    frames = render_scan(pot_scene(), poses, INTR, rng=np.random.default_rng(1),
                         hand_eye_error=base.T_base_cam_true.inverse() @ base.T_base_cam)
    he = _refiner()
    for f in frames:
        he.observe(f)
    assert len(he.anchors) == 1 and not he.settled and he.correction is None


def test_refuses_an_implausibly_large_correction(caplog):
    frames = _scan()
    he = _refiner(HE.model_copy(update={"max_correction_m": 0.0005}))
    with caplog.at_level(logging.WARNING, logger="roboseg.mapping.hand_eye"):
        for f in frames:
            he.observe(f)
    assert he.refused and he.correction is None
    assert "recalibrate" in caplog.text or "redo it" in caplog.text


def _service(source: str, lossless: bool = True, **he):
    cfg = MapperConfig.model_validate({"pose_source": source, "hand_eye": {**HE_OVERRIDES, **he},
                                       "keyframes": {"interval_frames": 3}})
    seg = SimSegmenter(part_names=["pot body", "pot handle", "pot handle"], seed=0)
    return MapperService(cfg, segmenter=seg, prompts=["pot body", "pot handle"], lossless=lossless).start()


@pytest.mark.parametrize("source,lossless", [("fused", True), ("odometry", True), ("fused", False)])
def test_mapper_holds_frames_until_settled_and_fuses_every_frame(source, lossless):
    # lossless=False: live use, the solves run on their own thread while frames keep coming.
    frames = _scan()
    svc = _service(source, lossless)
    try:
        for f in frames:
            svc.submit(f, block=lossless)
        assert svc.flush(60)
        st = svc.status()
    finally:
        svc.stop()
    assert st.frames_fused == len(frames) and st.frames_held == 0 and st.frames_dropped == 0
    assert st.hand_eye_refinement == "settled" and st.hand_eye_correction_mm > 1.0
    poses = {i: T for i, _, T in svc.pose_log}
    assert sorted(poses) == [f.index for f in frames]  # fused in order, none lost
    kin = np.mean([_point_error_mm(f.T_base_cam, f) for f in frames])
    fused = np.mean([_point_error_mm(poses[f.index], f) for f in frames])
    assert fused < 0.5 * kin, (fused, kin)


def test_kinematic_source_is_never_refined():
    svc = _service("kinematic")
    try:
        for f in _scan()[:4]:
            svc.submit(f, block=True)
        assert svc.flush(60)
        st = svc.status()
    finally:
        svc.stop()
    assert svc.hand_eye is None and st.hand_eye_refinement == "off" and st.frames_fused == 4
    assert all(T == f.T_base_cam for (_, _, T), f in zip(svc.pose_log, _scan()[:4]))


def test_flush_releases_held_frames_and_stop_counts_them_dropped():
    frames = _scan()[:2]  # two views: fewer than min_anchors, so the refinement cannot settle
    svc = _service("fused")
    try:
        for f in frames:
            svc.submit(f, block=True)
        assert svc.flush(30)
        st = svc.status()
        assert st.frames_fused == 2 and st.frames_held == 0 and st.hand_eye_refinement == "not settled"
    finally:
        svc.stop()
    svc = _service("fused")
    for f in frames:
        svc.submit(f, block=True)
    # Wait until the geometry stream took both frames (held, not fused), then stop without a flush.
    for _ in range(200):
        if svc.status().frames_held == 2:
            break
        time.sleep(0.01)
    st = svc.stop()
    assert st.frames_fused == 0 and st.frames_dropped == 2
