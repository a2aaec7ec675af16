"""MapperService: concurrency with a slow segmenter, prompt stop, bad input, crash surfacing."""

import functools
import time

import numpy as np
import pytest

from roboseg.camera.intrinsics import D435I_COLOR_640x480
from roboseg.errors import MapperError
from roboseg.mapping.config import MapperConfig
from roboseg.mapping.service import MapperService
from roboseg.mapping.synthetic import mug_scene, orbit_poses, render_scan
from roboseg.perception.segmenter import PartMask, Segmenter
from roboseg.perception.sim_segmenter import SimSegmenter, SimSegmenterConfig

INTR = D435I_COLOR_640x480.scaled(0.25)
PROMPTS = ["mug body", "mug handle"]


@functools.lru_cache(maxsize=None)
def _frames(n=30):
    scene = mug_scene()
    return scene, render_scan(scene, orbit_poses(n, radius_m=0.35), INTR, rng=np.random.default_rng(0))


def _cfg(**kw):
    base = {"voting": {"pixel_stride": 1}, "keyframes": {"interval_frames": 3, "queue_size": 2}}
    base.update(kw)
    return MapperConfig.model_validate(base)


class SleepySegmenter(Segmenter):
    """Ground truth after a fixed delay per call (a slow model)."""

    name = "sleepy"
    simulated = True

    def __init__(self, delay_s: float, part_names):
        self.delay_s = delay_s
        self.inner = SimSegmenter(SimSegmenterConfig(boundary_jitter_px=0, miss_rate=0, split_rate=0,
                                                     confusion_rate=0, spurious_rate=0, shift_px=0),
                                  part_names=part_names)
        self.calls = 0

    def segment(self, image_rgb, prompts):
        self.calls += 1
        time.sleep(self.delay_s)
        return self.inner.segment(image_rgb, prompts)


def test_slow_segmenter_every_frame_fused_keyframes_dropped_stop_prompt():
    scene, frames = _frames()
    seg = SleepySegmenter(0.5, scene.part_names)
    svc = MapperService(_cfg(), segmenter=seg, prompts=PROMPTS).start()
    t0 = time.perf_counter()
    for f in frames:
        svc.submit(f)
        time.sleep(1 / 60)  # a camera at 60 Hz: the geometry stream keeps up, the segmenter cannot
    # The geometry stream is done long before the semantic one: wait for geometry only.
    deadline = time.perf_counter() + 20
    while svc.status().frames_fused < len(frames) and time.perf_counter() < deadline:
        time.sleep(0.02)
    geometry_s = time.perf_counter() - t0
    st = svc.status()
    assert st.frames_fused == len(frames) and st.frames_dropped == 0
    assert geometry_s < 0.5 * seg.calls + 5  # not paced by the segmenter
    assert st.keyframes_selected >= len(frames) // 3  # every 3rd frame, more by motion
    assert st.keyframes_dropped > 0
    t = time.perf_counter()
    final = svc.stop()
    assert time.perf_counter() - t < 1.5
    assert final.keyframes_selected == (final.keyframes_done + final.keyframes_dropped + final.keyframes_failed
                                        + final.keyframes_queued + final.keyframes_in_flight)
    assert not final.running and final.last_error is None


class HangingSegmenter(Segmenter):
    name = "hangs"

    def segment(self, image_rgb, prompts):
        time.sleep(30)
        return []


def test_stop_returns_even_if_segmenter_hangs():
    _, frames = _frames()
    svc = MapperService(_cfg(stop_timeout_s=0.3), segmenter=HangingSegmenter(), prompts=PROMPTS).start()
    for f in frames[:5]:
        svc.submit(f)
    time.sleep(0.3)
    t = time.perf_counter()
    st = svc.stop()
    assert time.perf_counter() - t < 1.5
    assert "did not stop" in (st.last_warning or "")


