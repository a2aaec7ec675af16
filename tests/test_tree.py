"""The task tree: built and drawn without devices, bounds from config, non-blocking job behaviours, replay of a
recorded failing run."""

from __future__ import annotations

import json
import threading

import py_trees
import pytest
from py_trees.common import Status

from roboseg.errors import DeviceError
from roboseg_app.cli import main
from roboseg_app.config import load_config
from trees import keys
from trees.behaviours.base import BugInJob, JobBehaviour
from trees.builder import build_task_tree
from trees.decorators import RetryUntilExhausted
from trees.render import Replay, structure, text_tree

SMALL = ["--set", "sim.render_scale=0.25", "--set", "perception.discovery.cache_file=null"]


def names(root):
    return [n["name"] for n in structure(root)]


# --- structure -----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("fmt", ["svg", "png", "dot", "ascii"])
def test_tree_render_needs_no_device(tmp_path, fmt):
    out = tmp_path / f"tree.{fmt}"
    assert main(["tree", "render", "--format", fmt, "--out", str(out)]) == 0
    data = out.read_bytes()
    if fmt == "png":
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    else:
        text = data.decode()
        for name in ("preflight", "fallback parts", "rescan until covered", "verify lift", "retreat", "report"):
            assert name in text, f"{name!r} missing from the {fmt} rendering"


def test_tree_follows_the_run_bounds_and_proposers():
    cfg = load_config("sim")
    full = names(build_task_tree(cfg))
    assert "rescan until covered" in full and "rescan once, grasp round 2" in full
    cfg.run.max_coverage_rescans = 0
    cfg.run.rescan_after_failures = False
    cfg.grasp.proposer = "anygrasp"
    lean = names(build_task_tree(cfg))
    assert "rescan until covered" not in lean and "rescan once, grasp round 2" not in lean
    # AnyGrasp first, the built-in antipodal proposer as its fallback, in one selector
    assert "propose: anygrasp else antipodal" in lean
    assert lean.index("propose (anygrasp)") < lean.index("propose (antipodal)")


def test_every_behaviour_declares_its_blackboard_keys():
    from trees.behaviours.base import RoboSegBehaviour

    root = build_task_tree(load_config("sim"))
    behaviours = [n for n in root.iterate() if isinstance(n, RoboSegBehaviour)]
    assert len(behaviours) > 30
    for b in behaviours:
        client = b.blackboards[0]
        assert client.read == set(b.READS) and client.write == set(b.WRITES), b.name
        assert set(b.READS) | set(b.WRITES) <= set(keys.ALL), b.name
    # the data flow is complete: every key a behaviour reads is written by some behaviour (or the run command)
    written = {k for b in behaviours for k in b.WRITES} | {keys.REQUEST}
    assert {k for b in behaviours for k in b.READS} <= written


# --- decorators and job behaviours -------------------------------------------------------------------------------
def test_retry_until_exhausted_stops_when_told_and_retries_otherwise():
    py_trees.blackboard.Blackboard.clear()
    bb = py_trees.blackboard.Client(name="test")
    bb.register_key(key="/exhausted", access=py_trees.common.Access.WRITE)
    bb.set("/exhausted", False)
    counter = py_trees.behaviours.StatusQueue("fails", queue=[Status.FAILURE] * 10, eventually=Status.FAILURE)
    retry = RetryUntilExhausted("retry", counter, num_failures=4, exhausted_key="/exhausted")
    ticks = 0
    while ticks < 20:
        retry.tick_once()
        ticks += 1
        if retry.status != Status.RUNNING:
            break
    assert retry.status == Status.FAILURE and retry.failures == 4  # the hard bound
    bb.set("/exhausted", True)
    retry.stop(Status.INVALID)
    retry.tick_once()
    assert retry.status == Status.FAILURE and retry.failures == 1  # gave up at the first failure


