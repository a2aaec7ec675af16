import numpy as np
import pytest

from roboseg.errors import ViewpointPlanningError
from roboseg.motion.trajectory import check_limits, plan_trajectory
from roboseg.robot.model import RobotModel
from roboseg.scan.config import ScanConfig
from roboseg.scan.viewpoints import cap_viewpoints, clear_of_table, plan_viewpoints

TARGET = np.array([0.45, 0.10, 0.05])


@pytest.fixture(scope="module")
def robot():
    return RobotModel()


def test_cap_viewpoints_look_at_target_within_ranges():
    cfg = ScanConfig()
    poses = cap_viewpoints(TARGET, cfg)
    assert len(poses) == cfg.n_views
    for T, el, az, dist in poses:
        offset = TARGET - T.translation
        assert cfg.distance_min_m - 1e-9 <= np.linalg.norm(offset) <= cfg.distance_max_m + 1e-9
        np.testing.assert_allclose(T.rotation[:, 2], offset / np.linalg.norm(offset), atol=1e-9)
        assert np.radians(cfg.elevation_min_deg) - 1e-9 <= el <= np.radians(cfg.elevation_max_deg) + 1e-9


def test_default_scan_is_reachable_and_ordered(robot):
    cfg = ScanConfig()
    views = plan_viewpoints(robot, TARGET, cfg, robot.home_q)
    assert len(views) >= 0.9 * cfg.n_views
    for v in views:
        dp, dr = robot.fk_camera(v.q).distance(v.T_base_cam)
        assert dp < 1e-3 and dr < 1e-2
        assert clear_of_table(robot, v.q, cfg.link_clearance_m)
    traj = plan_trajectory([robot.home_q] + [v.q for v in views], robot.cfg, speed_scale=cfg.speed_scale)
    assert check_limits(traj, robot.cfg, speed_scale=cfg.speed_scale).ok
    # serpentine order keeps consecutive views close: no hop larger than half a turn on any joint
    steps = np.abs(np.diff(np.array([v.q for v in views]), axis=0))
    assert steps.max() < np.pi


def test_unreachable_viewpoint_set_fails_clearly(robot):
    with pytest.raises(ViewpointPlanningError, match="reachable"):
        plan_viewpoints(robot, np.array([1.6, 0.0, 0.05]), ScanConfig(n_views=4), robot.home_q)
