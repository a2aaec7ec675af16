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


def test_simulated_segmenter_answers_under_the_discovered_names():
    from roboseg.objects import get_object
    from roboseg.perception.discovery import Discovery
    from roboseg.runtime.backends import sim_part_names
    from roboseg.runtime.context import RunRequest
    from roboseg.runtime.results import judge_parts

    mug = get_object("mug")
    d = Discovery("mug", ["body of the mug", "handle on the mug"],
                  ground_truth={"body of the mug": "mug body", "handle on the mug": "mug handle"})
    assert sim_part_names(mug, d) == ["body of the mug", "handle on the mug"]  # label-index order kept
    assert sim_part_names(mug, None) == ["mug body", "mug handle"]
    # part success is judged on the library part the rephrased target stands for, or on the plan's target
    assert judge_parts(RunRequest("t", "mug"), ["handle on the mug"], d) == ["mug handle"]
    assert judge_parts(RunRequest("t", "mug", judge_parts=["mug body"]), ["handle on the mug"], d) == ["mug body"]