class FaultySegmenter(Segmenter):
    """Raises on one call, returns a wrong-size mask and an unknown label on others, else ground truth."""

    name = "faulty"
    simulated = True

    def __init__(self, part_names):
        self.inner = SimSegmenter(SimSegmenterConfig(boundary_jitter_px=0, miss_rate=0, split_rate=0,
                                                     confusion_rate=0, spurious_rate=0, shift_px=0),
                                  part_names=part_names)
        self.calls = 0

    def segment(self, image_rgb, prompts):
        self.calls += 1
        if self.calls == 2:
            raise RuntimeError("CUDA out of memory (simulated)")
        masks = self.inner.segment(image_rgb, prompts)
        if self.calls == 3:
            masks.append(PartMask(np.ones((7, 9), bool), "mug body", 0.9))
            masks.append(PartMask(np.ones(image_rgb.shape[:2], bool), "teapot lid", 0.9))
        return masks


def test_bad_input_is_skipped_and_counted():
    scene, frames = _frames()
    seg = FaultySegmenter(scene.part_names)
    svc = MapperService(_cfg(keyframes={"interval_frames": 3, "queue_size": 50}), segmenter=seg,
                        prompts=PROMPTS).start()
    empty = frames[5]
    bad = [
        type(empty)(empty.colour, np.zeros_like(empty.depth), empty.intrinsics, 100.0, empty.joint_positions,
                    empty.T_base_cam, index=900),                                        # empty depth
        type(empty)(empty.colour, np.full_like(empty.depth, np.nan), empty.intrinsics, 100.1,
                    empty.joint_positions, empty.T_base_cam, index=901),                 # all-invalid depth
    ]
    for f in frames[:20]:
        svc.submit(f)
    for f in bad:  # arrive late but in order: skipped for their depth
        svc.submit(f)
    svc.submit(frames[3])  # out of order
    assert svc.flush(30)
    st = svc.status()
    assert st.frames_fused == 20 and st.frames_skipped == 3
    assert st.keyframes_failed == 1
    assert st.masks_skipped >= 2
    assert st.last_error is None and not st.failed
    m = svc.snapshot()
    svc.stop()
    assert sorted(i.part for i in m.instances.values()) == ["mug body", "mug handle"]
    above = m.points[:, 2] > 0.004  # the object, not the table
    assert np.count_nonzero(m.instance_ids[above] >= 0) > 0.8 * np.count_nonzero(above)


def test_stream_crash_surfaces_with_traceback():
    scene, frames = _frames()
    svc = MapperService(_cfg(), segmenter=SimSegmenter(part_names=scene.part_names), prompts=PROMPTS)

    def broken(*a, **k):
        raise ZeroDivisionError("bug in integration")

    svc.tsdf.integrate = broken
    svc.start()
    svc.submit(frames[0])
    deadline = time.time() + 5
    while not svc.status().failed and time.time() < deadline:
        time.sleep(0.01)
    st = svc.status()
    assert st.failed and "geometry stream crashed" in st.last_error and "Traceback" in st.last_error
    with pytest.raises(MapperError, match="bug in integration"):
        svc.submit(frames[1])
    with pytest.raises(MapperError, match="Traceback"):
        svc.flush(1)
    t = time.perf_counter()
    svc.stop()
    assert time.perf_counter() - t < 1.0


def test_misuse_is_a_clear_error():
    _, frames = _frames()
    with pytest.raises(ValueError, match="prompts"):
        MapperService(_cfg(), segmenter=HangingSegmenter(), prompts=[])
    svc = MapperService(_cfg(), segmenter=HangingSegmenter(), prompts=PROMPTS)
    with pytest.raises(MapperError, match="start"):
        svc.submit(frames[0])


def test_feed_from_a_recorded_camera(tmp_path):
    from roboseg.scan.recording import RecordedCamera, ScanRecorder

    scene, frames = _frames()
    with ScanRecorder(tmp_path, INTR, {"part_names": scene.part_names, "source": "sim"}) as rec:
        for f in frames[:12]:
            rec.write(f)
    cam = RecordedCamera(tmp_path)
    cam.connect()
    seg = SimSegmenter(part_names=scene.part_names)
    with MapperService(_cfg(), segmenter=seg, prompts=PROMPTS) as svc:
        assert svc.feed(cam, realtime=True) == 12  # paced by the recorded timestamps (30 Hz)
        assert svc.flush(20)
        st = svc.status()
    assert st.frames_fused == 12 and st.keyframes_done >= 4 and st.last_error is None
