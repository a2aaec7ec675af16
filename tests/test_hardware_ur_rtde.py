"""ur_rtde arm driver through injected RTDE interface objects (no robot, no network)."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest

from roboseg.errors import DeviceError, SafetyStop, SafetyViolation
from roboseg.hardware.ur_rtde_arm import URRtdeArm, resample
from roboseg.motion.safety import InterruptGuard, SafetyConfig, SafetyLimits
from roboseg.motion.trajectory import plan_trajectory
from roboseg.robot.config import RobotConfig
from roboseg.robot.model import RobotModel

HOME = np.asarray(RobotConfig().home_q)


class FakeController:
    """Shared state of a pretend UR controller: the joints follow servoJ set-points exactly."""

    def __init__(self, step_time: float):
        self.step_time = step_time
        self.q = HOME.copy()
        self.calls: list[tuple] = []
        self.cycle = 0
        self.protective_at: int | None = None
        self.drop_connection_at: int | None = None
        self.connected = True
        self.safety_mode = 1


class FakeControl:
    def __init__(self, ctl: FakeController):
        self.c = ctl

    def getStepTime(self):
        return self.c.step_time

    def isConnected(self):
        return self.c.connected

    def reconnect(self):
        self.c.calls.append(("reconnect",))
        self.c.connected = True
        return True

    def initPeriod(self):
        self.c.cycle += 1
        if self.c.drop_connection_at == self.c.cycle:
            self.c.connected = False
        return self.c.cycle

    def waitPeriod(self, t):
        self.c.calls.append(("waitPeriod", t))

    def servoJ(self, q, speed, acc, t, lookahead, gain):
        self.c.calls.append(("servoJ", tuple(q), t, lookahead, gain))
        self.c.q = np.asarray(q)
        return True

    def servoStop(self, a):
        self.c.calls.append(("servoStop", a))

    def stopJ(self, a):
        self.c.calls.append(("stopJ", a))

    def disconnect(self):
        self.c.calls.append(("disconnect",))


class FakeReceive:
    def __init__(self, ctl: FakeController):
        self.c = ctl

    def getActualQ(self):
        return list(self.c.q)

    def getTimestamp(self):
        return self.c.cycle * self.c.step_time

    def isConnected(self):
        return True

    def reconnect(self):
        return True

    def isProtectiveStopped(self):
        return self.c.protective_at is not None and self.c.cycle >= self.c.protective_at

    def isEmergencyStopped(self):
        return False

    def getSafetyMode(self):
        return 3 if self.isProtectiveStopped() else self.c.safety_mode

    def disconnect(self):
        pass


def make_arm(step_time=0.008, safety=None):
    ctl = FakeController(step_time)
    arm = URRtdeArm("192.0.2.10", safety=safety, control_factory=lambda h, f: FakeControl(ctl),
                    receive_factory=lambda h, f: FakeReceive(ctl))
    return arm, ctl


def servo_calls(ctl):
    return [c for c in ctl.calls if c[0] == "servoJ"]


def small_move(dq=0.2):
    goal = HOME.copy()
    goal[0] += dq
    return plan_trajectory([HOME, goal], RobotConfig(), dt=0.008)


@pytest.mark.parametrize("step_time", [0.008, 0.002])
def test_streams_servoj_at_the_controller_rate(step_time):
    arm, ctl = make_arm(step_time)
    traj = small_move()
    with arm:
        assert arm.period_s == step_time
        assert arm.execute(traj)
    calls = servo_calls(ctl)
    assert len(calls) == int(np.ceil(traj.duration / step_time)) + 1
    assert all(c[2] == step_time for c in calls)  # servoJ time = one control period
    assert np.allclose(calls[-1][1], traj.positions[-1])
    assert np.allclose(arm.joint_positions() if arm.is_connected else ctl.q, traj.positions[-1])
    assert ("servoStop", arm.stop_deceleration) in ctl.calls
    # every cycle is paced by waitPeriod
    assert sum(c[0] == "waitPeriod" for c in ctl.calls) == len(calls)


def test_protective_stop_mid_motion_stops_and_raises():
    arm, ctl = make_arm()
    ctl.protective_at = 20
    with arm:
        with pytest.raises(SafetyStop, match="protective stop"):
            arm.execute(small_move())
    assert len(servo_calls(ctl)) == 19
    assert ctl.calls[-1][0] in ("servoStop", "disconnect")
    assert any(c[0] == "servoStop" for c in ctl.calls)


def test_connect_refuses_a_robot_in_emergency_stop():
    arm, ctl = make_arm()
    ctl.safety_mode = 7
    with pytest.raises(SafetyStop, match="robot emergency stop"):
        arm.connect()


def test_ctrl_c_stops_within_one_control_cycle():
    arm, ctl = make_arm()
    interrupt_at = 10
    fired = []

    def on_step(t):
        if len(servo_calls(ctl)) == interrupt_at and not fired:
            fired.append(t)
            os.kill(os.getpid(), signal.SIGINT)  # the handler runs right here, in the main thread

    with arm, InterruptGuard(arm) as guard:
        ok = arm.execute(small_move(0.5), on_step=on_step)
    assert not ok and guard.interrupted
    assert len(servo_calls(ctl)) == interrupt_at  # no set-point after the interrupt
    kinds = [c[0] for c in ctl.calls]
    i_stop = kinds.index("stopJ")
    assert kinds[:i_stop].count("servoJ") == interrupt_at
    assert "Ctrl-C" in arm.last_stop_reason
    assert signal.getsignal(signal.SIGINT) is not guard._handler  # handler restored


def test_safety_violation_sends_nothing():
    model = RobotModel()
    limits = SafetyLimits(SafetyConfig(max_joint_velocity_rad_s=(0.2,) * 6), model)
    arm, ctl = make_arm(safety=limits)
    with arm:
        with pytest.raises(SafetyViolation, match="joint_velocity") as exc:
            arm.execute(small_move(0.5))  # Ruckig at 0.25 x 3.15 rad/s exceeds 0.2 rad/s
    assert exc.value.sample_index is not None and exc.value.value > 0.2
    assert not servo_calls(ctl)


def test_lost_connection_is_reconnected_between_cycles():
    arm, ctl = make_arm()
    ctl.drop_connection_at = 5
    with arm:
        assert arm.execute(small_move())
    assert ("reconnect",) in ctl.calls
    assert len(servo_calls(ctl)) == len(resample(small_move(), 0.008).times)


def test_not_connected_and_bad_parameters():
    arm, _ = make_arm()
    with pytest.raises(DeviceError, match="not connected"):
        arm.joint_positions()
    with pytest.raises(ValueError, match="lookahead"):
        URRtdeArm("h", lookahead_time_s=0.5)
