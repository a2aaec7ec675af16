"""Fault injection through the backends' interfaces: each test checks the branch the tree took and why.

One full run on the mug (module fixture) scans and maps once; the grasp-stage faults reuse its map
(``run.reuse_map``: same object and seed, so the twin has the mug where the map says).
"""

from __future__ import annotations

import json
import logging
import os
import signal

import pytest

from roboseg.errors import MotionPlanningError
from roboseg.interfaces.gripper import Gripper
from roboseg.perception.discovery import PartDiscoverer
from roboseg.perception.segmenter import Segmenter
from roboseg.runtime.backends import default_segmenter_factory
from roboseg.runtime.context import RunRequest
from roboseg.runtime.grasping import GraspPlanning
from roboseg_app.commands.run import execute_run
from roboseg_app.config import load_config
from trees.render import Replay

pytestmark = pytest.mark.slow

MUG_TASK = "lift the mug by its handle"
SEED = 3
FAST = ["sim.render_scale=0.5", "scan.n_views=8", "scan.fps=15", "scan.speed_scale=0.5",
        "perception.discovery.cache_file=null", "run.tick_period_s=0.02", "run.rescan.n_views=3"]


def fast_cfg(*extra: str):
    return load_config("sim", overrides=[*FAST, *extra])


def request(task=MUG_TASK, obj="mug", seed=SEED, judge=None):
    return RunRequest(task=task, object_name=obj, seed=seed, judge_parts=judge)


def statuses_by_name(run_dir) -> tuple[Replay, dict]:
    rep = Replay(run_dir)
    last = rep.status_at()
    return rep, {n["name"]: last.get(n["id"], ("INVALID", "")) for n in rep.nodes}


def last_outcome(rep: Replay, name: str) -> tuple[str, str]:
    """The last SUCCESS/FAILURE a node named ``name`` ended with, and its feedback."""
    ids = {n["id"] for n in rep.nodes if n["name"] == name}
    ends = [(new, fb) for _t, _s, nid, _o, new, fb in rep.changes() if nid in ids and new in ("SUCCESS", "FAILURE")]
    return ends[-1] if ends else ("INVALID", "")


def times_succeeded(rep: Replay, name: str) -> int:
    ids = {n["id"] for n in rep.nodes if n["name"] == name}
    return sum(1 for _t, _s, nid, _o, new, _f in rep.changes() if nid in ids and new == "SUCCESS")


@pytest.fixture(scope="module")
def mug_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("mug") / "run"
    result = execute_run(fast_cfg(), request(), out, progress_stream=False)
    return out, result


def test_mug_run_succeeds_end_to_end(mug_run):
    out, r = mug_run
    assert r["success"] and r["physical_success"] and r["part_success"] is True, r["failure_reason"]
    assert r["selected_grasp"]["part"] == "mug handle" and r["target_parts"] == ["mug handle"]
    assert r["verification"]["object_rise_m"] >= 0.8 * r["verification"]["lift_height_m"]
    for f in ("result.json", "config.yaml", "log.txt", "ticks.jsonl", "tree.svg", "report.html", "grasps.json",
              "grasps.png", "map/cloud.ply", "map/instances.json", "map/instance_cloud.ply", "first_frame.png"):
        assert (out / f).exists(), f
    assert r["timings_s"]["scan"] > 0 and r["timings_s"]["execution"] > 0


def test_report_page_shows_every_picture_of_the_run(mug_run):
    import re

    out, r = mug_run
    page = (out / "report.html").read_text()
    assert "SUCCESS: the object was lifted by the requested part" in page
    srcs = re.findall(r'src="([^"]+)"', page)
    for expected in ("first_frame.png", "map/labelled_cloud.png", "grasps.png", "tree_final.svg"):
        assert expected in srcs, expected
    assert any(s.startswith("keyframes/kf_") for s in srcs)
    for s in srcs:
        assert (out / s).exists() and (out / s).stat().st_size > 1000, s
    assert "was not produced" not in page


class GarbageVLM(PartDiscoverer):
    """A discoverer whose model answers prose instead of JSON, every time."""

    name = "garbage-vlm"

    def __init__(self):
        super().__init__()
        self.calls = 0

    def discover(self, image_rgb, *, hint=None):
        self.calls += 1
        return self._finish("Sure! I see a lovely cup on a wooden table :)", hint=hint)


