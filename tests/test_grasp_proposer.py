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
        assert tips[:, 2].min() >= cfg.table_z_m + cfg.antipodal.fingertip_clearance_m - 1e-6
        fingers = o + np.array([s * (gr.width_m / 2 + g.finger_thickness_m / 2) * R[:, 1] - t * R[:, 0]
                                for s in (-1, 1) for t in (0.0, gr.depth_m / 2, gr.depth_m)])
        assert not points_inside_object(c.spec, T_obj_base.apply(fingers), tol=0.0).any()


@pytest.mark.parametrize("name, at_least", [("kitchen_knife", 15), ("screwdriver", 20)])
def test_antipodal_on_flat_lying_tools(name, at_least):
    """Flat-lying tools: the knife's handle flanks sit below the table clearance of a top-down grasp (lifted
    contact lines), the screwdriver's hexagonal handle has no antipodal normals across it (level axes clamped at
    its edges). Both get candidates on every part with fingertips above the table. The knife only allows top-down
    grasps with the shallowest insertion along its 115 mm handle (and the blade's first centimetres), so the NMS
    leaves fewer distinct ones than the 20 of larger objects."""
    c = labelled_object_cloud(get_object(name), 15000, np.random.default_rng(11))
    cfg = GraspConfig()
    p = make_proposer("antipodal", cfg)
    grasps = PartIndex(c.points, c.instance_ids, c.part_of_instance, cfg.assignment).assign(
        p.propose(c.points, rng=np.random.default_rng(0)))
    assert len(grasps) >= at_least and coverage(grasps) >= 0.85
    assert {g.instance_id for g in grasps} == {0, 1}
    kinds = {g.meta["kind"] for g in grasps}
    assert ("level" in kinds) if name == "screwdriver" else any(k.endswith("+lift") for k in kinds), kinds
    for g in grasps:
        tips = g.position + np.array([s * g.width_m / 2 * g.closing_axis for s in (-1, 1)])
        assert tips[:, 2].min() >= cfg.table_z_m + cfg.antipodal.fingertip_clearance_m - 1e-6


def test_level_axes_clamp_a_hexagonal_bar_at_its_edges():
    """A hexagonal bar lying on a flat: its side faces are 30 degrees off horizontal, outside the 25-degree
    friction cone, so no normal-based pair runs level across it; level axes clamp it at its two side edges."""
    from roboseg.grasping.antipodal import AntipodalProposer

    rng = np.random.default_rng(0)
    r, length = 0.016, 0.10
    ang = np.arange(6) * np.pi / 3
    corners = np.stack([r * np.cos(ang), r * np.sin(ang) + r * np.cos(np.pi / 6)], axis=1)  # (y, z), flat down
    pts, nrm = [], []
    for k in range(6):
        a, b = corners[k], corners[(k + 1) % 6]
        t = rng.uniform(0, 1, 1500)
        x = rng.uniform(0, length, 1500)
        yz = a + (b - a) * t[:, None]
        edge = b - a
        n = np.array([edge[1], -edge[0]]) / np.linalg.norm(edge)
        n *= np.sign(np.dot(n, (a + b) / 2 - [0.0, r * np.cos(np.pi / 6)]))
        pts.append(np.column_stack([x + 0.4, yz[:, 0], yz[:, 1]]))
        nrm.append(np.tile([0.0, n[0], n[1]], (1500, 1)))
    P = np.concatenate(pts)
    N = np.concatenate(nrm)
    prop = AntipodalProposer(GraspConfig())
    seeds = np.arange(0, len(P), 7)
    C, Y, W, cos_axis = prop._level(P, N, __import__("scipy.spatial", fromlist=["cKDTree"]).cKDTree(P), seeds)
    assert len(C) > 50
    assert np.all(np.abs(Y[:, 2]) < 1e-9) and np.all(np.abs(Y[:, 1]) > 0.99)  # level, across the bar
    # clamped at the side edges: the full width across the corners, at their height
    assert np.median(W) == pytest.approx(2 * r, abs=0.002)
    assert np.median(C[:, 2]) == pytest.approx(r * np.cos(np.pi / 6), abs=0.003)
    assert np.all(cos_axis >= np.cos(GraspConfig().antipodal.friction_cone_rad))


def test_nms_fill_up():
    """NMS keeps distinct grasps; when fewer than min_candidates survive it refills with the smaller radius."""
    from roboseg.grasping.antipodal import AntipodalProposer

    cfg = GraspConfig()
    prop = AntipodalProposer(cfg)
    n = 12
    T = np.tile(np.eye(4), (n, 1, 1))
    centres = np.column_stack([np.arange(n) * 0.007, np.zeros(n), np.zeros(n)])  # 7 mm apart along x
    score = np.linspace(1.0, 0.5, n)
    keep = prop._nms(T, centres, score)
    assert len(keep) == n  # fewer than min_candidates at 10 mm: refilled at 5 mm, all 7 mm apart survive
    assert keep == sorted(keep, key=lambda m: -score[m])
    sparse = AntipodalProposer(GraspConfig.model_validate({"antipodal": {"min_candidates": 0}}))
    assert len(sparse._nms(T, centres, score)) == 6  # every other one within 10 mm of a better one


