"""Map folder format: write_map / load_map round trip and clear errors on bad folders."""

import json

import numpy as np
import pytest

from roboseg.errors import MapLoadError
from roboseg.mapping.io import InstanceInfo, MapData, load_map, write_map


def _map(n=200, seed=0):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-0.1, 0.1, (n, 3)) + [0.45, 0.1, 0.05]
    pts[:20, 2] = 0.001  # on the table top
    ids = rng.integers(-1, 3, n).astype(np.int32)
    inst = {0: InstanceInfo(0, "pot body", 50, 80), 1: InstanceInfo(1, "pot handle", 9, 30),
            2: InstanceInfo(2, "pot handle", 8, 25)}
    return MapData(pts, rng.integers(0, 255, (n, 3)).astype(np.uint8), ids, inst, {"pose_source": "kinematic"})


def test_round_trip(tmp_path):
    data = _map()
    paths = write_map(tmp_path, data)
    assert set(paths) == {"cloud", "instance_cloud", "instances"}
    back = load_map(tmp_path)
    np.testing.assert_allclose(back.points, data.points)
    np.testing.assert_array_equal(back.colours, data.colours)
    np.testing.assert_array_equal(back.instance_ids, data.instance_ids)
    assert back.instances == data.instances
    assert back.instances_of("pot handle") == [1, 2]
    assert back.meta["pose_source"] == "kinematic"
    inst = load_map(tmp_path, instance_cloud=True)
    expected = data.labelled_mask & (data.points[:, 2] > 0.004)
    assert len(inst) == int(expected.sum())
    assert (inst.instance_ids >= 0).all() and (inst.points[:, 2] > 0.004).all()


def test_empty_map_round_trip(tmp_path):
    write_map(tmp_path, MapData(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), {}))
    assert len(load_map(tmp_path)) == 0


def test_bad_folders(tmp_path):
    with pytest.raises(MapLoadError, match="not a folder"):
        load_map(tmp_path / "nope")
    with pytest.raises(MapLoadError, match="missing cloud.ply"):
        load_map(tmp_path)
    data = _map()
    write_map(tmp_path, data)
    table = json.loads((tmp_path / "instances.json").read_text())
    table["instances"] = table["instances"][:1]
    (tmp_path / "instances.json").write_text(json.dumps(table))
    with pytest.raises(MapLoadError, match="missing from instances.json"):
        load_map(tmp_path)


def test_writer_rejects_unknown_ids(tmp_path):
    data = _map()
    data.instances.pop(2)
    with pytest.raises(ValueError, match="missing from the instance table"):
        write_map(tmp_path, data)