class _Ctx:
    """Just enough of a RunContext for one job behaviour."""

    def __init__(self):
        from roboseg.runtime.context import StageTimer
        from roboseg.runtime.jobs import Worker
        from roboseg.motion.safety import StopFlag

        self.cfg = load_config("sim")
        self.stop_flag = StopFlag()
        self.timings = StageTimer()
        self.failures = []
        self.worker = Worker("test")

    def submit(self, name, fn, worker="device"):
        return self.worker.submit(name, fn)

    def stop_arm(self):
        pass


class _Waits(JobBehaviour):
    STAGE = "test"

    def __init__(self, ctx, gate, outcome):
        super().__init__("waits", ctx)
        self.gate, self.outcome = gate, outcome

    def start(self):
        def work(job):
            job.report("waiting for the gate")
            self.gate.wait(10)
            if isinstance(self.outcome, Exception):
                raise self.outcome
            return self.outcome
        return work

    def finish(self, result):
        return self.succeed(f"got {result}")


def test_job_behaviour_returns_running_while_its_job_works_and_fails_cleanly():
    ctx = _Ctx()
    try:
        gate = threading.Event()
        b = _Waits(ctx, gate, 42)
        for _ in range(3):  # the job is blocked on the gate: ticks come back RUNNING with its progress
            b.tick_once()
            assert b.status == Status.RUNNING
        assert b.job is not None and not b.job.done
        gate.set()
        b.job.wait(5)
        b.tick_once()
        assert b.status == Status.SUCCESS and b.feedback_message == "got 42"
        assert ctx.timings.seconds["test"] > 0

        world = _Waits(ctx, threading.Event(), DeviceError("camera unplugged"))
        world.gate.set()
        world.tick_once()
        world.job.wait(5)
        world.tick_once()
        assert world.status == Status.FAILURE and world.feedback_message == "camera unplugged"
        assert ctx.failures[-1] == ("waits", "test", "camera unplugged")

        bug = _Waits(ctx, threading.Event(), ZeroDivisionError("oops"))
        bug.gate.set()
        bug.tick_once()
        bug.job.wait(5)
        with pytest.raises(BugInJob, match="(?s)ZeroDivisionError: oops.*worker traceback"):
            bug.tick_once()
    finally:
        ctx.worker.shutdown(2)


def test_context_workers_shut_down_with_a_blocked_job():
    from roboseg.runtime.jobs import Worker

    w = Worker("blocked")
    gate = threading.Event()
    job = w.submit("blocked", lambda j: gate.wait(30))
    queued = w.submit("queued", lambda j: 1)
    job.on_cancel(gate.set)  # cancelling the running job releases it
    assert w.shutdown(5)
    assert job.done and queued.done and queued.state.value == "cancelled"


# --- a recorded failing run, replayed -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def failing_run(tmp_path_factory):
    """A real run that fails at task resolution (a task naming no part): fast, and a failure to replay."""
    out = tmp_path_factory.mktemp("runs") / "unresolvable"
    code = main(["run", "--object", "mug", "--task", "polish the spaceship", "--seed", "1", "--out", str(out),
                 *SMALL])
    assert code == 1
    return out


def test_failing_run_folder_says_why(failing_run):
    r = json.loads((failing_run / "result.json").read_text())
    assert r["status"] == "failure" and r["success"] is False and r["physical_success"] is False
    assert r["failure_reason"].startswith("resolve:") and "polish the spaceship" in r["failure_reason"]
    assert r["discovery"]["parts"] == ["mug body", "mug handle"] and r["target_parts"] == []
    assert r["scans"] == [] and r["selected_grasp"] is None
    for f in ("config.yaml", "log.txt", "ticks.jsonl", "tree.svg", "tree_final.svg", "report.html",
              "first_frame.png"):
        assert (failing_run / f).exists(), f
    assert "resolve task" in (failing_run / "log.txt").read_text()


