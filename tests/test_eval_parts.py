"""Pieces of the evaluation suite on small known inputs: plan validation, noise scaling, mask IoU, the re-derived
hand-eye poses, deterministic and re-voting replays on a synthetic scene, tables and aggregation."""

import math
import time

import numpy as np
import pytest

from roboseg.camera.intrinsics import D435I_COLOR_640x480
from roboseg.errors import ConfigError
from roboseg.mapping.config import MapperConfig
from roboseg.mapping.synthetic import mug_scene, orbit_poses, render_scan
from roboseg.perception.segmenter import PartMask
from roboseg.perception.sim_segmenter import SimSegmenter, SimSegmenterConfig
from roboseg_app.eval.aggregate import over_objects
from roboseg_app.eval.plan import DEFAULT_PLAN, QUICK_PLAN, load_eval_plan, overrides_list
from roboseg_app.eval.replay import RecordingSegmenter, mask_iou, replay_offline, revote
from roboseg_app.eval.segmentation import scaled_noise
from roboseg_app.eval.tables import DASH, Table, fmt, pm


# --- plan ---------------------------------------------------------------------------------------------------------
def test_shipped_plans_load():
    for p in (DEFAULT_PLAN, QUICK_PLAN):
        plan = load_eval_plan(p)
        assert plan.object_names and plan.segmentation.noise_levels and plan.geometry.pose_sources
        assert plan.trial_plan() is not None
    assert len(load_eval_plan(DEFAULT_PLAN).object_names) == 9  # "all" = the library


def _write(tmp_path, text):
    p = tmp_path / "plan.yaml"
    p.write_text(text)
    return p


def test_plan_errors_name_the_problem(tmp_path):
    with pytest.raises(ConfigError, match="teapot"):
        load_eval_plan(_write(tmp_path, "objects: [mug, teapot]\n"))
    with pytest.raises(ConfigError, match="noise_levels"):
        load_eval_plan(_write(tmp_path, "segmentation: {noise_levels: [-1]}\n"))
    with pytest.raises(ConfigError, match="top_k"):
        load_eval_plan(_write(tmp_path, "segmentation: {top_k: [0, 3]}\n"))
    with pytest.raises(ConfigError, match="frobnicate"):
        load_eval_plan(_write(tmp_path, "frobnicate: 1\n"))
    with pytest.raises(ConfigError, match="library objects only"):
        load_eval_plan(_write(tmp_path, "conditions: [{object_file: x.glb, task: t, target: p}]\n"))
    with pytest.raises(ConfigError, match="not found"):
        load_eval_plan(tmp_path / "missing.yaml")


def test_overrides_are_set_syntax():
    assert overrides_list({"scan.fps": 15.0, "sim.shadows": False, "a.b": [1, 2]}) == [
        "scan.fps=15.0", "sim.shadows=false", "a.b=[1, 2]"]


# --- noise scaling and mask IoU -----------------------------------------------------------------------------------
def test_noise_scaling():
    base = SimSegmenterConfig()
    zero = scaled_noise(base, 0.0)
    assert zero.miss_rate == zero.split_rate == zero.confusion_rate == zero.spurious_rate == 0.0
    assert zero.boundary_jitter_px == 0 and zero.shift_px == 0.0
    two = scaled_noise(base, 2.0)
    assert two.miss_rate == pytest.approx(2 * base.miss_rate)
    assert two.boundary_jitter_px == 2 * base.boundary_jitter_px
    assert scaled_noise(base, 1e3).miss_rate == 1.0  # rates are probabilities
    assert scaled_noise(base, 1.0) == base


def test_mask_iou_known_overlap():
    labels = np.full((20, 20), -1)
    labels[0:10, 0:10] = 0   # part "a": 100 px
    labels[10:20, 10:20] = 1  # part "b": 100 px
    pred_a = np.zeros((20, 20), bool)
    pred_a[0:10, 5:15] = True  # 50 px on a, 50 px off: IoU 50 / 150
    calls = [([PartMask(pred_a, "a", 0.9)], labels)]
    r = mask_iou(calls, ["a", "b"])
    assert r["iou_per_part"]["a"] == pytest.approx(50 / 150)
    assert r["iou_per_part"]["b"] == 0.0  # visible, never predicted
    assert r["miou"] == pytest.approx((50 / 150) / 2)


