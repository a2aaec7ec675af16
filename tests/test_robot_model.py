import numpy as np
import pytest

from roboseg.errors import FrameNotFound, UnreachableError
from roboseg.geometry.transforms import Transform
from roboseg.robot.model import RobotModel

# UR5 DH parameters (m), as published by Universal Robots.
UR5_D1, UR5_A2, UR5_A3, UR5_D4, UR5_D5, UR5_D6 = 0.089159, -0.425, -0.39225, 0.10915, 0.09465, 0.0823


def _dh_fk(q):
    """Forward kinematics from UR's published DH table (base -> tool0)."""
    d = [UR5_D1, 0, 0, UR5_D4, UR5_D5, UR5_D6]
    a = [0, UR5_A2, UR5_A3, 0, 0, 0]
    alpha = [np.pi / 2, 0, 0, np.pi / 2, -np.pi / 2, 0]
    T = np.eye(4)
    for i in range(6):
        ct, st, ca, sa = np.cos(q[i]), np.sin(q[i]), np.cos(alpha[i]), np.sin(alpha[i])
        T = T @ np.array([[ct, -st * ca, st * sa, a[i] * ct], [st, ct * ca, -ct * sa, a[i] * st], [0, sa, ca, d[i]],
                          [0, 0, 0, 1]])
    return T


@pytest.fixture(scope="module")
def robot():
    return RobotModel()


def test_fk_matches_published_dh(robot):
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 6)
        np.testing.assert_allclose(robot.fk(q).matrix, _dh_fk(q), atol=1e-6)


def test_tcp_and_camera_frames_follow_config(robot):
    q = robot.home_q
    T_tool0 = robot.fk(q)
    np.testing.assert_allclose((T_tool0 @ robot.T_flange_tcp).matrix, robot.fk_tcp(q).matrix, atol=1e-9)
    np.testing.assert_allclose((T_tool0 @ robot.T_flange_cam).matrix, robot.fk_camera(q).matrix, atol=1e-9)
    with pytest.raises(FrameNotFound, match="valid"):
        robot.fk(q, "gripper_palm")


def test_ik_reaches_random_reachable_poses(robot):
    rng = np.random.default_rng(7)
    for _ in range(30):
        q_true = rng.uniform(-np.pi, np.pi, 6)
        target = robot.fk_tcp(q_true)
        res = robot.ik(target, q_current=q_true + rng.normal(0, 0.5, 6))
        dp, dr = robot.fk_tcp(res.q).distance(target)
        assert dp < 1e-3 and dr < 1e-2
        assert robot.within_limits(res.q)


def test_ik_prefers_solution_nearest_current(robot):
    q_cur = robot.home_q + 0.05
    res = robot.ik(robot.fk_tcp(robot.home_q), q_current=q_cur)
    assert np.linalg.norm(res.q - robot.home_q) < 1e-3


def test_ik_unreachable_raises_with_context(robot):
    far = Transform.from_xyz_rpy([1.5, 0.0, 0.3], [np.pi, 0, 0], "base", "tcp")
    with pytest.raises(UnreachableError) as info:
        robot.ik(far)
    assert info.value.position_error_m > 0.3
    assert "unreachable" in str(info.value) and "1.5" in str(info.value)
