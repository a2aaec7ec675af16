"""Safety limits: commanded violations are refused with the limit, value and sample; dry run never moves."""

from __future__ import annotations

import numpy as np
import pytest

from roboseg.errors import SafetyViolation
from roboseg.geometry.transforms import Transform
from roboseg.interfaces.arm import Arm, JointTrajectory
from roboseg.interfaces.gripper import Gripper, GripperState
from roboseg.motion.safety import (DryRunRecord, SafeArm, SafeGripper, SafetyConfig, SafetyLimits, plot_dry_run)
from roboseg.motion.trajectory import plan_trajectory
from roboseg.robot.model import RobotModel


class RecordingArm(Arm):
    """Counts what reaches it."""

    def __init__(self, q):
        self.q = np.asarray(q, float)
        self.executed: list[JointTrajectory] = []

    def connect(self):
        pass

    def disconnect(self):
        pass

    @property
    def is_connected(self):
        return True

    def joint_positions(self):
        return self.q.copy()

    def time(self):
        return 0.0

    def stop(self):
        pass

    def execute(self, trajectory, *, on_step=None):
        self.executed.append(trajectory)
        self.q = trajectory.positions[-1].copy()
        return True


class RecordingGripper(Gripper):
    def __init__(self):
        self.moves = []

    def connect(self):
        pass

    def disconnect(self):
        pass

    @property
    def is_connected(self):
        return True

    def move(self, width_m, *, speed_mps=0.05, force_n=40.0, wait=True):
        self.moves.append((width_m, force_n))
        return GripperState(width_m, False, False)

    def state(self):
        return GripperState(0.085, False, False)


@pytest.fixture(scope="module")
def model():
    return RobotModel()


def move_tcp_to(model, q0, xyz, speed_scale=0.25):
    """A joint trajectory from q0 to the IK solution that puts the TCP at ``xyz`` (same orientation)."""
    T = model.fk(q0, "tcp")
    m = T.matrix.copy()
    m[:3, 3] = xyz
    q1 = model.ik(Transform(m, "base", "tcp"), q_current=q0).q
    return plan_trajectory([q0, q1], model.cfg, speed_scale=speed_scale)


def test_planned_move_inside_the_box_passes(model):
    limits = SafetyLimits(SafetyConfig(), model)
    traj = move_tcp_to(model, model.home_q, [0.45, 0.10, 0.20])
    limits.check_trajectory(traj, q_measured=model.home_q)  # no exception


def test_tcp_below_the_floor_is_refused_at_the_first_bad_sample(model):
    limits = SafetyLimits(SafetyConfig(), model)
    traj = move_tcp_to(model, model.home_q, [0.45, 0.10, -0.02])
    with pytest.raises(SafetyViolation) as exc:
        limits.check_trajectory(traj)
    e = exc.value
    assert e.limit == "floor" and e.bound == pytest.approx(0.005) and e.value < 0.005
    z = [model.fk(q, "tcp").translation[2] for q in traj.positions]
    assert z[e.sample_index] < 0.005 <= z[e.sample_index - 1]  # exactly the first violating sample


def test_outside_the_workspace_box(model):
    limits = SafetyLimits(SafetyConfig(workspace_box_m=(0.1, 0.9, -0.55, 0.55, 0.005, 0.35)), model)
    traj = move_tcp_to(model, model.home_q, [0.45, 0.10, 0.45])
    with pytest.raises(SafetyViolation, match="workspace") as exc:
        limits.check_trajectory(traj)
    assert exc.value.bound == 0.35 and exc.value.value > 0.35


def test_joint_speed_and_tcp_speed_limits(model):
    traj = move_tcp_to(model, model.home_q, [0.45, 0.25, 0.20], speed_scale=1.0)
    with pytest.raises(SafetyViolation, match="joint_velocity") as exc:
        SafetyLimits(SafetyConfig(max_joint_velocity_rad_s=(0.5,) * 6), model).check_trajectory(traj)
    assert exc.value.value > 0.5
    with pytest.raises(SafetyViolation, match="tcp_speed") as exc:
        SafetyLimits(SafetyConfig(max_tcp_speed_mps=0.05, max_joint_velocity_rad_s=(3.2,) * 6),
                     model).check_trajectory(traj)
    assert exc.value.value > 0.05


