"""``roboseg eval --quick``: the CI plan end to end (one object, tiny renders, every experiment, ~1.5 min).

Checks that every experiment produced numbers, that they are sane (finite, in [0, 1] where they are shares or IoUs,
consistent with each other), that the tables are filled and the report's pictures exist. Not fixed values: those
are the default plan's job (``make eval``).
"""

import json
import math
import re

import pytest

from roboseg_app.cli import main

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval") / "quick"
    rc = main(["eval", "--quick", "--out", str(out)])
    return rc, out, json.loads((out / "eval.json").read_text())


def _unit(x) -> bool:
    return x is not None and math.isfinite(x) and 0.0 <= x <= 1.0


def _pos(x) -> bool:
    return x is not None and math.isfinite(x) and x > 0.0


def test_quick_run_succeeds_and_writes_the_report(quick):
    rc, out, res = quick
    assert rc == 0
    assert not any(r.get("error") for r in res["recordings"])
    html = (out / "report.html").read_text()
    for heading in ("1. Part segmentation", "2. Geometry by pose source", "3. Grasp indexing", "4. Trials",
                    "5. Runtime profile", "6. What the simulated stand-ins mean", "SIMULATED"):
        assert heading in html
    for img in re.findall(r"<img[^>]* src='([^']+)'", html):
        assert (out / img).exists() and (out / img).stat().st_size > 1000, img
    assert len(re.findall(r"<img ", html)) >= 6
    md = (out / "report.md").read_text()
    assert md.count("|---|") >= 10
    for key, t in res["tables"].items():
        assert t["rows"], f"table {key} is empty"
        assert all(len(r) == len(t["columns"]) for r in t["rows"])


def test_segmentation_numbers(quick):
    _, _, res = quick
    plan = res["plan"]["segmentation"]
    rows = res["segmentation"]
    assert {(r["top_k"], r["noise_level"]) for r in rows} == {(k, lv) for k in plan["top_k"]
                                                              for lv in plan["noise_levels"]}
    for r in rows:
        assert _unit(r["miou"]) and _unit(r["coverage_miou"]) and _unit(r["mask_miou"])
        assert all(_unit(v) for v in r["iou_per_part"].values()) and r["keyframes"] > 0
    by = {(r["top_k"], r["noise_level"]): r for r in rows}
    lo, hi = min(plan["noise_levels"]), max(plan["noise_levels"])
    # more segmenter noise, worse masks: the sweep spans something
    assert by[(1, lo)]["mask_miou"] > by[(1, hi)]["mask_miou"]
    assert by[(3, lo)]["miou"] > by[(3, hi)]["miou"]
    # exact masks are nearly exact in the image
    assert by[(1, 0.0)]["mask_miou"] > 0.9


def test_geometry_numbers(quick):
    _, _, res = quick
    rows = res["geometry"]
    srcs = set(res["plan"]["geometry"]["pose_sources"])
    assert {r["pose_source"] for r in rows} == srcs
    assert {r["hand_eye_poses"] for r in rows} == {"recorded", "re-derived"}
    for r in rows:
        assert _pos(r["accuracy_mm"]) and _pos(r["completeness_mm"])
        assert r["chamfer_mm"] == pytest.approx(r["accuracy_mm"] + r["completeness_mm"])
        assert _unit(r["f1_5mm"]) and _unit(r["f1_10mm"]) and r["f1_10mm"] >= r["f1_5mm"]
        assert r["frames_fused"] > 0 and r["keyframes_dropped"] == 0
    kin = {r["hand_eye_mm"]: r for r in rows if r["pose_source"] == "kinematic"}
    # the kinematic pose error is the hand-eye error the poses carry
    for mm, r in kin.items():
        assert r["pose_error"]["mean_translation_mm"] == pytest.approx(mm, abs=0.6)
    for r in rows:
        if r["rederivation_check"]:
            assert r["rederivation_check"]["check_max_translation_m"] < 1e-6


def test_grasp_trials_and_profile_numbers(quick):
    _, _, res = quick
    g = res["grasping"]
    assert g and all(r["candidates"] > 0 and _unit(r["coverage"]) for r in g)
    assert all(isinstance(r["selection_on_target"], bool) and isinstance(r["top1_on_target"], bool) for r in g)
    s = res["summary"]
    assert _unit(s["grasping"]["coverage_overall"]) and _unit(s["grasping"]["selection_on_target"]["rate"])
    tr = res["trials"]
    assert tr["trials"] and tr["rows"] and tr["exit_code"] == 0
    assert all(_unit(s["trials"][k]) for k in ("physical", "part", "both"))
    p = res["profile"]
    for r in p["live"]:
        assert _pos(r["geometry_fps"]) and 0 <= r["frames_dropped"] <= r["frames"]
        assert _pos(r["integration"]["median_ms"]) and r["integration"]["p95_ms"] >= r["integration"]["median_ms"]
        assert _pos(r["memory"]["peak_mib"])
    assert _pos(p["scan_to_grasp"]["total_s"]) and p["scan_to_grasp"]["selected_part"] is not None
    vox = p["voxel_growth"]
    assert vox[0]["map_points"] > vox[-1]["map_points"]  # finer voxels, more surface points
    res_g = p["resolution_growth"]
    assert res_g[0]["resolution"][0] < res_g[-1]["resolution"][0]
    assert all(_pos(r["render"]["median_ms"]) for r in p["render"])


def test_report_only_redraws_from_eval_json(quick, tmp_path):
    _, out, res = quick
    before = (out / "report.md").read_text()
    (out / "report.md").unlink()
    assert main(["eval", "--report-only", "--out", str(out)]) == 0
    assert (out / "report.md").read_text() == before
    assert main(["eval", "--report-only", "--out", str(tmp_path)]) == 2  # no eval.json there


def test_quick_and_a_plan_conflict(capsys):
    assert main(["eval", "default", "--quick"]) == 2
    assert "--quick" in capsys.readouterr().err
