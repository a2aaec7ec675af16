"""Grasp type and frame conventions, part assignment on constructed clouds, selection and its failure reasons."""

from __future__ import annotations

import numpy as np
import pytest

from roboseg.errors import UnreachableError
from roboseg.geometry.transforms import Transform
from roboseg.grasping import (Grasp, GraspConfig, GraspFailure, GraspProposer, PartIndex, coverage, grasp_from_tcp,
                              plan_grasp, select_grasp)
from roboseg.grasping.assignment import AssignmentConfig
from roboseg.grasping.grasp import TCP_BEHIND_FINGERTIPS_M, frame_from_axes, grasp_to_tcp


def make_grasp(origin=(0.0, 0.0, 0.0), approach=(1.0, 0.0, 0.0), closing=(0.0, 1.0, 0.0), width=0.04, depth=0.02,
               height=0.02, score=1.0) -> Grasp:
    return Grasp(Transform(frame_from_axes(approach, closing, origin), "base", "grasp"), width, depth, height, score,
                 "test")


def box_points(lo, hi, n, rng) -> np.ndarray:
    return rng.uniform(lo, hi, size=(n, 3))


# --- conventions --------------------------------------------------------------------------------------------
def test_tcp_round_trip_and_axes():
    rng = np.random.default_rng(3)
    for _ in range(5):
        T = Transform.from_rotvec(rng.normal(size=3), rng.normal(size=3) * 0.3, "base", "grasp")
        g = Grasp(T, 0.05, 0.02, 0.022, 0.7, "test")
        tcp = g.tcp_pose()
        assert tcp.parent == "base" and tcp.child == "tcp"
        back = grasp_from_tcp(tcp, width_m=0.05, depth_m=0.02, height_m=0.022)
        assert np.allclose(back.T_base_grasp.matrix, T.matrix, atol=1e-12)
        R, Rt = T.rotation, tcp.rotation
        assert np.allclose(Rt[:, 2], R[:, 0])  # tcp z = approach
        assert np.allclose(Rt[:, 0], R[:, 1])  # tcp x = closing direction (the twin's finger axis)
        # the TCP (pad centre) sits behind the fingertips along the approach
        assert np.allclose(tcp.translation, T.translation - TCP_BEHIND_FINGERTIPS_M * R[:, 0])
    assert np.isclose(np.linalg.det(grasp_to_tcp().rotation), 1.0)


def test_grasp_validation_flip_and_serialisation():
    with pytest.raises(ValueError, match="T_base_grasp"):
        Grasp(Transform.identity("base", "tcp"), 0.04, 0.02, 0.02, 1.0, "x")
    with pytest.raises(ValueError, match="width_m"):
        make_grasp(width=-0.01)
    g = make_grasp(origin=(0.1, 0.2, 0.3), approach=(0, 0, -1), closing=(1, 0, 0))
    f = g.flipped()
    assert np.allclose(f.approach, g.approach) and np.allclose(f.closing_axis, -g.closing_axis)
    assert np.allclose(g.contact_centre, [0.1, 0.2, 0.31])
    d = g.to_dict()
    assert Grasp.from_dict(d).T_base_grasp == g.T_base_grasp and d["width_m"] == 0.04


# --- assignment -----------------------------------------------------------------------------------------------
def region_cloud(rng, grasp: Grasp, labels_and_counts):
    """Points uniformly inside the grasp's closing region, labelled in the given proportions, in base frame."""
    lo, hi = grasp.closing_region()
    chunks, ids = [], []
    for label, n in labels_and_counts:
        chunks.append(grasp.T_base_grasp.apply(box_points(lo * 0.98, hi * 0.98, n, rng)))
        ids.append(np.full(n, label))
    return np.concatenate(chunks), np.concatenate(ids)


def test_assignment_dominant_straddling_unlabelled():
    rng = np.random.default_rng(0)
    names = {1: "mug handle", 2: "mug body"}
    g = make_grasp(origin=(0.4, 0.1, 0.05), approach=(0, 0, -1), closing=(0, 1, 0))
    cases = [([(1, 100)], 1), ([(1, 80), (2, 20)], 1),            # clean / mostly one part
             ([(1, 50), (2, 50)], None),                          # straddling two parts evenly: unknown
             ([(-1, 100)], None),                                 # over unlabelled points: unknown
             ([(-1, 70), (1, 30)], None),                         # few labelled points among many unlabelled
             ([(2, 2)], None)]                                    # too few labelled points
    for parts, expect in cases:
        pts, ids = region_cloud(rng, g, parts)
        out = PartIndex(pts, ids, names, AssignmentConfig(min_share=0.6, min_labelled_points=3)).assign([g])[0]
        assert out.instance_id == expect, parts
        assert out.part == (names[expect] if expect is not None else None)
    pts, ids = region_cloud(rng, g, [(1, 80), (2, 20)])
    share = PartIndex(pts, ids, names).assign([g])[0].part_share
    assert share == pytest.approx(0.8)