def test_velocities_that_understate_the_motion_are_not_trusted(model):
    """Set-points that jump are caught from the finite differences even if the velocity column says zero."""
    q0 = model.home_q
    q1 = q0 + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.3])
    traj = JointTrajectory(np.array([0.0, 0.008]), np.stack([q0, q1]), np.zeros((2, 6)))
    with pytest.raises(SafetyViolation, match="joint_velocity") as exc:
        SafetyLimits(SafetyConfig(), model).check_trajectory(traj)
    assert exc.value.sample_index == 1 and exc.value.value == pytest.approx(0.3 / 0.008)


def test_trajectory_must_start_at_the_measured_configuration(model):
    limits = SafetyLimits(SafetyConfig(), model)
    traj = move_tcp_to(model, model.home_q, [0.45, 0.10, 0.20])
    q_meas = model.home_q + 0.1
    with pytest.raises(SafetyViolation, match="start_deviation"):
        limits.check_trajectory(traj, q_measured=q_meas)


def test_safe_arm_sends_nothing_on_violation_and_everything_otherwise(model):
    inner = RecordingArm(model.home_q)
    arm = SafeArm(inner, SafetyLimits(SafetyConfig(), model))
    with pytest.raises(SafetyViolation):
        arm.execute(move_tcp_to(model, model.home_q, [0.45, 0.10, -0.02]))
    assert inner.executed == []
    ok_traj = move_tcp_to(model, model.home_q, [0.45, 0.10, 0.20])
    assert arm.execute(ok_traj) and inner.executed == [ok_traj]


def test_gripper_force_limit(model):
    inner = RecordingGripper()
    g = SafeGripper(inner, SafetyLimits(SafetyConfig(max_gripper_force_n=60.0), model))
    with pytest.raises(SafetyViolation, match="gripper_force") as exc:
        g.move(0.0, force_n=100.0)
    assert exc.value.value == 100.0 and exc.value.bound == 60.0 and inner.moves == []
    with pytest.raises(SafetyViolation, match="gripper_width"):
        g.move(0.2)
    g.move(0.0, force_n=50.0)
    assert inner.moves == [(0.0, 50.0)]


def test_dry_run_plans_records_and_draws_but_never_moves(model, tmp_path):
    cfg = SafetyConfig(dry_run=True)
    limits = SafetyLimits(cfg, model)
    inner_arm, inner_grip = RecordingArm(model.home_q), RecordingGripper()
    arm = SafeArm(inner_arm, limits)
    record = arm.dry_run
    grip = SafeGripper(inner_grip, limits, dry_run_record=record)
    t1 = move_tcp_to(model, model.home_q, [0.45, 0.10, 0.20], speed_scale=0.1)
    assert arm.execute(t1)
    # the believed state follows the dry run, so the next motion can be planned from there
    assert np.allclose(arm.joint_positions(), t1.positions[-1])
    t2 = move_tcp_to(model, arm.joint_positions(), [0.50, 0.0, 0.25], speed_scale=0.1)
    assert arm.execute(t2)
    grip.move(0.03, force_n=40.0)
    assert inner_arm.executed == [] and inner_grip.moves == []
    assert isinstance(record, DryRunRecord) and len(record.trajectories) == 2
    assert record.gripper_commands == [(0.03, 0.05, 40.0)]
    # violations are still refused in a dry run
    with pytest.raises(SafetyViolation):
        arm.execute(move_tcp_to(model, arm.joint_positions(), [0.45, 0.10, -0.02]))
    out = tmp_path / "dry_run.png"
    plot_dry_run(record, model, out)
    assert out.stat().st_size > 5000


def test_bad_config():
    with pytest.raises(ValueError, match="x_min < x_max"):
        SafetyConfig(workspace_box_m=(0.9, 0.1, -0.5, 0.5, 0.0, 0.9))
    with pytest.raises(ValueError):
        SafetyConfig(max_gripper_force_n=500.0)
