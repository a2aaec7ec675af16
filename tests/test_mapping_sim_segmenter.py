"""The simulated segmenter: ground truth through a seeded noise model."""

import numpy as np
import pytest

from roboseg.perception.segmenter import make_segmenter
from roboseg.perception.sim_segmenter import SimSegmenter, SimSegmenterConfig, ground_truth

PARTS = ["pot body", "pot handle", "pot handle"]
EXACT = SimSegmenterConfig(boundary_jitter_px=0, miss_rate=0, split_rate=0, confusion_rate=0, spurious_rate=0,
                           shift_px=0)


def _labels():
    lab = np.full((120, 160), -1, np.int32)
    lab[40:90, 50:110] = 0
    lab[55:65, 30:50] = 1
    lab[55:65, 110:130] = 2
    return lab


def _iou(a, b):
    return np.count_nonzero(a & b) / np.count_nonzero(a | b)


def test_exact_config_returns_ground_truth_per_instance():
    seg = SimSegmenter(EXACT, part_names=PARTS)
    img = np.zeros((120, 160, 3), np.uint8)
    lab = _labels()
    with ground_truth(lab):
        masks = seg.segment(img, ["pot body", "pot handle"])
    assert sorted((m.label, m.instance) for m in masks) == [("pot body", 0), ("pot handle", 0), ("pot handle", 1)]
    for m in masks:
        assert any(_iou(m.mask, lab == i) == 1.0 for i in range(3))
    only_body = SimSegmenter(EXACT, part_names=PARTS)
    with ground_truth(lab):
        assert [m.label for m in only_body.segment(img, ["pot body"])] == ["pot body"]


def test_default_noise_is_imperfect_seeded_and_logged(caplog):
    lab = _labels()
    img = np.zeros((120, 160, 3), np.uint8)
    runs = []
    for _ in range(2):
        with caplog.at_level("INFO"):
            seg = SimSegmenter(part_names=PARTS, seed=3)
        with ground_truth(lab):
            runs.append([seg.segment(img, ["pot body", "pot handle"]) for _ in range(40)])
    assert "SIMULATED" in caplog.text
    a, b = runs
    assert all(len(x) == len(y) and all((m.mask == n.mask).all() for m, n in zip(x, y)) for x, y in zip(a, b))
    body = [max((_iou(m.mask, lab == 0) for m in ms if m.label == "pot body"), default=0.0) for ms in a]
    assert 0.85 < np.median(body) < 1.0  # jitter and shift: close to, not exactly, the truth
    counts = [len(ms) for ms in a]
    assert min(counts) < 3 or max(counts) > 3  # misses / splits / spurious blobs happen


def test_each_noise_kind_alone():
    lab = _labels()
    img = np.zeros((120, 160, 3), np.uint8)

    def run(**kw):
        seg = SimSegmenter(EXACT.model_copy(update=kw), part_names=PARTS, seed=0)
        with ground_truth(lab):
            return [seg.segment(img, ["pot body", "pot handle"]) for _ in range(50)]

    assert all(len(ms) == 0 for ms in run(miss_rate=1.0))
    assert all(len(ms) == 6 for ms in run(split_rate=1.0))
    conf = run(confusion_rate=1.0)
    assert all(sorted(m.label for m in ms) == ["pot body", "pot body", "pot handle"] for ms in conf)
    blobs = run(spurious_rate=2.0)
    assert np.mean([len(ms) - 3 for ms in blobs]) == pytest.approx(2.0, abs=0.6)
    shifted = run(shift_px=3.0)
    assert np.mean([_iou(ms[0].mask, lab == 0) for ms in shifted]) < 1.0


def test_needs_ground_truth_and_registered_backend():
    seg = make_segmenter(type("Cfg", (), {"backend": "sim"})(), part_names=PARTS, seed=0)
    assert isinstance(seg, SimSegmenter) and seg.simulated
    with pytest.raises(ValueError, match="ground-truth labels"):
        seg.segment(np.zeros((120, 160, 3), np.uint8), ["pot body"])
    with ground_truth(np.zeros((10, 10), np.int32)), pytest.raises(ValueError, match="labels are"):
        seg.segment(np.zeros((120, 160, 3), np.uint8), ["pot body"])
