"""``roboseg run`` input errors and the real-cell profile without a robot: clear messages, complete folders."""

from __future__ import annotations

import json
from pathlib import Path

from roboseg_app.cli import main

REAL = str(Path(__file__).resolve().parents[1] / "roboseg_app" / "profiles" / "real.yaml")


def test_unknown_object_names_the_valid_ones(tmp_path, capsys):
    assert main(["run", "--object", "spoon", "--task", "stir the tea", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "spoon" in err and "mug" in err and "watering_can" in err


def test_a_run_folder_is_never_overwritten(tmp_path, capsys):
    out = tmp_path / "r"
    out.mkdir()
    (out / "result.json").write_text("{}")
    assert main(["run", "--object", "mug", "--task", "lift the mug", "--out", str(out)]) == 2
    assert "already holds a run" in capsys.readouterr().err
    assert (out / "result.json").read_text() == "{}"


def test_blank_task_is_refused(tmp_path, capsys):
    assert main(["run", "--object", "mug", "--task", "  ", "--out", str(tmp_path / "r")]) == 2
    assert "--task needs a sentence" in capsys.readouterr().err


def test_real_profile_without_a_robot_fails_cleanly(tmp_path, capsys):
    out = tmp_path / "real"
    code = main(["--config", REAL, "run", "--object", "mug", "--task", "lift the mug by its handle", "--out",
                 str(out), "--set", "hardware.ur_host=127.0.0.1"])
    assert code == 1
    r = json.loads((out / "result.json").read_text())
    assert r["profile"] == "real" and r["simulated"] is False and r["status"] == "failure"
    assert r["failure_reason"].startswith("preflight (connecting the cell): cannot connect to the UR controller at "
                                          "127.0.0.1")
    assert r["part_success"] is None  # the real cell cannot judge it; the operator does in trials
    for f in ("config.yaml", "log.txt", "ticks.jsonl", "tree.svg", "report.html"):
        assert (out / f).exists(), f
    assert "Traceback" not in capsys.readouterr().err  # a world failure, not a crash
