"""Simulated scans: every part is seen, the same seed gives the same scan, recordings replay."""

import numpy as np
import pytest

from roboseg.objects import get_object, list_objects
from roboseg.scan.config import ScanConfig
from roboseg.scan.recording import RecordedCamera
from roboseg.sim.config import SimConfig
from roboseg.sim.scan import run_sim_scan

# Default viewpoints, but few frames and small renders to keep the suite fast.
FAST_SIM = SimConfig(render_scale=0.25)
FAST_FPS = 2.0


@pytest.mark.slow
@pytest.mark.parametrize("name", list_objects())
def test_every_part_is_visible_in_a_default_scan(name):
    spec = get_object(name)
    res = run_sim_scan(spec, seed=0, sim=FAST_SIM, scan=ScanConfig(fps=FAST_FPS), keep_frames=True)
    assert res.stats.completed
    assert len(res.plan.views) >= 0.9 * ScanConfig().n_views
    pixels = np.zeros(len(spec.parts), int)
    for f in res.frames:
        for i in range(len(spec.parts)):
            pixels[i] += int(np.count_nonzero(f.labels == i))
    unseen = [spec.parts[i].name for i in np.flatnonzero(pixels < 20)]
    assert not unseen, f"{name}: parts never (or barely) visible in the scan: {unseen}"


def test_same_seed_same_scan_and_recording_replays(tmp_path):
    spec = get_object("mug")
    scan = ScanConfig(n_views=3, fps=4.0)
    a = run_sim_scan(spec, seed=5, sim=FAST_SIM, scan=scan, keep_frames=True, record_to=tmp_path / "a")
    b = run_sim_scan(spec, seed=5, sim=FAST_SIM, scan=scan, keep_frames=True)
    c = run_sim_scan(spec, seed=6, sim=FAST_SIM, scan=scan, keep_frames=True)
    assert len(a.frames) == len(b.frames) > 10
    for fa, fb in zip(a.frames, b.frames):
        np.testing.assert_array_equal(fa.depth, fb.depth)
        np.testing.assert_array_equal(fa.colour, fb.colour)
        np.testing.assert_allclose(fa.T_base_cam.matrix, fb.T_base_cam.matrix)
    assert not np.allclose(a.T_base_obj.matrix, c.T_base_obj.matrix)  # another seed, another placement
    # kinematic pose = true pose up to the configured calibration error (1.5 mm, 0.3 deg by default)
    for f in a.frames:
        dt, dr = f.T_base_cam.distance(f.T_base_cam_true)
        assert dt < 0.004 and dr < np.radians(0.6)
    cam = RecordedCamera(tmp_path / "a")
    assert len(cam) == len(a.frames)
    assert cam.meta["object"] == "mug" and cam.meta["seed"] == 5
    replay = cam.load(len(cam) // 2)
    orig = a.frames[len(cam) // 2]
    assert np.abs(replay.depth - orig.depth).max() < 1e-4
    np.testing.assert_array_equal(replay.labels, orig.labels)
    assert (tmp_path / "a" / "gt_surface.ply").exists()
