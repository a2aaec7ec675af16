import numpy as np
import pytest

from roboseg.errors import TrajectoryError
from roboseg.motion.trajectory import JointLimits, check_limits, plan_trajectory, segment_duration
from roboseg.robot.config import RobotConfig


def test_trajectory_respects_scaled_limits_and_hits_waypoints():
    cfg = RobotConfig(speed_scale=0.3)
    rng = np.random.default_rng(0)
    wps = [rng.uniform(-2, 2, 6) for _ in range(4)]
    traj = plan_trajectory(wps, cfg, dt=0.002)
    lim = JointLimits.from_config(cfg)
    vel = np.abs(traj.velocities) / lim.velocity
    assert vel.max() <= 1.0 + 1e-6
    acc = np.abs(np.diff(traj.velocities, axis=0) / np.diff(traj.times)[:, None]) / lim.acceleration
    assert acc.max() <= 1.0 + 1e-2
    assert vel.max() > 0.9  # time-optimal: it actually uses the allowed speed on long moves
    np.testing.assert_allclose(traj.positions[0], wps[0], atol=1e-12)
    np.testing.assert_allclose(traj.positions[-1], wps[-1], atol=1e-9)
    # every waypoint is passed at rest
    for w in wps[1:-1]:
        k = np.argmin(np.linalg.norm(traj.positions - w, axis=1))
        assert np.linalg.norm(traj.positions[k] - w) < 1e-6
        assert np.abs(traj.velocities[k]).max() < 1e-6
    assert check_limits(traj, cfg).ok
    total = sum(segment_duration(a, b, cfg) for a, b in zip(wps[:-1], wps[1:]))
    assert abs(traj.duration - total) < 1e-9


def test_check_limits_flags_a_too_fast_trajectory():
    cfg = RobotConfig(speed_scale=1.0)
    traj = plan_trajectory([np.zeros(6), np.ones(6)], cfg)
    report = check_limits(traj, cfg, speed_scale=0.5)
    assert not report.ok and report.max_velocity_ratio > 1.5


def test_bad_waypoints_raise():
    cfg = RobotConfig()
    with pytest.raises(TrajectoryError):
        plan_trajectory([np.zeros(6)], cfg)
    with pytest.raises(TrajectoryError):
        plan_trajectory([np.zeros(6), np.full(6, np.nan)], cfg)