# --- re-derived hand-eye poses ------------------------------------------------------------------------------------
def test_rederived_poses_reproduce_the_recording_and_carry_the_new_error():
    from roboseg.camera.frame import RGBDFrame
    from roboseg.robot.config import RobotConfig
    from roboseg.robot.model import RobotModel
    from roboseg_app.eval.recordings import hand_eye_error_transform, rederive_kinematic

    cfg = RobotConfig()
    model = RobotModel(cfg)
    mount = cfg.hand_eye.transform(model.FLANGE, model.CAMERA)
    seed = 3
    E_rec = hand_eye_error_transform(seed, 1.5, 0.3)
    intr = D435I_COLOR_640x480.scaled(0.1)
    rng = np.random.default_rng(0)
    frames = []
    for i in range(5):
        q = np.asarray(cfg.home_q) + rng.normal(0, 0.2, 6)
        T_true = (model.fk(q, model.FLANGE) @ mount).renamed("base", "cam")
        frames.append(RGBDFrame(np.zeros((intr.height, intr.width, 3), np.uint8),
                                np.ones((intr.height, intr.width), np.float32), intr, i / 30, q,
                                (T_true @ E_rec.renamed("cam", "cam")).renamed("base", "cam"), index=i,
                                T_base_cam_true=T_true))
    out, info = rederive_kinematic(frames, cfg, seed, 5.0, 1.0, (1.5, 0.3))
    assert info["check_max_translation_m"] < 1e-9 and info["check_max_rotation_rad"] < 1e-6
    for f, g in zip(frames, out):
        dt, dr = g.T_base_cam.distance(f.T_base_cam_true)
        assert dt == pytest.approx(0.005, abs=1e-9) and math.degrees(dr) == pytest.approx(1.0, abs=1e-6)
        assert g.colour is f.colour and g.joint_positions is f.joint_positions  # same images, new pose only


# --- replays on a synthetic scene ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def synthetic():
    scene = mug_scene()
    intr = D435I_COLOR_640x480.scaled(0.25)
    frames = render_scan(scene, orbit_poses(24, radius_m=0.35), intr, rng=np.random.default_rng(0))
    cfg = MapperConfig()
    cfg.voting.pixel_stride = 1
    cfg.voting.min_mask_pixels = 8
    cfg.keyframes.interval_frames = 3
    cfg.keyframes.queue_size = 2
    return scene, frames, cfg


class _SlowSegmenter(SimSegmenter):
    """The simulated segmenter, made slower than the geometry stream (as SAM3 is)."""

    def segment_frame(self, frame, prompts):
        time.sleep(0.05)
        return super().segment_frame(frame, prompts)


def test_offline_replay_votes_every_keyframe_even_with_a_slow_segmenter(synthetic):
    scene, frames, cfg = synthetic
    rp = replay_offline(frames, cfg, _SlowSegmenter(part_names=scene.part_names, seed=0), scene.part_names)
    st = rp.status
    assert st.frames_fused == len(frames) and st.frames_dropped == 0
    assert st.keyframes_selected >= len(frames) // cfg.keyframes.interval_frames
    assert st.keyframes_dropped == 0 and st.keyframes_done == st.keyframes_selected
    assert len(rp.keyframe_poses) == st.keyframes_done


def test_revote_reproduces_the_reference_and_k1_differs_only_in_votes(synthetic):
    scene, frames, cfg = synthetic
    names = scene.part_names
    noisy = scaled_noise(SimSegmenterConfig(), 3.0)
    ref = replay_offline(frames, cfg, SimSegmenter(noisy, part_names=names, seed=1), names, keep_surface=True)
    same, _ = revote(ref, frames, cfg, SimSegmenter(noisy, part_names=names, seed=1), names)
    assert np.array_equal(same.points, ref.map.points)
    assert np.array_equal(same.part_of(), ref.map.part_of())  # the service's own keyframe code, same masks
    k1 = cfg.model_copy(deep=True)
    k1.voting.top_k = 1
    rec = RecordingSegmenter(SimSegmenter(noisy, part_names=names, seed=1), names)
    m1, t = revote(ref, frames, k1, rec, names)
    assert np.array_equal(m1.points, ref.map.points) and t["keyframes"] == len(ref.keyframe_poses)
    assert len(rec.calls) == len(ref.keyframe_poses) and all(lab is not None for _m, lab in rec.calls)
    assert not np.array_equal(m1.part_of(), ref.map.part_of())  # x3 noise: the last label is not the consensus


# --- tables and aggregation ---------------------------------------------------------------------------------------
def test_table_renders_the_same_cells_in_markdown_and_html():
    t = Table("T", ["a", "b"], key="t")
    t.add("x|y", 0.12345)
    t.add("**total**", float("nan"))
    md, html = t.to_markdown(), t.to_html()
    assert "| x\\|y | 0.123 |" in md and f"| **total** | {DASH} |" in md
    assert "<td>x|y</td><td>0.123</td>" in html and "<b>total</b>" in html
    with pytest.raises(ValueError, match="cells"):
        t.add("only one")
    assert fmt(None) == fmt(float("nan")) == DASH and fmt(True) == "yes"
    assert pm({"mean": 0.5, "std": 0.1, "n": 3}) == "0.500 ± 0.100" and pm({"n": 0}) == DASH


def test_objects_weigh_equally_whatever_their_seeds():
    rows = [{"object": "a", "m": 1.0}, {"object": "a", "m": 0.0}, {"object": "a", "m": 0.5},
            {"object": "b", "m": 1.0}, {"object": "c", "m": float("nan")}]
    s = over_objects(rows, "m")
    assert s["n"] == 2 and s["mean"] == pytest.approx(0.75) and s["std"] == pytest.approx(math.sqrt(0.125))
