"""End to end on synthetic labelled scenes: TSDF fusion + keyframe voting reach known IoU bounds."""

import functools

import numpy as np
import pytest

from roboseg.camera.intrinsics import D435I_COLOR_640x480
from roboseg.mapping.config import MapperConfig
from roboseg.mapping.export import export_map
from roboseg.mapping.io import load_map
from roboseg.mapping.pipeline import map_frames
from roboseg.mapping.synthetic import mug_scene, orbit_poses, pose_error, pot_scene, render_scan
from roboseg.metrics import GroundTruthSurface, evaluate_map
from roboseg.perception.sim_segmenter import SimSegmenter, SimSegmenterConfig

# 160x120: small and fast; the segmenter's pixel-level noise is scaled down with the image.
INTR = D435I_COLOR_640x480.scaled(0.25)
N_FRAMES = 36
SEG_NOISE = SimSegmenterConfig(boundary_jitter_px=1, shift_px=0.5)


def _cfg(**kw) -> MapperConfig:
    base = {"voting": {"pixel_stride": 1}, "keyframes": {"interval_frames": 3}, "tsdf": {"integration_scale": 1.0}}
    for k, v in kw.items():
        base.setdefault(k, {}).update(v) if isinstance(v, dict) else base.__setitem__(k, v)
    return MapperConfig.model_validate(base)


@functools.lru_cache(maxsize=None)
def _scan(name: str, hand_eye_error: bool = False):
    scene = {"pot": pot_scene, "mug": mug_scene}[name]()
    rng = np.random.default_rng(0)
    err = pose_error(0.0015, np.radians(0.3), rng) if hand_eye_error else None
    frames = render_scan(scene, orbit_poses(N_FRAMES, radius_m=0.35), INTR, rng=rng, depth_noise_at_1m_m=0.002,
                         hand_eye_error=err)
    pts, idx = scene.sample_surface(20000, np.random.default_rng(1))
    return scene, frames, GroundTruthSurface(pts, idx, scene.part_names)


def _map(name, cfg=None, seed=0, noise=SEG_NOISE, hand_eye_error=False):
    scene, frames, gt = _scan(name, hand_eye_error)
    seg = SimSegmenter(noise, part_names=scene.part_names, seed=seed)
    res = map_frames(frames, cfg or _cfg(), seg, list(dict.fromkeys(scene.part_names)))
    return res, evaluate_map(res.map, gt), gt


def test_double_handle_pot_two_handle_instances_and_iou(tmp_path):
    res, m, _ = _map("pot")
    assert res.status.frames_fused == N_FRAMES and res.status.frames_skipped == 0
    assert m["instances_per_part"] == {"pot body": 1, "pot handle": 2}
    assert m["miou"] >= 0.85, m["iou_per_part"]
    assert m["iou_per_part"]["pot handle"] >= 0.75
    assert m["f1_5mm"] >= 0.9 and m["accuracy_mm"] < 2.5
    # The two handles are on opposite sides of the body (x = centre +- 95 mm).
    xs = sorted(res.map.points[res.map.instance_ids == i, 0].mean() for i in res.map.instances_of("pot handle"))
    assert xs[0] < 0.40 < 0.50 < xs[1]
    paths = export_map(res.map, tmp_path)
    assert paths["picture"].stat().st_size > 10_000
    back = load_map(tmp_path)
    assert len(back) == len(res.map) and back.instances == res.map.instances


def test_mug_one_handle_instance_from_many_views():
    res, m, _ = _map("mug")
    assert m["instances_per_part"] == {"mug body": 1, "mug handle": 1}
    assert m["miou"] >= 0.85, m["iou_per_part"]


def test_top3_beats_last_label_wins_under_noise():
    noisy = SimSegmenterConfig(boundary_jitter_px=1, shift_px=0.5, confusion_rate=0.15, miss_rate=0.1)
    _, m3, _ = _map("mug", _cfg(voting={"pixel_stride": 1, "top_k": 3}), noise=noisy)
    _, m1, _ = _map("mug", _cfg(voting={"pixel_stride": 1, "top_k": 1}), noise=noisy)
    assert m3["miou"] > m1["miou"] + 0.02, (m3["miou"], m1["miou"])


@pytest.mark.parametrize("source", ["odometry", "fused"])
def test_odometry_pose_sources_map_as_well_as_kinematic(source):
    _, mk, _ = _map("pot", _cfg(pose_source="kinematic"), hand_eye_error=True)
    # 36 views around a full circle: 10 deg between frames, so every frame is a reference; the synthetic
    # checker texture has no moving shadows, so the intensity term helps here.
    odo = {"scale": 1.0, "iterations": [6, 3], "reference_interval": 1, "method": "hybrid"}
    res, mo, _ = _map("pot", _cfg(pose_source=source, odometry=odo), hand_eye_error=True)
    assert res.status.odometry_accepted > N_FRAMES // 2
    assert mo["accuracy_mm"] < mk["accuracy_mm"] + 0.5
    assert mo["miou"] > mk["miou"] - 0.05
