"""``roboseg map --recording``: replay a (small, synthetic) recording, export the map, write metrics.json."""

import json

import numpy as np

from roboseg.camera.intrinsics import D435I_COLOR_640x480
from roboseg.mapping.io import load_map
from roboseg.mapping.synthetic import mug_scene, orbit_poses, render_scan
from roboseg.scan.recording import ScanRecorder
from roboseg.sim.snapshot import write_gt_surface_ply
from roboseg_app.cli import main


def _recording(path):
    scene = mug_scene()
    intr = D435I_COLOR_640x480.scaled(0.25)
    frames = render_scan(scene, orbit_poses(30, radius_m=0.35), intr, rng=np.random.default_rng(0))
    with ScanRecorder(path, intr, {"object": "mug", "seed": 0, "source": "sim", "simulated": True,
                                   "part_names": scene.part_names}) as rec:
        for f in frames:
            rec.write(f)
    pts, idx = scene.sample_surface(20000, np.random.default_rng(1))
    write_gt_surface_ply(path / "gt_surface.ply", pts, idx)


def test_map_recording_writes_map_and_metrics(tmp_path, capsys):
    rec, out = tmp_path / "rec", tmp_path / "map"
    _recording(rec)
    rc = main(["--set", "mapper.tsdf.integration_scale=1.0", "--set", "mapper.voting.pixel_stride=1",
               "--set", "mapper.keyframes.interval_frames=3",
               "map", "--recording", str(rec), "--out", str(out), "--pose-source", "kinematic"])
    assert rc == 0
    for name in ("cloud.ply", "instance_cloud.ply", "instances.json", "map.png", "gt_surface.ply", "meta.json",
                 "metrics.json"):
        assert (out / name).exists(), name
    m = json.loads((out / "metrics.json").read_text())
    for key in ("miou", "iou_per_part", "coverage_miou", "accuracy_mm", "completeness_mm", "chamfer_mm", "f1_5mm",
                "f1_10mm", "pose_source", "status"):
        assert key in m
    assert m["pose_source"] == "kinematic" and m["status"]["frames_fused"] == 30
    assert m["miou"] > 0.8 and m["f1_5mm"] > 0.9
    data = load_map(out)
    assert sorted(i.part for i in data.instances.values()) == ["mug body", "mug handle"]
    assert "mIoU" in capsys.readouterr().out


def test_map_needs_an_object_or_recording(tmp_path, capsys):
    assert main(["map", "--out", str(tmp_path / "x")]) == 2
    assert "--object" in capsys.readouterr().err