def test_assignment_ignores_points_outside_the_box():
    rng = np.random.default_rng(1)
    g = make_grasp()  # region x in [-0.02, 0], |y| <= 0.02, |z| <= 0.01
    inside, ids_in = region_cloud(rng, g, [(1, 40)])
    # a dense cluster of another part just outside each face of the box
    outside = [box_points([0.001, -0.02, -0.01], [0.01, 0.02, 0.01], 200, rng),     # past the fingertips
               box_points([-0.03, -0.02, -0.01], [-0.021, 0.02, 0.01], 200, rng),   # behind the region
               box_points([-0.02, 0.021, -0.01], [0.0, 0.03, 0.01], 200, rng),      # beyond a finger
               box_points([-0.02, -0.02, 0.011], [0.0, 0.02, 0.02], 200, rng)]      # above the pads
    pts = np.concatenate([inside] + outside)
    ids = np.concatenate([ids_in, np.full(800, 2)])
    res = PartIndex(pts, ids, {1: "a", 2: "b"}).assign([g])[0]
    assert res.instance_id == 1 and res.part_share == pytest.approx(1.0)


@pytest.mark.parametrize("cell_m", [0.003, 0.006, 0.02])
def test_assignment_vectorised_matches_brute_force(cell_m):
    """The grid-accelerated vote equals a per-candidate brute-force box test, whatever the grid cell size (it
    changes speed only); instance ids need not be contiguous; boxes may stick out of the cloud."""
    rng = np.random.default_rng(2)
    pts = rng.uniform(-0.05, 0.05, (3000, 3)) + [0.4, 0.1, 0.05]
    rel_x = pts[:, 0] - 0.4
    ids = np.where(rel_x > 0.01, 7, np.where(rel_x < -0.01, 42, -1))
    grasps = []
    for _ in range(200):
        T = Transform.from_rotvec(rng.normal(size=3), rng.uniform(-0.06, 0.06, 3) + [0.4, 0.1, 0.05], "base",
                                  "grasp")
        grasps.append(Grasp(T, rng.uniform(0.01, 0.08), rng.uniform(0.005, 0.04), 0.022, 1.0, "t"))
    cfg = AssignmentConfig(min_share=0.6, min_labelled_points=3, grid_cell_m=cell_m)
    index = PartIndex(pts, ids, {7: "a", 42: "b"}, cfg)
    got = index.assign(grasps)
    arrays = index.assign_arrays(np.stack([g.T_base_grasp.matrix for g in grasps]), [g.width_m for g in grasps],
                                 [g.depth_m for g in grasps], 0.022)
    n_known = 0
    for k, (g, r) in enumerate(zip(grasps, got)):
        local = g.T_base_grasp.inverse().apply(pts)
        lo, hi = g.closing_region()
        inside = np.all((local >= lo) & (local <= hi), axis=1)
        votes = {i: int(np.sum(ids[inside] == i)) for i in (7, 42)}
        best = max(votes, key=lambda i: (votes[i], -i))
        ok = inside.sum() > 0 and votes[best] >= 3 and votes[best] / inside.sum() >= 0.6
        assert r.instance_id == (best if ok else None)
        assert r.part == ({7: "a", 42: "b"}[best] if ok else None)
        assert arrays.n_points[k] == inside.sum() and arrays.n_labelled[k] == np.sum(ids[inside] >= 0)
        n_known += ok
    assert n_known > 20  # the check above is not vacuous
    assert coverage(got) == pytest.approx(n_known / len(grasps))


def test_assignment_bad_input():
    with pytest.raises(ValueError, match="instance_ids"):
        PartIndex(np.zeros((5, 3)), np.zeros(4, int), {})
    with pytest.raises(ValueError, match="integers"):
        PartIndex(np.zeros((5, 3)), np.zeros(5), {})
    assert PartIndex(np.zeros((0, 3)), np.zeros(0, int), {}).assign([make_grasp()])[0].part is None


# --- selection -------------------------------------------------------------------------------------------------
def _candidates():
    gs = [make_grasp(score=s) for s in (0.9, 0.8, 0.7, 0.6, 0.5)]
    parts = ["mug body", "mug handle", None, "mug handle", "mug handle"]
    from dataclasses import replace
    return [replace(g, part=p, instance_id=None if p is None else i) for i, (g, p) in enumerate(zip(gs, parts))]


