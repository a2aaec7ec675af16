"""Grasp-motion planning: collision-free, within limits, straight approach/lift; failures say why."""

from __future__ import annotations

import numpy as np
import pytest

from roboseg.errors import MotionPlanningError
from roboseg.geometry.transforms import Transform
from roboseg.motion.collision import CollisionChecker
from roboseg.motion.grasp_motion import (APPROACH, LIFT, PLACE, RETREAT, TO_PREGRASP, GraspMotionConfig,
                                         GraspMotionPlanner, reversed_trajectory)
from roboseg.motion.trajectory import check_limits
from roboseg.robot.model import RobotModel

BOX_CENTRE = np.array([0.45, 0.10, 0.03])
BOX_HALF = np.array([0.02, 0.02, 0.03])  # 40 x 40 x 60 mm box on the table
# TCP pointing down (z = -z_base), fingers closing along base y
R_TOP = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def box_points(centre=BOX_CENTRE, half=BOX_HALF, n=15):
    g = np.stack(np.meshgrid(*[np.linspace(-1, 1, n)] * 3, indexing="ij"), -1).reshape(-1, 3)
    return g[np.max(np.abs(g), axis=1) > 0.999] * half + centre


@pytest.fixture(scope="module")
def model():
    return RobotModel()


@pytest.fixture(scope="module")
def checker(model):
    c = CollisionChecker(model)
    c.set_scene(box_points())
    return c


@pytest.fixture(scope="module")
def planner(model, checker):
    return GraspMotionPlanner(model, checker)


@pytest.fixture(scope="module")
def top_grasp(planner, model):
    T = Transform.from_rt(R_TOP, [0.45, 0.10, 0.04], "base", "tcp")
    return planner.plan(T, opening_m=0.06, q_start=model.home_q)


def test_plan_has_all_segments_chained(top_grasp, model):
    m = top_grasp
    assert list(m.segments) == [TO_PREGRASP, APPROACH, LIFT, PLACE, RETREAT]
    assert np.allclose(m.segment(TO_PREGRASP).trajectory.positions[0], model.home_q)
    chain = [(TO_PREGRASP, APPROACH), (APPROACH, LIFT), (LIFT, PLACE), (PLACE, RETREAT)]
    for a, b in chain:
        assert np.allclose(m.segment(a).trajectory.positions[-1], m.segment(b).trajectory.positions[0], atol=1e-9)
    assert np.allclose(m.segment(APPROACH).trajectory.positions[-1], m.q_grasp)
    T = model.fk(m.q_grasp, "tcp")
    assert np.linalg.norm(T.translation - [0.45, 0.10, 0.04]) < 1e-4


def test_every_sample_collision_free_and_within_limits(top_grasp, checker, model):
    for seg in top_grasp.segments.values():
        rep = check_limits(seg.trajectory, model.cfg)
        assert rep.ok, (seg.name, rep.message)
        for q in seg.trajectory.positions[::3]:
            assert model.within_limits(q)
            assert checker.is_free(q, seg.opening_m, allow_object_between_fingers=seg.object_between_fingers), seg.name
    # the transit is checked strictly: no allowance for the object
    assert not top_grasp.segment(TO_PREGRASP).object_between_fingers


def test_approach_and_lift_are_straight_lines(top_grasp, model):
    cfg = GraspMotionConfig()
    T_grasp = model.fk(top_grasp.q_grasp, "tcp")
    p_approach = np.array([model.fk(q, "tcp").translation for q in top_grasp.segment(APPROACH).trajectory.positions])
    a = T_grasp.rotation[:, 2]  # approach = TCP z (pointing down)
    start = T_grasp.translation - a * cfg.pregrasp_distance_m
    assert np.linalg.norm(p_approach[0] - start) < 1e-4
    # distance of every sample from the approach line: below 1 mm
    rel = p_approach - start
    off = rel - np.outer(rel @ a, a)
    assert np.max(np.linalg.norm(off, axis=1)) < 1e-3
    p_lift = np.array([model.fk(q, "tcp").translation for q in top_grasp.segment(LIFT).trajectory.positions])
    assert p_lift[-1][2] - p_lift[0][2] == pytest.approx(cfg.lift_height_m, abs=1e-4)
    assert np.max(np.linalg.norm(p_lift[:, :2] - p_lift[0, :2], axis=1)) < 1e-3
    # orientation held along the approach
    for q in top_grasp.segment(APPROACH).trajectory.positions[::10]:
        _, rot = model.fk(q, "tcp").distance(T_grasp)
        assert rot < 2e-3


def test_cartesian_speed_respected(top_grasp, model):
    cfg = GraspMotionConfig()
    traj = top_grasp.segment(APPROACH).trajectory
    p = np.array([model.fk(q, "tcp").translation for q in traj.positions])
    v = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(traj.times)
    assert v.max() <= cfg.approach_speed_mps * 1.05


