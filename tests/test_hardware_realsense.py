"""RealSense driver without hardware: frames injected through the SDK's own software_device, and a recording
written by the SDK's recorder from such a device, played back as a Camera."""

from __future__ import annotations

import numpy as np
import pytest

from roboseg.geometry.transforms import Transform
from roboseg.hardware.realsense import JointStateBuffer, RealSenseCamera
from roboseg.errors import DeviceError, RecordingError
from roboseg.robot.model import RobotModel

rs = pytest.importorskip("pyrealsense2")

W, H, FPS = 640, 480, 30
FX_COLOUR, FX_DEPTH = 615.0, 600.0
DEPTH_UNITS = 0.001
T0_MS = 1.7e12  # global-time domain: host epoch milliseconds


def _intr(f: float):
    i = rs.intrinsics()
    i.width, i.height, i.fx, i.fy = W, H, f, f
    i.ppx, i.ppy = (W - 1) / 2, (H - 1) / 2
    i.model = rs.distortion.none
    i.coeffs = [0.0] * 5
    return i


class SoftwareD435:
    """A software_device with a depth and a colour sensor, like a D435i's stereo module and RGB camera."""

    def __init__(self, baseline_to_colour_m: float = 0.015):
        self.dev = rs.software_device()
        self.ds = self.dev.add_sensor("Stereo Module")
        self.cs = self.dev.add_sensor("RGB Camera")
        vs = rs.video_stream()
        vs.type, vs.index, vs.uid, vs.width, vs.height, vs.fps = rs.stream.depth, 0, 0, W, H, FPS
        vs.bpp, vs.fmt, vs.intrinsics = 2, rs.format.z16, _intr(FX_DEPTH)
        self.dprof = self.ds.add_video_stream(vs, True).as_video_stream_profile()
        vc = rs.video_stream()
        vc.type, vc.index, vc.uid, vc.width, vc.height, vc.fps = rs.stream.color, 0, 1, W, H, FPS
        vc.bpp, vc.fmt, vc.intrinsics = 3, rs.format.rgb8, _intr(FX_COLOUR)
        self.cprof = self.cs.add_video_stream(vc, True).as_video_stream_profile()
        self.ds.add_read_only_option(rs.option.depth_units, DEPTH_UNITS)
        ext = rs.extrinsics()
        ext.rotation = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0]
        ext.translation = [baseline_to_colour_m, 0.0, 0.0]
        self.dprof.register_extrinsics_to(self.cprof, ext)
        self.dev.register_info(rs.camera_info.serial_number, "SW-D435I")
        self._keep = []

    def inject(self, k: int, depth_mm: np.ndarray, colour: np.ndarray, t_ms: float) -> None:
        d = np.ascontiguousarray(depth_mm.astype(np.uint16))
        c = np.ascontiguousarray(colour.astype(np.uint8))
        self._keep.append((d, c))
        for sensor, prof, pix, bpp in ((self.ds, self.dprof, d, 2), (self.cs, self.cprof, c, 3)):
            f = rs.software_video_frame()
            f.pixels, f.bpp, f.stride = pix, bpp, bpp * W
            f.timestamp, f.domain, f.frame_number, f.profile = t_ms, rs.timestamp_domain.global_time, k, prof
            if sensor is self.ds:
                f.depth_units = DEPTH_UNITS
            sensor.on_video_frame(f)


