"""Run report page and trial chart: what a reader sees for success, failure and interruption."""

from __future__ import annotations

import numpy as np

from roboseg.perception.segmenter import PartMask
from roboseg.runtime.trials import ConditionRow
from roboseg_app.report.run_report import mask_overlay, part_colours, render_html
from roboseg_app.report.trials_report import draw_chart


def _result(**kw) -> dict:
    base = {"status": "failure", "success": False, "physical_success": False, "part_success": False,
            "failure_reason": "coverage: target part 'mug handle' has 0 labelled map points (need 150)",
            "task": "lift the mug by its handle", "object": "mug", "seed": 3, "profile": "sim", "simulated": True,
            "target_parts": ["mug handle"], "judge_parts": ["mug handle"], "selected_grasp": None, "attempts": [],
            "n_attempts": 0, "timings_s": {"scan": 12.0, "mapping": 3.0, "total": 16.0},
            "discovery": {"object": "mug", "parts": ["mug body", "mug handle"], "backend": "sim", "simulated": True,
                          "fallback_used": True, "reason": "garbage-vlm discoverer failed 3 time(s)"},
            "discovery_failures": ["unusable discovery answer: no JSON object in the answer"],
            "resolution": {"parts": ["mug handle"], "reason": "explicit mention", "resolver": "offline",
                           "method": "explicit"},
            "coverage": {"mug handle": 0}, "scans": [
                {"kind": "scan", "part": None, "views": 8, "frames": 120, "duration_s": 8.1, "wall_s": 9.0},
                {"kind": "rescan", "part": "mug handle", "views": 3, "frames": 40, "duration_s": 3.0, "wall_s": 4.0}],
            "backends": {"discoverer": "garbage-vlm", "segmenter": "sim"}, "grasp_rounds": 0}
    base.update(kw)
    return base


def test_failure_page_says_why_and_what_is_missing(tmp_path):
    page = render_html(_result(), {"parts": ["mug body", "mug handle"]}, [], tmp_path)
    assert "<b>FAILURE</b>" in page and "has 0 labelled map points (need 150)" in page
    assert "fallback used: garbage-vlm discoverer failed 3 time(s)" in page
    assert "failed attempt: unusable discovery answer" in page
    assert "(first_frame.png was not produced)" in page  # a missing picture is said, not a broken image
    assert "no keyframe was segmented" in page and "<td>rescan</td><td>mug handle</td><td>3</td>" in page
    assert "Simulated run in the MuJoCo digital twin" in page


def test_success_page_shows_the_grasp_and_attempts(tmp_path):
    (tmp_path / "first_frame.png").write_bytes(b"\x89PNG")
    attempts = [{"round": 1, "rank": 0, "index": 12, "part": "mug handle", "score": 0.61, "outcome": "plan_failed",
                 "reason": "grasp motion failed at grasp IK: unreachable", "planning_s": 0.1, "execution_s": 0.0},
                {"round": 1, "rank": 1, "index": 15, "part": "mug handle", "score": 0.55, "outcome": "lifted",
                 "reason": "lifted and held", "planning_s": 0.2, "execution_s": 9.5}]
    r = _result(status="success", success=True, physical_success=True, part_success=True, failure_reason=None,
                attempts=attempts, n_attempts=2, selected_grasp={"part": "mug handle", "score": 0.55, "rank": 1,
                                                                "round": 1, "proposer": "antipodal", "width_m": 0.03},
                verification={"reason": "lifted and held", "object_rise_m": 0.099, "lift_height_m": 0.1,
                              "touched_parts": {"left": [1], "right": [1]}})
    page = render_html(r, {"parts": ["mug body", "mug handle"]}, [], tmp_path)
    assert "SUCCESS: the object was lifted by the requested part" in page
    assert '<img class="view" src="first_frame.png"' in page
    assert "mug handle (score 0.55, antipodal, rank 1 of round 1, width 30 mm)" in page
    assert "<td class='bad'>plan_failed</td>" in page and "<td class='ok'>lifted</td>" in page
    assert "object rose 99 mm of 100 mm" in page


def test_keyframe_overlay_tints_masks_and_adds_a_legend():
    img = np.full((120, 160, 3), 100, np.uint8)
    m = np.zeros((120, 160), bool)
    m[40:80, 50:90] = True
    colours = part_colours(["mug body", "mug handle"])
    out = mask_overlay(img, [PartMask(m, "mug handle", 0.9)], colours, "keyframe 0")
    assert out.shape[1] == 320 and out.shape[0] > 240  # enlarged to a legible width, legend strip below
    inside, outside = out[2 * 60, 2 * 70].astype(int), out[10, 10].astype(int)
    assert np.abs(inside - np.array(colours["mug handle"])).sum() < np.abs(outside - np.array(colours["mug handle"])).sum()
    assert (out[2 * 120:] < 255).any()  # the legend has text


def test_trial_chart_is_written(tmp_path):
    rows = [ConditionRow(0, "mug: lift the mug by its handle", 3, 0, 3, 2, 2),
            ConditionRow(1, "watering can: pour water", 3, 1, 1, 1, 1)]
    p = draw_chart(tmp_path / "summary.png", rows, "2 conditions")
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