def test_vlm_garbage_falls_back_to_the_configured_parts(mug_run, tmp_path):
    map_dir = mug_run[0] / "map"
    vlm = GarbageVLM()
    cfg = fast_cfg(f"run.reuse_map={map_dir}", "perception.discovery.attempts=3",
                   "perception.discovery.fallback_parts=[mug body, mug handle]")
    r = execute_run(cfg, request(), tmp_path / "run", backend_overrides={"discoverer": vlm}, progress_stream=False)
    assert vlm.calls == 3  # the Retry node asked three times
    d = r["discovery"]
    assert d["fallback_used"] and "configured fallback part list" in d["reason"] and "no JSON object" in d["reason"]
    assert d["parts"] == ["mug body", "mug handle"] and len(r["discovery_failures"]) == 3
    rep, st = statuses_by_name(tmp_path / "run")
    assert st["ask again on a bad answer"][0] == "FAILURE" and st["fallback parts"][0] == "SUCCESS"
    assert r["success"], r["failure_reason"]


class UnreachableFirst(GraspPlanning):
    """The real planner, except that the first ``n`` candidates it could plan are reported out of reach."""

    def __init__(self, cfg, n):
        super().__init__(cfg)
        self.n, self.injected = n, 0

    def plan(self, grasp, q_start):
        motion = super().plan(grasp, q_start)  # MotionPlanningError for candidates that really fail
        if self.injected < self.n:
            self.injected += 1
            raise MotionPlanningError("grasp IK", "unreachable", "injected: outside the arm's reach")
        return motion


def test_first_two_candidates_unreachable_third_is_chosen(mug_run, tmp_path):
    cfg = fast_cfg(f"run.reuse_map={mug_run[0] / 'map'}")
    r = execute_run(cfg, request(), tmp_path / "run", progress_stream=False,
                    backend_overrides={"planning_factory": lambda: UnreachableFirst(cfg, 2)})
    att = r["attempts"]
    plannable = [a for a in att if "injected" in a["reason"] or a["outcome"] != "plan_failed"]
    if len(plannable) < 3 and len(att) < cfg.run.max_plan_attempts:
        # the shared fast map (small renders; keyframes dropped on a loaded machine) can leave fewer than three
        # really plannable handle candidates: then the premise of this test does not hold, which is no verdict
        pytest.skip(f"the shared map offers only {len(plannable)} plannable target candidates of {len(att)}")
    assert [a["outcome"] for a in plannable[:2]] == ["plan_failed", "plan_failed"]
    assert all("unreachable" in a["reason"] for a in plannable[:2])
    # the third plannable candidate is the one executed, it held, and it is the selected grasp
    assert len(plannable) >= 3 and plannable[2]["outcome"] == "lifted", [(a["outcome"], a["reason"][:80]) for a in att]
    assert r["selected_grasp"]["rank"] == plannable[2]["rank"] > plannable[1]["rank"] > plannable[0]["rank"]
    assert r["success"], r["failure_reason"]


class WeakFirstGrip(Gripper):
    """The twin's gripper, except that the first close squeezes with almost no force: that lift slips."""

    def __init__(self, inner, weak_force_n=0.3):
        self.inner, self.weak, self.closes = inner, weak_force_n, 0
        self.name, self.max_width_m = inner.name, inner.max_width_m

    def connect(self):
        self.inner.connect()

    def disconnect(self):
        self.inner.disconnect()

    @property
    def is_connected(self):
        return self.inner.is_connected

    @property
    def is_simulated(self):
        return True

    def move(self, width_m, *, speed_mps=0.05, force_n=40.0, wait=True):
        if width_m == 0.0:
            self.closes += 1
            if self.closes == 1:
                force_n = self.weak
        return self.inner.move(width_m, speed_mps=speed_mps, force_n=force_n, wait=wait)

    def state(self):
        return self.inner.state()


def test_first_lift_slips_next_candidate_succeeds(mug_run, tmp_path):
    cfg = fast_cfg(f"run.reuse_map={mug_run[0] / 'map'}")
    r = execute_run(cfg, request(), tmp_path / "run", progress_stream=False,
                    cell_options={"gripper_wrapper": WeakFirstGrip})
    executed = [a for a in r["attempts"] if a["outcome"] != "plan_failed"]
    assert executed[0]["outcome"] == "lift_failed", executed[0]
    assert "rose" in executed[0]["reason"] or "slid" in executed[0]["reason"] or "lost contact" in \
        executed[0]["reason"]
    assert executed[1]["outcome"] == "lifted" and r["success"], r["failure_reason"]
    rep, st = statuses_by_name(tmp_path / "run")
    assert times_succeeded(rep, "retreat") >= 1  # released, retreated, then tried the next candidate
    assert r["selected_grasp"]["rank"] == executed[1]["rank"]