def _scene(k: int):
    depth = np.full((H, W), 800 + 10 * k, np.uint16)  # a wall 0.80 m (+1 cm per frame) in front
    colour = np.zeros((H, W, 3), np.uint8)
    colour[..., 0] = 40 + k
    colour[:, W // 2:, 1] = 200
    return depth, colour


def _ramp_buffer(t0_s: float) -> JointStateBuffer:
    """Joint 0 ramps 0.1 rad/s from home at t0; sampled at 125 Hz like a UR CB3."""
    buf = JointStateBuffer()
    home = np.asarray(RobotModel().home_q)
    for i in range(0, 200):
        t = t0_s - 0.2 + i * 0.008
        q = home.copy()
        q[0] += 0.1 * (t - t0_s)
        buf.add(t, q)
    return buf


def test_software_device_frames_are_aligned_timestamped_and_posed():
    sw = SoftwareD435()
    t0 = T0_MS / 1000.0
    buf = _ramp_buffer(t0)
    model = RobotModel()
    cam = RealSenseCamera(device=sw.dev, joint_source=buf, robot_model=model)
    with cam:
        intr = cam.intrinsics
        assert (intr.width, intr.height, intr.fx) == (W, H, FX_COLOUR)  # from the colour stream profile
        assert cam.depth_scale == pytest.approx(DEPTH_UNITS)
        frames = []
        for k in range(3):
            depth, colour = _scene(k)
            sw.inject(k, depth, colour, T0_MS + k * 1000.0 / FPS)
            frames.append(cam.read(timeout_s=2.0))
    for k, fr in enumerate(frames):
        valid = fr.depth[fr.depth > 0]
        # aligned to colour: the same wall depth in metres, and nearly every colour pixel has depth
        assert np.median(valid) == pytest.approx(0.80 + 0.01 * k, abs=1e-3)
        assert valid.size / fr.depth.size > 0.95
        assert fr.colour[0, 0, 0] == 40 + k and fr.colour[0, -1, 1] == 200  # rgb order kept
        t_expected = t0 + k / FPS
        assert fr.timestamp == pytest.approx(t_expected, abs=1e-6)
        assert fr.joint_positions[0] == pytest.approx(model.home_q[0] + 0.1 * (t_expected - t0), abs=1e-6)
        T = model.fk(fr.joint_positions, "cam")
        assert np.allclose(fr.T_base_cam.matrix, T.matrix)
        assert fr.meta["timestamp_domain"] == "global_time"


def test_recording_from_software_device_plays_back_as_camera(tmp_path):
    path = tmp_path / "scan.db3"  # librealsense >= 2.58 records ROS 2 bags (.db3)
    sw = SoftwareD435()
    fixed = Transform.from_xyz_rpy((0.4, 0.0, 0.5), (np.pi, 0.0, 0.0), "base", "cam")
    rec_cam = RealSenseCamera(device=sw.dev, T_base_cam=fixed, record_to=path)
    n = 4
    with rec_cam:
        for k in range(n):
            depth, colour = _scene(k)
            sw.inject(k, depth, colour, T0_MS + k * 1000.0 / FPS)
            assert rec_cam.read(timeout_s=2.0) is not None
    assert path.exists() and path.stat().st_size > 0

    play = RealSenseCamera(recording=path, T_base_cam=fixed)
    with play:
        frames = list(play.frames())
    assert len(frames) == n, f"{len(frames)} frames played back"
    for fr in frames:
        k = int(round(fr.colour[0, 0, 0])) - 40
        assert 0 <= k < n
        assert np.median(fr.depth[fr.depth > 0]) == pytest.approx(0.80 + 0.01 * k, abs=1e-3)
        assert fr.timestamp == pytest.approx(T0_MS / 1000.0 + k / FPS, abs=1e-6)
        assert fr.T_base_cam == fixed


def test_bad_recording_and_pose_errors():
    with pytest.raises(RecordingError, match="expected a RealSense recording"):
        RealSenseCamera(recording="scan.mp4", T_base_cam=Transform.identity("base", "cam"))
    with pytest.raises(RecordingError, match="not found"):
        RealSenseCamera(recording="/nonexistent/scan.bag", T_base_cam=Transform.identity("base", "cam"))
    with pytest.raises(ValueError, match="needs a pose"):
        RealSenseCamera(device=object())


def test_joint_state_buffer_interpolates_and_refuses_outside_history():
    buf = JointStateBuffer()
    buf.add(10.0, np.zeros(6))
    buf.add(10.1, np.ones(6))
    assert np.allclose(buf.at(10.025), 0.25)
    with pytest.raises(DeviceError, match="outside the joint-state history"):
        buf.at(11.0)
    with pytest.raises(ValueError, match="time order"):
        buf.add(9.0, np.zeros(6))