def test_selection_order_and_feasibility():
    cands = _candidates()
    seen = []

    def feasible(g):
        seen.append(g.score)
        if g.score > 0.7:
            return False, "collides with the table"
        if g.score > 0.55:
            raise UnreachableError("grasp", position_error_m=0.1, rotation_error_rad=0.2, seeds=3)
        return True

    res = select_grasp(cands, ["mug handle"], known_parts={"mug body", "mug handle"}, feasible=feasible)
    assert res.ok and res.index == 4 and res.grasp.part == "mug handle"
    assert seen == [0.8, 0.6, 0.5]  # target candidates only, best score first
    assert [i for i, _ in res.tried] == [1, 3] and "table" in res.tried[0][1] and "unreachable" in res.tried[1][1]
    assert res.target_candidates == 3
    none = select_grasp(cands, ["mug handle"], feasible=lambda g: False)
    assert none.reason is GraspFailure.NONE_FEASIBLE and len(none.tried) == 3


def test_selection_failure_reasons():
    cands = _candidates()
    assert select_grasp(cands, ["pot lid"], known_parts={"mug body"}).reason is GraspFailure.UNKNOWN_TARGET_PART
    assert select_grasp(cands, []).reason is GraspFailure.UNKNOWN_TARGET_PART
    assert select_grasp([], ["mug handle"]).reason is GraspFailure.NO_CANDIDATES
    r = select_grasp(cands[:1], ["mug handle"])
    assert r.reason is GraspFailure.NO_TARGET_CANDIDATES and "mug body" in r.message


class FixedProposer(GraspProposer):
    """Returns given grasps (stands in for a detector whose output is known)."""

    name = "fixed"

    def __init__(self, grasps):
        super().__init__(GraspConfig())
        self.grasps = grasps

    def propose(self, points, colours=None, *, normals=None, rng=None):
        return list(self.grasps)


def test_plan_grasp_bad_inputs_are_results_not_crashes():
    rng = np.random.default_rng(4)
    g_body = make_grasp(origin=(0.0, 0.0, 0.0))
    pts, ids = region_cloud(rng, g_body, [(0, 200)])
    handle = rng.uniform([0.2, 0.2, 0.0], [0.21, 0.21, 0.01], (50, 3))  # labelled handle, no candidate on it
    pts, ids = np.concatenate([pts, handle]), np.concatenate([ids, np.full(50, 1)])
    names = {0: "mug body", 1: "mug handle"}
    prop = FixedProposer([g_body])
    cases = [
        (np.zeros((0, 3)), np.zeros(0, int), ["mug handle"], GraspFailure.EMPTY_CLOUD),
        (pts, np.full(len(pts), -1), ["mug handle"], GraspFailure.NO_LABELS),
        (pts, ids, ["teapot spout"], GraspFailure.UNKNOWN_TARGET_PART),
        (pts, ids, ["mug handle"], GraspFailure.NO_TARGET_CANDIDATES),
    ]
    for p, i, targets, reason in cases:
        plan = plan_grasp(p, i, names, targets, proposer=prop)
        assert not plan.ok and plan.selection.reason is reason and plan.stats["failure"] == reason.value
        assert plan.selection.message
    ok = plan_grasp(pts, ids, names, ["mug body"], proposer=prop)
    assert ok.ok and ok.stats["selected_part"] == "mug body" and ok.stats["top1_part"] == "mug body"
    assert ok.stats["n_candidates"] == 1 and ok.stats["coverage"] == 1.0
    empty = plan_grasp(pts, ids, names, ["mug body"], proposer=FixedProposer([]))
    assert empty.selection.reason is GraspFailure.NO_CANDIDATES


def test_plan_grasp_proposes_near_the_labelled_parts_only():
    """The map also holds scene the camera saw (robot links, clutter): proposals are made on the points near the
    labelled parts' bounding box, assignment still sees the whole cloud."""
    rng = np.random.default_rng(5)
    g_body = make_grasp(origin=(0.45, 0.1, 0.05))
    pts, ids = region_cloud(rng, g_body, [(0, 300)])
    blob = rng.uniform([0.2, 0.0, 0.18], [0.22, 0.05, 0.2], (200, 3))  # unlabelled, 0.2 m away
    seen = {}

    class Recording(FixedProposer):
        def propose(self, points, colours=None, *, normals=None, rng=None):
            seen["points"] = np.asarray(points)
            return super().propose(points)

    plan = plan_grasp(np.concatenate([pts, blob]), np.concatenate([ids, np.full(200, -1)]), {0: "mug body"},
                      ["mug body"], proposer=Recording([g_body]))
    assert plan.ok and len(seen["points"]) == 300 and plan.stats["n_points_proposed_on"] == 300
    assert plan.stats["n_points"] == 500
