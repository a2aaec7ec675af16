"""The command line: clear one-line errors (exit 2) for bad input, JSON where promised."""

import json

import numpy as np

from roboseg_app.cli import main


def test_robot_fk_prints_tool0_pose(capsys):
    assert main(["robot", "fk", "--q", "0,0,0,0,0,0"]) == 0
    out = json.loads(capsys.readouterr().out)
    T = np.array(out["matrix"])
    assert T.shape == (4, 4)
    # UR5 at zero: tool0 at x = a2 + a3, y = -(d4 + d6), z = d1 - d5 (UR's DH table)
    np.testing.assert_allclose(T[:3, 3], [-0.81725, -0.19145, 0.089159 - 0.09465], atol=1e-6)


def test_bad_joint_vector_is_a_clear_error(capsys):
    assert main(["robot", "fk", "--q", "0,0,zero"]) == 2
    assert "--q" in capsys.readouterr().err


def test_unknown_object_names_the_valid_ones(capsys, tmp_path):
    assert main(["sim", "snapshot", "--object", "spoon", "--seed", "0", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "spoon" in err and "mug" in err and "hammer" in err


def test_unreadable_mesh_is_a_clear_error(capsys, tmp_path):
    bad = tmp_path / "thing.glb"
    bad.write_bytes(b"not a mesh at all")
    assert main(["sim", "snapshot", "--object-file", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "thing.glb" in capsys.readouterr().err


def test_bad_config_value_names_the_key(capsys, tmp_path):
    assert main(["robot", "fk", "--q", "0,0,0,0,0,0", "--set", "robot.speed_scale=-1"]) == 2
    assert "robot.speed_scale" in capsys.readouterr().err
    assert main(["sim", "scan", "--object", "mug", "--out", str(tmp_path), "--views", "1"]) == 2
    assert "scan.n_views" in capsys.readouterr().err
