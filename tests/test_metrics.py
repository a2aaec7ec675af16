"""Metrics on constructed clouds with known answers."""

import json

import numpy as np
import pytest

from roboseg.errors import MapLoadError
from roboseg.mapping.io import InstanceInfo, MapData
from roboseg.metrics import GroundTruthSurface, coverage_iou, evaluate_map, geometry_metrics, load_gt_surface, part_iou


def _grid(x0, x1, y0, y1, z, step=0.002):
    x, y = np.meshgrid(np.arange(x0, x1, step), np.arange(y0, y1, step))
    return np.column_stack([x.ravel(), y.ravel(), np.full(x.size, z)])


@pytest.fixture
def gt():
    a = _grid(0.0, 0.1, 0.0, 0.1, 0.05)   # part 0 "body": 50 x 50 points
    b = _grid(0.2, 0.3, 0.0, 0.05, 0.05)  # part 1 "handle": 50 x 25 points
    return GroundTruthSurface(np.vstack([a, b]), np.r_[np.zeros(len(a), int), np.ones(len(b), int)],
                              ["body", "handle"])


def test_perfect_prediction(gt):
    names = gt.part_of_point
    r = part_iou(gt.points, names, gt)
    assert r.iou == {"body": 1.0, "handle": 1.0} and r.miou == 1.0 and r.accuracy == 1.0
    g = geometry_metrics(gt.points, gt)
    assert g.accuracy_m == 0 and g.completeness_m == 0 and g.f1 == {5: 1.0, 10: 1.0}


def test_half_handle_labelled_body(gt):
    names = gt.part_of_point.copy()
    h = np.nonzero(gt.part_index == 1)[0]
    names[h[: len(h) // 2]] = "body"
    r = part_iou(gt.points, names, gt)
    n_a, n_b = 2500, 1250
    assert r.iou["handle"] == pytest.approx(0.5)
    assert r.iou["body"] == pytest.approx(n_a / (n_a + n_b / 2))
    assert r.miou == pytest.approx((0.5 + n_a / (n_a + n_b / 2)) / 2)


def test_far_points_ignored_and_unlabelled_are_misses(gt):
    far = gt.points[:100] + [0, 0, 0.02]  # 2 cm off the surface: ignored by the 5 mm rule
    pts = np.vstack([gt.points, far])
    names = np.r_[gt.part_of_point, np.full(100, "handle", object)]
    r = part_iou(pts, names, gt)
    assert r.ignored == 100 and r.miou == 1.0
    names2 = gt.part_of_point.copy()
    names2[gt.part_index == 1] = ""  # handle reconstructed but unlabelled
    r2 = part_iou(gt.points, names2, gt)
    assert r2.iou["handle"] == 0.0 and r2.iou["body"] == 1.0


def test_coverage_iou_counts_unreconstructed_parts(gt):
    body_only = gt.points[gt.part_index == 0]
    names = np.full(len(body_only), "body", object)
    assert part_iou(body_only, names, gt).iou == {"body": 1.0, "handle": 0.0}
    c = coverage_iou(body_only, names, gt)
    assert c.iou["body"] == 1.0 and c.iou["handle"] == 0.0 and c.miou == 0.5
    # Completeness and recall see the missing handle too.
    g = geometry_metrics(body_only, gt)
    assert g.recall[5] == pytest.approx(2500 / 3750) and g.precision[5] == 1.0


def test_offsets_set_accuracy_and_f1(gt):
    for dz, f5, f10 in ((0.003, 1.0, 1.0), (0.007, 0.0, 1.0), (0.012, 0.0, 0.0)):
        g = geometry_metrics(gt.points + [0, 0, dz], gt)
        assert g.accuracy_m == pytest.approx(dz) and g.completeness_m == pytest.approx(dz)
        assert g.chamfer_m == pytest.approx(2 * dz)
        assert g.f1[5] == f5 and g.f1[10] == f10
    empty = geometry_metrics(np.zeros((0, 3)), gt)
    assert empty.f1[5] == 0 and np.isinf(empty.accuracy_m)


def test_parts_compared_by_name_and_evaluate_map(tmp_path):
    body = _grid(0.4, 0.5, 0.0, 0.1, 0.05)
    h1 = _grid(0.30, 0.35, 0.0, 0.02, 0.06)
    h2 = _grid(0.55, 0.60, 0.0, 0.02, 0.06)
    gt = GroundTruthSurface(np.vstack([body, h1, h2]),
                            np.r_[np.zeros(len(body)), np.ones(len(h1)), np.full(len(h2), 2)].astype(int),
                            ["pot body", "pot handle", "pot handle"])
    table = _grid(0.2, 0.7, -0.1, 0.2, 0.0, step=0.01)
    pts = np.vstack([body, h1, h2, table])
    ids = np.r_[np.full(len(body), 1), np.full(len(h1), 2), np.full(len(h2), 3), np.full(len(table), -1)]
    inst = {1: InstanceInfo(1, "pot body", 10, 5), 2: InstanceInfo(2, "pot handle", 5, 3),
            3: InstanceInfo(3, "pot handle", 5, 3)}
    m = evaluate_map(MapData(pts, np.zeros((len(pts), 3)), ids, inst), gt)
    assert m["iou_per_part"] == {"pot body": 1.0, "pot handle": 1.0} and m["miou"] == 1.0
    assert m["coverage_miou"] == 1.0 and m["f1_5mm"] == 1.0 and m["accuracy_mm"] == 0.0
    assert m["instances_per_part"] == {"pot body": 1, "pot handle": 2}
    assert m["instance_cloud_points"] == len(body) + len(h1) + len(h2)  # table dropped


def test_gt_loader(tmp_path):
    from roboseg.sim.snapshot import write_gt_surface_ply

    pts = _grid(0.0, 0.1, 0.0, 0.1, 0.0)
    pts[:, 2] = np.linspace(0, 0.05, len(pts))
    idx = (np.arange(len(pts)) % 2).astype(int)
    write_gt_surface_ply(tmp_path / "gt_surface.ply", pts, idx)
    with pytest.raises(MapLoadError, match="part names unknown"):
        load_gt_surface(tmp_path / "gt_surface.ply")
    (tmp_path / "meta.json").write_text(json.dumps({"part_names": ["mug body", "mug handle"]}))
    gt = load_gt_surface(tmp_path / "gt_surface.ply")
    np.testing.assert_allclose(gt.points, pts, atol=1e-6)
    assert gt.part_names == ["mug body", "mug handle"] and (gt.part_index == idx).all()
    low = gt.without_support(0.002)
    assert (low.points[:, 2] > 0.002).all() and len(low.points) < len(pts)
    with pytest.raises(MapLoadError, match="not found"):
        load_gt_surface(tmp_path / "nope.ply")
