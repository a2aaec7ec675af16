"""Antipodal proposer on library-object clouds (ground-truth surface + noise + partial view) and the AnyGrasp
adapter's conversion with an injected GraspGroup-like detector."""

from __future__ import annotations

import sys
import types

import numpy as np
import pytest

from roboseg.errors import GraspBackendError, LicenseError, MissingDependencyError, UnknownBackendError
from roboseg.geometry.transforms import Transform
from roboseg.grasping import GraspConfig, PartIndex, coverage, make_proposer
from roboseg.grasping.anygrasp import AnyGraspProposer, grasps_from_grasp_group, virtual_view
from roboseg.grasping.synthetic import labelled_object_cloud
from roboseg.objects import get_object
from roboseg.objects.geometry import points_inside_object


@pytest.fixture(scope="module")
def clouds():
    out = {}
    for i, name in enumerate(["mug", "watering_can", "hammer"]):
        out[name] = labelled_object_cloud(get_object(name), 15000, np.random.default_rng(10 + i))
    return out


@pytest.mark.parametrize("name", ["mug", "watering_can", "hammer"])
def test_antipodal_on_library_objects(clouds, name):
    c = clouds[name]
    cfg = GraspConfig()
    grasps = make_proposer("antipodal", cfg).propose(c.points, rng=np.random.default_rng(0))
    assert len(grasps) >= 20
    scores = [g.score for g in grasps]
    assert scores == sorted(scores, reverse=True) and 0.0 <= min(scores) and max(scores) <= 1.0
    assigned = PartIndex(c.points, c.instance_ids, c.part_of_instance, cfg.assignment).assign(grasps)
    assert coverage(assigned) >= 0.85
    on = {g.instance_id for g in assigned}
    graspable = {i for i, p in enumerate(c.spec.parts) if p.graspable}
    assert graspable <= on, f"no candidate on {[c.spec.parts[i].name for i in graspable - on]}"
    g = cfg.gripper
    T_obj_base = c.T_base_obj.inverse()
    for gr in grasps:
        assert gr.width_m <= g.max_opening_m + 1e-9
        # fingertips clear of the table; the fingers (outside the closing region) are not inside the object
        R, o = gr.T_base_grasp.rotation, gr.position
        tips = o + np.array([s * gr.width_m / 2 * R[:, 1] for s in (-1, 1)])
        assert tips[:, 2].min() >= cfg.table_z_m + cfg.antipodal.table_clearance_m - 1e-6
        fingers = o + np.array([s * (gr.width_m / 2 + g.finger_thickness_m / 2) * R[:, 1] - t * R[:, 0]
                                for s in (-1, 1) for t in (0.0, gr.depth_m / 2, gr.depth_m)])
        assert not points_inside_object(c.spec, T_obj_base.apply(fingers), tol=0.0).any()


def test_antipodal_deterministic_and_seeded(clouds):
    c = clouds["mug"]
    p = make_proposer("antipodal", GraspConfig())
    a = p.propose(c.points, rng=np.random.default_rng(5))
    b = p.propose(c.points, rng=np.random.default_rng(5))
    assert len(a) == len(b) and all(np.array_equal(x.T_base_grasp.matrix, y.T_base_grasp.matrix) and
                                    x.score == y.score for x, y in zip(a, b))
    other = p.propose(c.points, rng=np.random.default_rng(6))
    assert any(not np.allclose(x.T_base_grasp.matrix, y.T_base_grasp.matrix) for x, y in zip(a, other))


def test_antipodal_bad_and_degenerate_input():
    p = make_proposer("antipodal", GraspConfig())
    assert p.propose(np.zeros((0, 3))) == []
    assert p.propose(np.array([[0.4, 0.0, 0.0005]] * 50)) == []  # only table points
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        p.propose(np.zeros((10, 2)))
    with pytest.raises(UnknownBackendError, match="antipodal"):
        make_proposer("graspnet")


