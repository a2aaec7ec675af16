import numpy as np
import pytest

from roboseg.camera.frame import RGBDFrame
from roboseg.camera.intrinsics import CameraIntrinsics
from roboseg.errors import RecordingError
from roboseg.geometry.transforms import Transform
from roboseg.scan.recording import RecordedCamera, ScanRecorder


def _frame(i, rng, K):
    depth = rng.uniform(0.2, 1.0, (K.height, K.width)).astype(np.float32)
    depth[0, :5] = 0.0
    labels = rng.integers(-1, 3, (K.height, K.width)).astype(np.int32)
    return RGBDFrame(rng.integers(0, 255, (K.height, K.width, 3), dtype=np.uint8), depth, K, i / 30.0,
                     rng.normal(size=6), Transform.from_rotvec(rng.normal(size=3), rng.normal(size=3), "base", "cam"),
                     index=i, labels=labels,
                     T_base_cam_true=Transform.from_rotvec(rng.normal(size=3), [0, 0, 1], "base", "cam"))


def test_record_and_replay_round_trip(tmp_path):
    K = CameraIntrinsics(32, 24, 30.0, 30.0, 15.5, 11.5)
    rng = np.random.default_rng(0)
    frames = [_frame(i, rng, K) for i in range(3)]
    with ScanRecorder(tmp_path, K, {"object": "test", "source": "sim"}) as rec:
        for f in frames:
            rec.write(f)
    cam = RecordedCamera(tmp_path)
    assert len(cam) == 3 and cam.intrinsics == K and cam.is_simulated
    with cam:
        replayed = list(cam.frames())
    for a, b in zip(frames, replayed):
        np.testing.assert_array_equal(a.colour, b.colour)
        assert np.abs(a.depth - b.depth).max() <= 0.5e-4 + 1e-7  # 0.1 mm storage unit
        assert (b.depth[0, :5] == 0).all()
        np.testing.assert_array_equal(a.labels, b.labels)
        np.testing.assert_allclose(a.T_base_cam.matrix, b.T_base_cam.matrix)
        np.testing.assert_allclose(a.T_base_cam_true.matrix, b.T_base_cam_true.matrix)
        assert a.timestamp == b.timestamp and a.index == b.index


def test_bad_recordings_raise(tmp_path):
    with pytest.raises(RecordingError, match="not a folder"):
        RecordedCamera(tmp_path / "nope")
    with pytest.raises(RecordingError, match="meta.json"):
        RecordedCamera(tmp_path)