def test_replay_reproduces_the_recorded_statuses(failing_run, capsys):
    rep = Replay(failing_run)
    by_name = {n["name"]: n["id"] for n in rep.nodes}
    last = rep.status_at()
    assert last[by_name["resolve task"]][0] == "FAILURE"
    assert "polish the spaceship" in last[by_name["resolve task"]][1]
    assert last[by_name["discover parts (VLM)"]][0] == "SUCCESS"
    assert by_name["scan object"] not in last  # never ticked
    assert last[by_name["report"]][0] == "SUCCESS" and last[by_name["task outcome"]][0] == "FAILURE"
    assert last[by_name["RoboSeg task run"]][0] == "FAILURE"
    assert rep.end["status"] == "failure" and rep.end["ticks"] == len(rep)
    # while the tree waited for the first view, resolution had not started
    k = rep.first_tick_where("first view", "RUNNING")
    assert k is not None
    mid = rep.status_at(k)
    assert by_name["resolve task"] not in mid and mid[by_name["task"]][0] == "RUNNING"
    # the same through the command: text and a picture with the failed node filled red
    out = failing_run / "replay.svg"
    assert main(["tree", "replay", str(failing_run), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    line = next(ln for ln in text.splitlines() if "resolve task" in ln)
    assert line.startswith("[x]") and "FAILURE" in line
    svg = out.read_text()
    assert "#f4a3a3" in svg and "resolve task" in svg
    assert main(["tree", "replay", str(failing_run), "--tick", str(k), "--format", "ascii"]) == 0
    mid_text = capsys.readouterr().out
    assert next(ln for ln in mid_text.splitlines() if "first view" in ln).startswith("[*]")
    assert main(["tree", "replay", str(failing_run), "--changes"]) == 0
    changes = capsys.readouterr().out
    assert "resolve task" in changes and "RUNNING -> FAILURE" in changes


def test_replay_of_a_missing_log_is_a_clear_error(tmp_path, capsys):
    assert main(["tree", "replay", str(tmp_path)]) == 2
    assert "ticks.jsonl" in capsys.readouterr().err


def test_text_tree_marks_statuses():
    root = build_task_tree(load_config("sim"))
    nodes = structure(root)
    st = {nodes[0]["id"]: ("RUNNING", "")}
    text = text_tree(nodes, st)
    assert text.splitlines()[0].startswith("[*]") and "[ ]" in text


def test_odometry_pose_source_gets_a_kinematic_fallback_branch():
    cfg = load_config("sim", overrides=["mapper.pose_source=fused"])
    n = names(build_task_tree(cfg))
    assert n.index("map: fused poses, else kinematic") < n.index("odometry tracked?") < \
        n.index("scan and map (kinematic poses)") < n.index("start mapper (kinematic)")
    assert "odometry tracked?" not in names(build_task_tree(load_config("sim")))  # kinematic: nothing to fall from


@pytest.mark.parametrize("accepted, rejected, failed, prior_kept, ok",
                         [(90, 5, 5, 0, True), (30, 50, 20, 0, False), (0, 0, 0, 0, True),
                          # solves that kept the hand-eye refined prior tracked fine: 65 bad of 237 solved (27 %)
                          (55, 65, 0, 117, True)])
def test_pose_tracking_check_judges_the_share_of_bad_odometry(accepted, rejected, failed, prior_kept, ok):
    from trees.behaviours.mapping import CheckPoseTracking

    ctx = _Ctx()
    try:
        py_trees.blackboard.Blackboard.clear()
        w = py_trees.blackboard.Client(name="w")
        w.register_key(key=keys.MAPPER_STATUS, access=py_trees.common.Access.WRITE)
        w.set(keys.MAPPER_STATUS, {"odometry_accepted": accepted, "odometry_rejected": rejected,
                                   "odometry_failed": failed, "odometry_prior_kept": prior_kept})
        b = CheckPoseTracking("odometry tracked?", ctx)
        b.tick_once()
        assert (b.status == Status.SUCCESS) is ok, b.feedback_message
        if not ok:
            assert "70 %" in b.feedback_message and "run.max_odometry_bad_share" in b.feedback_message
    finally:
        ctx.worker.shutdown(2)
