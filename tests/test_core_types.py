import numpy as np
import pytest

from roboseg.camera.frame import RGBDFrame
from roboseg.camera.intrinsics import D435I_COLOR_640x480, CameraIntrinsics
from roboseg.errors import FrameMismatchError
from roboseg.geometry.transforms import Transform, look_at, rotation_angle


def _random_T(rng, parent, child):
    return Transform.from_rotvec(rng.normal(size=3), rng.normal(size=3), parent, child)


def test_compose_inverse_and_frames():
    rng = np.random.default_rng(0)
    T_ab = _random_T(rng, "a", "b")
    T_bc = _random_T(rng, "b", "c")
    T_ac = T_ab @ T_bc
    assert (T_ac.parent, T_ac.child) == ("a", "c")
    p_c = rng.normal(size=(5, 3))
    np.testing.assert_allclose(T_ac.apply(p_c), T_ab.apply(T_bc.apply(p_c)), atol=1e-12)
    ident = T_ac @ T_ac.inverse()
    np.testing.assert_allclose(ident.matrix, np.eye(4), atol=1e-12)
    assert ident.parent == ident.child == "a"
    with pytest.raises(FrameMismatchError):
        _ = T_ab @ T_ab


def test_serialisation_round_trip():
    T = Transform.from_xyz_rpy([0.1, -0.2, 0.3], [0.1, 0.2, -0.3], "base", "cam")
    assert Transform.from_dict(T.to_dict()) == T
    np.testing.assert_allclose(Transform.from_xyz_quat(T.translation, T.quat_wxyz(), "base", "cam").matrix, T.matrix,
                               atol=1e-12)
    np.testing.assert_allclose(T.rpy(), [0.1, 0.2, -0.3], atol=1e-12)


def test_look_at_points_optical_axis_at_target():
    eye, target = np.array([0.5, 0.3, 0.4]), np.array([0.45, 0.1, 0.05])
    T = look_at(eye, target)
    z = T.rotation[:, 2]
    np.testing.assert_allclose(z, (target - eye) / np.linalg.norm(target - eye), atol=1e-12)
    assert abs(np.linalg.det(T.rotation) - 1.0) < 1e-12
    assert T.rotation[2, 1] < 0  # image y (down) points down in the world
    assert rotation_angle(T.rotation @ T.rotation.T) < 1e-9


def test_intrinsics_project_backproject_round_trip():
    K = D435I_COLOR_640x480
    depth = np.full((K.height, K.width), 0.5, np.float32)
    depth[:10] = 0.0
    pts, pix = K.backproject(depth)
    assert len(pts) == K.width * (K.height - 10)
    uv, ok = K.project(pts)
    assert ok.all()
    np.testing.assert_allclose(uv[:, 0], pix[:, 1], atol=1e-9)
    np.testing.assert_allclose(uv[:, 1], pix[:, 0], atol=1e-9)
    half = K.scaled(0.5)
    assert (half.width, half.height) == (320, 240) and abs(half.fx - 307.5) < 1e-9
    assert 42.0 < K.fovy_deg < 43.0  # D435i colour: ~42.5 deg vertical
    with pytest.raises(ValueError):
        CameraIntrinsics(0, 480, 615, 615, 320, 240)


def test_frame_validates_shapes():
    K = CameraIntrinsics(8, 6, 5.0, 5.0, 3.5, 2.5)
    ok = RGBDFrame(np.zeros((6, 8, 3), np.uint8), np.zeros((6, 8), np.float64), K, 0.0, np.zeros(6),
                   Transform.identity("base", "cam"))
    assert ok.depth.dtype == np.float32 and ok.valid_depth_fraction == 0.0
    with pytest.raises(ValueError, match="colour"):
        RGBDFrame(np.zeros((6, 8), np.uint8), np.zeros((6, 8), np.float32), K, 0.0, np.zeros(6),
                  Transform.identity("base", "cam"))