def test_reversed_trajectory():
    from roboseg.interfaces.arm import JointTrajectory

    t = np.array([0.0, 0.5, 2.0])
    q = np.arange(18, dtype=float).reshape(3, 6)
    r = reversed_trajectory(JointTrajectory(t, q, np.ones((3, 6))))
    assert np.allclose(r.times, [0.0, 1.5, 2.0]) and np.allclose(r.positions[0], q[-1])
    assert np.allclose(r.velocities, -1.0)


def test_unreachable(planner, model):
    T = Transform.from_rt(R_TOP, [1.3, 0.1, 0.05], "base", "tcp")
    with pytest.raises(MotionPlanningError) as exc:
        planner.plan(T, opening_m=0.06, q_start=model.home_q)
    assert exc.value.reason == "unreachable" and exc.value.stage == "grasp IK"


def test_too_narrow_opening_collides_with_the_object(planner, model):
    T = Transform.from_rt(R_TOP, [0.45, 0.10, 0.04], "base", "tcp")
    with pytest.raises(MotionPlanningError) as exc:
        planner.plan(T, opening_m=0.03, q_start=model.home_q)  # pads 5 mm inside the 40 mm box
    e = exc.value
    assert e.reason == "collision" and {("finger_left", "scene"), ("finger_right", "scene")} <= set(e.pairs)
    assert "finger_left with scene" in str(e)


def test_too_deep_hits_the_table(planner, model):
    T = Transform.from_rt(R_TOP, [0.45, 0.10, 0.008], "base", "tcp")
    with pytest.raises(MotionPlanningError) as exc:
        planner.plan(T, opening_m=0.06, q_start=model.home_q)
    assert exc.value.reason == "collision" and any(b == "table" for _a, b in exc.value.pairs)


def test_ik_discontinuity_is_reported(model, checker):
    tight = GraspMotionPlanner(model, checker, GraspMotionConfig(max_joint_step_rad=1e-4, ik_branches=1))
    T = Transform.from_rt(R_TOP, [0.45, 0.10, 0.04], "base", "tcp")
    with pytest.raises(MotionPlanningError) as exc:
        tight.plan(T, opening_m=0.06, q_start=model.home_q)
    assert exc.value.reason == "ik_discontinuity" and exc.value.stage == APPROACH
    assert exc.value.sample_index == 1 and "jumps" in str(exc.value)


def test_joint_limit_margin_is_reported(model, checker):
    strict = GraspMotionPlanner(model, checker, GraspMotionConfig(joint_limit_margin_rad=6.0, ik_branches=1))
    T = Transform.from_rt(R_TOP, [0.45, 0.10, 0.04], "base", "tcp")
    with pytest.raises(MotionPlanningError) as exc:
        strict.plan(T, opening_m=0.06, q_start=model.home_q)
    assert exc.value.reason == "joint_limit" and "limit" in exc.value.detail


def test_bad_arguments(planner, model):
    T = Transform.from_rt(R_TOP, [0.45, 0.10, 0.04], "base", "tcp")
    with pytest.raises(ValueError, match="opening"):
        planner.plan(T, opening_m=0.2, q_start=model.home_q)
    with pytest.raises(ValueError, match="approach"):
        planner.plan(T, opening_m=0.06, q_start=model.home_q, approach=[0, 0, 0])
    with pytest.raises(ValueError, match="base frame"):
        planner.plan(T.renamed("cam", "tcp"), opening_m=0.06, q_start=model.home_q)


def test_plan_for_a_grasp_candidate(planner, model):
    grasp_mod = pytest.importorskip("roboseg.grasping.grasp")
    # GraspNet convention: x approach (down), y closing (base y), origin at the fingertips
    approach, closing = np.array([0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0])
    depth = 0.03
    tips = np.array([0.45, 0.10, 0.04]) + approach * depth / 2
    m = np.eye(4)
    m[:3, :3] = grasp_mod.frame_from_axes(approach, closing, tips)[:3, :3]
    m[:3, 3] = tips
    g = grasp_mod.Grasp(Transform(m, "base", "grasp"), width_m=0.06, depth_m=depth, height_m=0.02, score=1.0,
                        source="test")
    motion = planner.plan_for_grasp(g, q_start=model.home_q)
    T = model.fk(motion.q_grasp, "tcp")
    assert np.linalg.norm(T.translation - g.tcp_pose().translation) < 1e-4  # pad centre 18 mm behind the tips
    assert np.allclose(T.rotation[:, 0], closing, atol=1e-4)  # the gripper closes along the grasp's y
    assert np.allclose(T.rotation[:, 2], approach, atol=1e-4)
