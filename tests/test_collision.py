"""Collision checker: known collisions are found, known-free poses pass, the grasped object is allowed."""

from __future__ import annotations

import numpy as np
import pytest

from roboseg.motion.collision import (CAMERA, FINGER_LEFT, FINGER_RIGHT, PALM, SCENE, TABLE, CollisionChecker,
                                      CollisionConfig)
from roboseg.robot.model import RobotModel


@pytest.fixture(scope="module")
def model():
    return RobotModel()


@pytest.fixture()
def checker(model):
    return CollisionChecker(model)


def cube_points(centre, half, n_side=15):
    """Surface samples of an axis-aligned box (m)."""
    g = np.stack(np.meshgrid(*[np.linspace(-1, 1, n_side)] * 3, indexing="ij"), -1).reshape(-1, 3)
    g = g[np.max(np.abs(g), axis=1) > 0.999]
    return g * np.asarray(half) + np.asarray(centre)


def test_home_is_free_with_clearance(checker, model):
    rep = checker.check(model.home_q, with_distance=True)
    assert not rep.colliding and rep.pairs == []
    assert rep.min_distance > checker.cfg.environment_margin_m


def test_tcp_pushed_into_the_table_collides(checker, model):
    q = model.home_q.copy()
    q[1] += 0.6  # shoulder lift down: the TCP goes below the table top
    assert model.fk(q, "tcp").translation[2] < 0
    rep = checker.check(q)
    assert rep.colliding
    assert {(FINGER_LEFT, TABLE), (FINGER_RIGHT, TABLE)} <= set(rep.pairs)


def test_tcp_just_above_the_table_respects_the_margin(checker, model):
    """TCP pointing down: the fingertips sit 18 mm beyond the TCP; 3 mm clearance is inside the 5 mm margin."""
    q = model.home_q
    T = model.fk(q, "tcp")
    tip = checker.gripper.tip_z_m
    for height, expect in ((tip + 0.003, True), (tip + 0.02, False)):
        m = T.matrix.copy()
        m[2, 3] = height
        from roboseg.geometry.transforms import Transform

        qq = model.ik(Transform(m, "base", "tcp"), q_current=q).q
        rep = checker.check(qq)
        assert rep.colliding == expect, (height, rep.describe())


def test_folded_elbow_self_collision(checker):
    # elbow folded: the gripper palm ends up against the upper arm
    q = np.array([np.pi, -1.7, 2.57, -0.79, -1.28, 0.0])
    rep = checker.check(q)
    assert rep.colliding and ("upper_arm_link", PALM) in rep.pairs
    assert all(TABLE not in p for p in rep.pairs)
    q_free = q.copy()
    q_free[2] = 1.7
    assert checker.is_free(q_free)


def test_adjacent_links_are_not_pairs(checker):
    names = [o.name for o in checker.geom.geometryObjects]
    pairs = {(names[p.first], names[p.second]) for p in checker.geom.collisionPairs}
    assert ("upper_arm_link", "forearm_link") not in pairs  # touch at the elbow by construction
    assert ("wrist_3_link", PALM) not in pairs  # bolted together
    assert ("upper_arm_link", PALM) in pairs and ("forearm_link", "wrist_2_link") in pairs
    assert ("base_link", TABLE) not in pairs  # the robot stands on the table


def test_scene_object_between_the_fingers_is_allowed_only_when_asked(checker, model):
    q = model.home_q
    T = model.fk(q, "tcp")
    cube = T.apply(cube_points((0, 0, 0), (0.015, 0.015, 0.015)))  # 30 mm cube centred at the TCP
    assert checker.set_scene(cube) > 100
    # open fingers around the cube: free either way (pads at +-42.5 mm)
    assert checker.is_free(q, 0.085)
    # fingers closed onto the cube (30 mm): a collision, unless the object is the one being grasped
    assert not checker.is_free(q, 0.030)
    assert checker.is_free(q, 0.030, allow_object_between_fingers=True)
    # squeezed to 20 mm the pads would be 5 mm inside the cube: a collision even for the grasped object
    rep = checker.check(q, 0.020, allow_object_between_fingers=True)
    assert rep.colliding and {(FINGER_LEFT, SCENE), (FINGER_RIGHT, SCENE)} <= set(rep.pairs)


def test_object_wider_than_the_opening_hits_the_fingers(checker, model):
    q = model.home_q
    T = model.fk(q, "tcp")
    wide = T.apply(cube_points((0, 0, 0), (0.05, 0.01, 0.01)))  # 100 mm along the closing axis
    checker.set_scene(wide)
    rep = checker.check(q, 0.085, allow_object_between_fingers=True)
    assert rep.colliding and (FINGER_LEFT, SCENE) in rep.pairs


def test_scene_points_at_the_wrist_hit_the_link_octree(checker, model):
    q = model.home_q
    wrist = model.fk(q, "wrist_2_link").translation
    checker.set_scene(cube_points(wrist, (0.03, 0.03, 0.03)))
    rep = checker.check(q, allow_object_between_fingers=True)
    assert rep.colliding and any(a.startswith("wrist") and b == SCENE for a, b in rep.pairs)
    checker.set_scene(None)
    assert not checker.has_scene and checker.is_free(q)


def test_table_points_are_left_to_the_half_space(checker, model):
    rng = np.random.default_rng(0)
    table = np.column_stack([rng.uniform(0.2, 0.7, 5000), rng.uniform(-0.3, 0.3, 5000), rng.normal(0, 0.002, 5000)])
    assert checker.set_scene(table) == 0


def test_camera_housing_is_checked(checker, model):
    q = model.home_q
    cam = model.fk(q, "cam")
    checker.set_scene(cam.apply(cube_points((0, 0, -0.012), (0.01, 0.01, 0.01))))
    rep = checker.check(q, allow_object_between_fingers=True)
    assert (CAMERA, SCENE) in rep.pairs


def test_gripper_boxes_match_the_twin(checker):
    from roboseg.sim import scene

    g = checker.gripper
    assert g.max_opening_m == scene.GRIPPER_MAX_OPENING_M
    assert (g.pad_thickness_m, g.pad_width_m, g.pad_length_m) == (scene.PAD_THICKNESS_M, scene.PAD_WIDTH_M,
                                                                   scene.PAD_LENGTH_M)
    assert (g.finger_thickness_m, g.finger_length_m) == (scene.FINGER_THICKNESS_M, scene.FINGER_LENGTH_M)
    assert (g.palm_half_x_m, g.palm_half_y_m) == pytest.approx((scene.PALM_HALF_X_M, scene.PALM_HALF_Y_M))
    assert tuple(g.camera_half_m) == scene.CAMERA_BOX_HALF_M


def test_bad_input_is_refused(checker, model):
    with pytest.raises(ValueError, match="6 joint values"):
        checker.check([0.0, 1.0])
    with pytest.raises(ValueError, match="opening"):
        checker.check(model.home_q, 0.2)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        checker.set_scene(np.zeros((10, 2)))


def test_margin_is_configurable(model):
    q = model.home_q.copy()
    loose = CollisionChecker(model, CollisionConfig(environment_margin_m=0.0))
    T = model.fk(q, "tcp")
    m = T.matrix.copy()
    m[2, 3] = loose.gripper.tip_z_m + 0.003
    from roboseg.geometry.transforms import Transform

    qq = model.ik(Transform(m, "base", "tcp"), q_current=q).q
    assert loose.is_free(qq)