# --- AnyGrasp adapter -------------------------------------------------------------------------------------------
class FakeGraspGroup:
    """The graspnetAPI GraspGroup attributes the adapter reads."""

    def __init__(self, translations, rotations, widths, depths, heights, scores):
        self.translations, self.rotation_matrices = np.asarray(translations), np.asarray(rotations)
        self.widths, self.depths, self.heights, self.scores = (np.asarray(v) for v in (widths, depths, heights,
                                                                                          scores))

    def __len__(self):
        return len(self.scores)

    def nms(self):
        return self


def test_grasp_group_conversion():
    T_base_cam = Transform.from_xyz_rpy((0.4, 0.1, 0.5), (np.pi, 0.0, 0.3), "base", "cam")
    R = Transform.from_rotvec((0.2, -0.1, 0.4)).rotation
    gg = FakeGraspGroup([[0.01, 0.02, 0.45], [0.0, 0.0, 0.5]], [R, np.eye(3)], [0.05, 0.03], [0.02, 0.01],
                        [0.02, 0.02], [0.3, 0.9])
    out = grasps_from_grasp_group(gg, T_base_cam)
    assert [g.score for g in out] == [0.9, 0.3]
    g = out[1]  # the first GraspGroup entry
    expect_origin = T_base_cam.apply(np.array([0.01, 0.02, 0.45]) + 0.02 * R[:, 0])  # fingertips = t + depth * x
    assert np.allclose(g.position, expect_origin)
    assert np.allclose(g.T_base_grasp.rotation, T_base_cam.rotation @ R)
    assert g.depth_m == pytest.approx(0.04) and g.width_m == 0.05 and g.height_m == 0.02 and g.source == "anygrasp"
    # the contact line (GraspNet's translation) is the middle of our closing region
    assert np.allclose(g.contact_centre, T_base_cam.apply([0.01, 0.02, 0.45]))


def test_anygrasp_adapter_with_injected_detector():
    rng = np.random.default_rng(0)
    pts = rng.uniform([0.4, 0.0, 0.0], [0.5, 0.1, 0.1], (500, 3))

    class Detector:
        def get_grasp(self, points, colors, lims=None, **kw):
            self.points, self.colors, self.lims, self.kw = points, colors, lims, kw
            R = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # approach along +y of the camera
            return FakeGraspGroup([points[0]], [R], [0.04], [0.015], [0.02], [0.8]), None

    det = Detector()
    out = AnyGraspProposer(GraspConfig(), detector=det).propose(pts, np.full((500, 3), 255, np.uint8))
    T_base_cam = virtual_view(pts)
    assert det.points.dtype == np.float32 and np.allclose(T_base_cam.apply(det.points), pts, atol=1e-5)
    assert det.colors.max() <= 1.0 and len(det.lims) == 6
    lo, hi = np.array(det.lims[0::2]), np.array(det.lims[1::2])
    assert np.all(det.points >= lo) and np.all(det.points <= hi)
    assert det.kw == {"apply_object_mask": True, "dense_grasp": False, "collision_detection": True}
    assert len(out) == 1 and np.allclose(out[0].contact_centre, pts[0], atol=1e-5)


def test_anygrasp_missing_sdk_checkpoint_licence(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "gsnet", None)  # import gsnet -> ImportError
    with pytest.raises(MissingDependencyError, match="gsnet"):
        make_proposer("anygrasp").propose(np.random.default_rng(0).uniform(size=(50, 3)))

    class FakeAnyGrasp:
        def __init__(self, cfgs):
            self.cfgs = cfgs

        def load_net(self):
            raise RuntimeError("License check failed: no valid license found for this machine")

    monkeypatch.setitem(sys.modules, "gsnet", types.SimpleNamespace(AnyGrasp=FakeAnyGrasp))
    cfg = GraspConfig()
    with pytest.raises(GraspBackendError, match="checkpoint"):
        make_proposer("anygrasp", cfg).propose(np.ones((5, 3)))
    ckpt = tmp_path / "checkpoint_detection.tar"
    ckpt.write_bytes(b"x")
    cfg.anygrasp.checkpoint_path = str(ckpt)
    with pytest.raises(LicenseError, match="licence"):
        make_proposer("anygrasp", cfg).propose(np.ones((5, 3)))
