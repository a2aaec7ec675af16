"""``roboseg grasp`` on a map folder: outputs, task resolution, and clear failures."""

from __future__ import annotations

import json

import numpy as np
import pytest

from roboseg.grasping.synthetic import labelled_object_cloud
from roboseg.mapping.io import MapData, write_map
from roboseg.objects import get_object
from roboseg_app.cli import main


@pytest.fixture(scope="module")
def mug_map(tmp_path_factory):
    d = tmp_path_factory.mktemp("mug_map")
    write_map(d, labelled_object_cloud(get_object("mug"), 12000, np.random.default_rng(0)).to_map_data())
    return d


def test_grasp_command_parts_and_task(mug_map, tmp_path, capsys):
    out = tmp_path / "parts"
    assert main(["grasp", "--map", str(mug_map), "--parts", "mug handle", "--out", str(out)]) == 0
    grasps = json.loads((out / "grasps.json").read_text())
    stats = json.loads((out / "grasp_stats.json").read_text())
    assert (out / "grasps.png").stat().st_size > 10_000
    assert len(grasps) == stats["n_candidates"] >= 20 and stats["coverage"] >= 0.85
    sel = [g for g in grasps if g["selected"]]
    assert len(sel) == 1 and sel[0]["part"] == "mug handle" and stats["selected_part"] == "mug handle"
    assert stats["target_candidates"] == sum(g["part"] == "mug handle" for g in grasps) > 0
    assert stats["top1_part"] == grasps[0]["part"] and grasps[0]["score"] == max(g["score"] for g in grasps)
    T = np.array(sel[0]["T_base_grasp"])
    assert T.shape == (4, 4) and np.allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-9)
    assert {"width_m", "depth_m", "height_m", "score", "part", "selected"} <= set(sel[0])
    out2 = tmp_path / "task"
    assert main(["grasp", "--map", str(mug_map), "--task", "pick up the mug by its handle", "--out", str(out2)]) == 0
    s2 = json.loads((out2 / "grasp_stats.json").read_text())
    assert s2["target_parts"] == ["mug handle"] and s2["selected_part"] == "mug handle"
    assert s2["resolution"]["resolver"] == "offline"


def test_grasp_command_failures(mug_map, tmp_path):
    out = tmp_path / "unknown"
    assert main(["grasp", "--map", str(mug_map), "--parts", "teapot spout", "--out", str(out)]) == 1
    stats = json.loads((out / "grasp_stats.json").read_text())
    assert stats["failure"] == "unknown_target_part" and "teapot spout" in stats["reason"]
    # a map whose points carry no labels
    bare = tmp_path / "bare"
    pts = np.random.default_rng(0).uniform([0.4, 0.0, 0.01], [0.45, 0.05, 0.06], (500, 3))
    write_map(bare, MapData(pts, np.zeros((500, 3), np.uint8), np.full(500, -1, np.int32), {}))
    assert main(["grasp", "--map", str(bare), "--parts", "mug handle", "--out", str(tmp_path / "o")]) == 1
    assert json.loads((tmp_path / "o" / "grasp_stats.json").read_text())["failure"] == "no_labels"
    # a missing map folder is an error naming the path (exit 2), not a traceback
    assert main(["grasp", "--map", str(tmp_path / "nope"), "--parts", "x"]) == 2
