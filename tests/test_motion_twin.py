"""Full grasp motions in the digital twin: pre-grasp -> approach -> close -> lift -> hold -> verify -> place back."""

from __future__ import annotations

import numpy as np
import pytest

from roboseg.geometry.transforms import Transform
from roboseg.motion.collision import CollisionChecker
from roboseg.motion.execution import (ExecutionConfig, GraspExecutor, GripperLiftVerifier, TwinLiftVerifier)
from roboseg.motion.grasp_motion import GraspMotionPlanner
from roboseg.objects import get_object, sample_surface
from roboseg.objects.spec import ConvexPiece, ObjectSpec, PartSpec
from roboseg.robot.model import RobotModel
from roboseg.sim.config import SimConfig
from roboseg.sim.devices import make_sim_devices
from roboseg.sim.twin import DigitalTwin

pytestmark = pytest.mark.slow

OBJ_XY = (0.45, 0.10)
R_TOP = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # TCP down, closing along base y
BOX = ObjectSpec("test box", (PartSpec("box", (ConvexPiece("box", (0.02, 0.02, 0.03), pos=(0.0, 0.0, 0.03)),),
                                       0.15),))


@pytest.fixture(scope="module")
def model():
    return RobotModel()


@pytest.fixture(scope="module")
def checker(model):
    return CollisionChecker(model)


def placement(yaw=0.0):
    c, s = np.cos(yaw), np.sin(yaw)
    return Transform.from_rt([[c, -s, 0], [s, c, 0], [0, 0, 1]], [*OBJ_XY, 0.0], "base", "obj")


def run(model, checker, obj, T_obj, T_tcp, opening, *, target_parts, sim=None, exe=None, hardware=False,
        approach=None):
    tw = DigitalTwin(sim or SimConfig(), obj=obj, T_base_obj=T_obj)
    z0 = float(tw.object_pose().translation[2])
    checker.set_scene(T_obj.apply(sample_surface(obj, 3000, np.random.default_rng(0)).points))
    motion = GraspMotionPlanner(model, checker).plan(T_tcp, opening_m=opening, q_start=tw.joint_positions(),
                                                     approach=approach)
    dev = make_sim_devices(tw)
    with dev:
        exe = exe or ExecutionConfig()
        verifier = (GripperLiftVerifier(dev.gripper, exe) if hardware
                    else TwinLiftVerifier(tw, exe, target_parts=target_parts))
        result = GraspExecutor(dev.arm, dev.gripper, exe).execute(motion, verifier)
    return result, tw, z0


def test_box_top_grasp_lifts_verifies_and_places_back(model, checker):
    T_obj = placement()
    T_tcp = Transform.from_rt(R_TOP, [*OBJ_XY, 0.04], "base", "tcp")
    res, tw, z0 = run(model, checker, BOX, T_obj, T_tcp, 0.06, target_parts=[0])
    v = res.verification
    assert res.success and v.lifted and v.part_success, v.reason
    assert v.object_rise_m >= 0.8 * v.lift_height_m
    assert v.slip_m < 0.005 and v.touched_parts == {"left": [0], "right": [0]}
    assert res.stages == ["open", "to_pregrasp", "approach", "close", "lift", "hold", "verify", "place", "release",
                          "retreat"]
    # the box is back on the table where it was, the gripper is open and clear of it
    assert abs(float(tw.object_pose().translation[2]) - z0) < 0.005
    assert np.linalg.norm(tw.object_pose().translation[:2] - np.array(OBJ_XY)) < 0.01
    assert tw.gripper_width() > 0.05 and tw.pad_contacts() == {"left": [], "right": []}