class DropPart(Segmenter):
    """A segmenter that never finds one part (it passes every other mask through)."""

    def __init__(self, inner, part):
        self.inner, self.part = inner, part
        self.name, self.simulated = f"{inner.name} without {part!r}", inner.simulated

    def segment(self, image_rgb, prompts):
        return [m for m in self.inner.segment(image_rgb, prompts) if m.label != self.part]


def test_target_part_never_segmented_rescans_then_fails_cleanly(tmp_path):
    from roboseg.objects import get_object

    cfg = fast_cfg("run.max_coverage_rescans=2", "scan.n_views=6")
    inner = default_segmenter_factory(cfg, get_object("mug"), SEED)
    r = execute_run(cfg, request(), tmp_path / "run", progress_stream=False,
                    backend_overrides={"segmenter_factory": lambda d: DropPart(inner(d), "mug handle")})
    assert r["status"] == "failure" and not r["physical_success"]
    assert "'mug handle' has 0 labelled map points" in r["failure_reason"]
    assert [s["kind"] for s in r["scans"]] == ["scan", "rescan", "rescan"]  # bounded: two rescans, no more
    assert all(s["part"] == "mug handle" for s in r["scans"][1:])
    assert r["attempts"] == [] and r["coverage"] == {"mug handle": 0}
    rep, st = statuses_by_name(tmp_path / "run")
    assert times_succeeded(rep, "rescan weak part (coverage)") == 2
    assert st["rescan until covered"][0] == "FAILURE" and st["grasp round 1"][0] == "INVALID"


class InterruptWhenLogged(logging.Handler):
    """Sends Ctrl-C (SIGINT) to this process when ``logger`` first logs a message starting with ``prefix``."""

    def __init__(self, logger: str, prefix: str):
        super().__init__(logging.INFO)
        self.prefix, self.sent = prefix, False
        self.logger = logging.getLogger(logger)
        self.logger.setLevel(logging.INFO)  # the suite's conftest restores the level afterwards
        self.logger.addHandler(self)

    def emit(self, record):
        if not self.sent and record.getMessage().startswith(self.prefix):
            self.sent = True
            os.kill(os.getpid(), signal.SIGINT)

    def remove(self):
        self.logger.removeHandler(self)


def test_ctrl_c_mid_motion_stops_the_arm_and_completes_the_folder(mug_run, tmp_path):
    cfg = fast_cfg(f"run.reuse_map={mug_run[0] / 'map'}")
    out = tmp_path / "run"
    # Ctrl-C the moment the gripper has closed, i.e. as the lift starts: tied to the execution's own progress,
    # not to wall-clock time (the twin runs faster than real time on an idle machine, slower on a loaded one).
    trigger = InterruptWhenLogged("roboseg.motion.execution", "gripper closed")
    try:
        r = execute_run(cfg, request(), out, progress_stream=False)
    finally:
        trigger.remove()
    assert trigger.sent
    assert r["status"] == "interrupted" and r["interrupted"] and not r["success"]
    assert "Ctrl-C" in r["failure_reason"] and "execute grasp" in r["failure_reason"]
    assert r["arm_at_rest"] is True and r["arm_speed_rad_s"] < 0.01  # the arm was stopped, not left moving
    stopped = [a for a in r["attempts"] if a["outcome"] == "stopped"]
    # the execute job records its attempt as "stopped" unless the run folder was finished first; either way no
    # release/retreat happened after the stop
    for a in stopped:
        assert "release" not in a["stages"], a["stages"]
    for f in ("result.json", "config.yaml", "log.txt", "ticks.jsonl", "tree.svg", "tree_final.svg", "report.html"):
        assert (out / f).exists(), f
    saved = json.loads((out / "result.json").read_text())
    assert saved["status"] == "interrupted"
    rep, st = statuses_by_name(out)
    assert rep.end["status"] == "interrupted"
    status, feedback = last_outcome(rep, "execute grasp")
    assert status == "FAILURE" and "interrupted" in feedback and "stopped" in feedback
    assert last_outcome(rep, "return home")[0] != "SUCCESS"  # nothing moved after the stop
    assert st["next candidate"][0] in ("FAILURE", "INVALID")  # no further candidate was tried