def test_torque_term_from_contact_patch_spread():
    """Centre of mass (cloud centroid) at the origin, grasps 0.14 m out along x: the weight's torque is about y.
    Vertical closing, contacts spread 30 mm along the lever (a handle's arm clamped across): the pressure couple
    holds it, score 1. The same pads on a bar along y (the torque axis) only touch a line: it rolls, the score
    drops to 1 / u with u = ratio * lever / 1 mm. A horizontal closing axis along y: torsional friction only."""
    from roboseg.grasping.antipodal import MIN_PATCH_EXTENT_M, AntipodalProposer

    cfg = GraspConfig()
    a = cfg.antipodal
    prop = AntipodalProposer(cfg)
    lever = 0.14
    P = np.array([[-0.1, 0.0, 0.0], [0.1, 0.0, 0.0]])  # centroid at the origin
    C = np.tile([lever, 0.0, 0.05], (3, 1))
    Y = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    along = np.linspace(-0.015, 0.015, 7)  # uniform: std * sqrt(12) = 35 mm span of 7 points 5 mm apart
    rel, k_idx, plus = [], [], []
    for k, direction in enumerate(([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0])):
        for side in (1.0, -1.0):
            pts = along[:, None] * np.asarray(direction) + side * 0.006 * Y[k]
            rel.append(pts)
            k_idx += [k] * len(pts)
            plus += [side > 0] * len(pts)
    rel, k_idx, plus = np.concatenate(rel), np.asarray(k_idx), np.asarray(plus)
    inside = np.ones((1, len(rel)), bool)
    key = k_idx[None, :].copy()  # one approach, one depth: bin = axis
    s = prop._torque_score(P, C, Y, rel, k_idx, plus, ~plus, np.ones(len(rel), bool), inside, key, (1, 3, 1))
    assert s.shape == (1, 1, 3)
    load = a.torque_weight_ratio * lever
    spread = np.sqrt(12.0) * np.std(along)
    assert s[0, 0, 0] == pytest.approx(min(1.0, spread / load))
    assert s[0, 0, 1] == pytest.approx(1.0 / (load / MIN_PATCH_EXTENT_M))
    assert s[0, 0, 2] == pytest.approx(1.0 / max(1.0, load / (2.0 * a.torsion_arm_m)))
    assert s[0, 0, 0] > 5 * s[0, 0, 1]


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


def test_seed_cells_favour_curved_parts():
    """A 6 mm bar beside a large flat plate: with more seed cells than max_seeds, the bar's cells (whose normals
    turn) are drawn far more often than the plate's, so a small handle next to a large wall still gets seeds."""
    from roboseg.grasping.antipodal import AntipodalProposer

    g = np.arange(0.0, 0.3, 0.004)
    plate = np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)
    plate = np.column_stack([plate, np.full(len(plate), 0.05)])
    theta = np.linspace(0, 2 * np.pi, 10, endpoint=False)
    xs = np.arange(0.0, 0.1, 0.004)
    radial = np.stack([np.zeros_like(theta), np.cos(theta), np.sin(theta)], axis=1)
    bar = np.concatenate([np.array([x + 0.1, 0.35, 0.05]) + 0.006 * radial for x in xs])
    P = np.concatenate([plate, bar])
    N = np.concatenate([np.tile([0.0, 0.0, 1.0], (len(plate), 1)), np.tile(radial, (len(xs), 1))])
    on_bar = np.arange(len(P)) >= len(plate)
    prop = AntipodalProposer(GraspConfig())
    a = prop.cfg.antipodal
    seeds = prop._seeds(P, N, np.random.default_rng(0))
    assert len(seeds) == a.max_seeds and len(np.unique(seeds)) == len(seeds)
    cells = np.unique(np.floor(P / a.seed_spacing_m).astype(int), axis=0, return_inverse=True)[1].reshape(-1)
    # share of each surface's cells that got a seed (one seed per cell); drawn uniformly, both would be ~1/3
    bar_seeded = on_bar[seeds].sum() / len(np.unique(cells[on_bar]))
    plate_seeded = (~on_bar[seeds]).sum() / len(np.unique(cells[~on_bar]))
    uniform = a.max_seeds / len(np.unique(cells))
    assert plate_seeded < uniform < 0.4 and bar_seeded > 0.7, (bar_seeded, plate_seeded, uniform)
    assert np.array_equal(seeds, prop._seeds(P, N, np.random.default_rng(0)))  # seeded


def test_table_clearance_of_fingers_and_palm():
    """Fingers may come within fingertip_clearance_m of the table, the palm and wrist only table_clearance_m."""
    from roboseg.grasping.antipodal import AntipodalProposer

    cfg = GraspConfig()
    a, g = cfg.antipodal, cfg.gripper
    prop = AntipodalProposer(cfg)
    Y = np.array([[0.0, 1.0, 0.0]])
    e1 = np.array([[0.0, 0.0, -1.0]])  # phi = 0: top-down approach
    e2 = np.cross(Y, e1)  # phi = pi / 2: horizontal approach, finger height vertical
    depth = 0.004
    w = np.array([0.03])

    def ok(z_contact, phi):
        C = np.array([[0.4, 0.0, cfg.table_z_m + z_contact]])
        return bool(prop._table_ok(C, Y, e1, e2, np.array([phi]), np.array([depth]), w)[0, 0, 0])

    tip = a.fingertip_clearance_m + depth  # top-down: the fingertips are the lowest point
    assert ok(tip + 1e-4, 0.0) and not ok(tip - 1e-4, 0.0)
    # side approach: the lower face of the palm or the wrist behind it is the lowest
    palm = a.table_clearance_m + max(g.palm_height_m, g.wrist_width_m) / 2
    assert ok(palm + 1e-4, np.pi / 2) and not ok(palm - 1e-4, np.pi / 2)
    assert a.fingertip_clearance_m < a.table_clearance_m