def _mug_handle_target(mug, T_obj):
    surf = sample_surface(mug, 4000, np.random.default_rng(0))
    handle = surf.points[surf.part_index == 1]
    bar = np.array([handle[:, 0].max() - 0.0055, 0.0, 0.051])  # vertical bar of the D-shaped handle
    a = T_obj.apply_vector(np.array([-1.0, 0.0, 0.0]))  # approach from outside, towards the mug
    x = T_obj.apply_vector(np.array([0.0, 1.0, 0.0]))  # fingers close across the bar
    return Transform.from_rt(np.column_stack([x, np.cross(a, x), a]), T_obj.apply(bar), "base", "tcp")


def test_mug_handle_grasp_is_a_part_success(model, checker):
    mug = get_object("mug")
    T_obj = placement(-np.pi / 2)
    res, tw, _ = run(model, checker, mug, T_obj, _mug_handle_target(mug, T_obj), 0.03, target_parts=[1])
    v = res.verification
    assert res.success and v.lifted and v.part_success, v.reason
    assert v.touched_parts["left"] == [1] and v.touched_parts["right"] == [1]


def test_fingers_on_the_wrong_part_are_reported(model, checker):
    """Pinch the mug's rim (body, part 0) when the task wanted the handle (part 1)."""
    mug = get_object("mug")
    T_obj = placement(-np.pi / 2)
    surf = sample_surface(mug, 4000, np.random.default_rng(0))
    body = surf.points[surf.part_index == 0]
    rim = np.array([body[:, 0].min() + 0.003, 0.0, body[:, 2].max() - 0.012])  # wall opposite the handle
    x = T_obj.apply_vector(np.array([1.0, 0.0, 0.0]))  # close radially across the wall
    a = np.array([0.0, 0.0, -1.0])
    T_tcp = Transform.from_rt(np.column_stack([x, np.cross(a, x), a]), T_obj.apply(rim), "base", "tcp")
    res, _, _ = run(model, checker, mug, T_obj, T_tcp, 0.03, target_parts=[1])
    v = res.verification
    assert v.lifted, v.reason  # it holds the mug ...
    assert v.part_success is False and not res.success  # ... by the wrong part
    assert 1 not in v.touched_parts["left"] + v.touched_parts["right"] and 0 in v.touched_parts["left"]
    assert "not on [1]" in v.reason


def test_slipping_object_fails_verification(model, checker):
    heavy = ObjectSpec("heavy box", (PartSpec("box", (ConvexPiece("box", (0.02, 0.02, 0.03), pos=(0, 0, 0.03)),),
                                              0.8, friction=0.05),))
    T_tcp = Transform.from_rt(R_TOP, [*OBJ_XY, 0.04], "base", "tcp")
    res, tw, z0 = run(model, checker, heavy, placement(), T_tcp, 0.06, target_parts=[0],
                      sim=SimConfig(pad_friction=0.05), exe=ExecutionConfig(grip_force_n=20.0))
    v = res.verification
    assert not v.lifted and not res.success
    assert v.object_rise_m < 0.8 * v.lift_height_m and "rose" in v.reason
    assert "place" not in res.stages and res.stages[-1] == "release"  # nothing to put back: just open


def test_gripper_based_verification_in_the_twin(model, checker):
    """The hardware verifier (object detection + width) on the twin's gripper: a held box passes, an empty close fails."""
    T_tcp = Transform.from_rt(R_TOP, [*OBJ_XY, 0.04], "base", "tcp")
    res, _, _ = run(model, checker, BOX, placement(), T_tcp, 0.06, target_parts=None, hardware=True)
    v = res.verification
    assert v.lifted and v.object_detected and v.gripper_width_m == pytest.approx(0.04, abs=0.004)
    assert v.part_success is None
    # grasp 15 cm beside the box: the fingers close on nothing
    T_air = Transform.from_rt(R_TOP, [OBJ_XY[0], OBJ_XY[1] - 0.15, 0.04], "base", "tcp")
    res, _, _ = run(model, checker, BOX, placement(), T_air, 0.06, target_parts=None, hardware=True)
    assert not res.verification.lifted and "no object" in res.verification.reason
