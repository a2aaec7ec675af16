"""Execution helpers without the twin: hold set-points and the optional wrist-depth check."""

from __future__ import annotations

import numpy as np
import pytest

from roboseg.camera.frame import RGBDFrame
from roboseg.camera.intrinsics import D435I_COLOR_640x480
from roboseg.geometry.transforms import Transform
from roboseg.motion.execution import hold_trajectory, wrist_depth_check

INTR = D435I_COLOR_640x480


class StubCamera:
    def __init__(self, depth_m: float):
        self.depth_m = depth_m

    def read(self, timeout_s: float = 1.0):
        depth = np.full((INTR.height, INTR.width), self.depth_m, np.float32)
        return RGBDFrame(np.zeros((INTR.height, INTR.width, 3), np.uint8), depth, INTR, 0.0, np.zeros(6),
                         Transform.identity("base", "cam"))


REGION = (np.array([-0.02, -0.011, -0.042]), np.array([0.02, 0.011, 0.018]))


def test_depth_check_sees_an_object_between_the_fingers():
    # closing region 0.40 m in front of the camera (centre at TCP z = -0.012)
    T_cam_tcp = Transform.from_rt(np.eye(3), (0.0, 0.0, 0.412), "cam", "tcp")
    assert wrist_depth_check(StubCamera(0.40), T_cam_tcp, REGION)() is True
    assert wrist_depth_check(StubCamera(0.80), T_cam_tcp, REGION)() is False  # sees the table behind: empty


def test_depth_check_cannot_tell_out_of_view_or_too_close():
    behind = Transform.from_rt(np.eye(3), (0.0, 0.0, -0.3), "cam", "tcp")
    assert wrist_depth_check(StubCamera(0.4), behind, REGION)() is None
    aside = Transform.from_rt(np.eye(3), (1.0, 0.0, 0.3), "cam", "tcp")
    assert wrist_depth_check(StubCamera(0.4), aside, REGION)() is None
    near = Transform.from_rt(np.eye(3), (0.0, 0.0, 0.15), "cam", "tcp")
    assert wrist_depth_check(StubCamera(0.0), near, REGION)() is None  # no valid depth that close


def test_hold_trajectory_is_a_constant_set_point():
    q = np.arange(6) * 0.1
    tr = hold_trajectory(q, 1.0, 0.008)
    assert tr.duration == pytest.approx(1.0) and np.allclose(tr.positions, q) and np.allclose(tr.velocities, 0)
    assert np.all(np.diff(tr.times) > 0)
