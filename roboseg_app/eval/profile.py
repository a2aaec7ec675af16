"""Experiment 5, runtime profile: per-component cost per call (median, p95), live frame drops, the time from the end
of a scan to a selected grasp, peak memory, and how costs grow with the TSDF voxel size and the image resolution.

Measured on one dedicated recording (``profile.object``), alone: the recording workers have finished, so only the
machine's other users compete. Every replay runs in a fresh process, so its peak resident memory is its own.
Components and where each number comes from:

- render: the twin's wrist-camera render (``DigitalTwin.render``) and a whole simulated camera read (render + depth
  noise + kinematic pose), at each image scale, from the home pose (which looks at the object region);
- odometry, integration, segmentation, voting: the mapper service's own per-call timings during a replay paced at
  the camera rate (frames the geometry stream could not keep up with are dropped and counted, as live);
- export: the map snapshot (TSDF extraction + labels) and writing the map files;
- proposal, assignment, IK, trajectory, grasp-motion planning: on the map of the live replay, for the profile task;
- execution: the executed grasps of the trial series (twin physics, wall clock), when trials ran.
"""

from __future__ import annotations

import logging
import tempfile
import time
from pathlib import Path

import numpy as np

from roboseg_app.eval.stats import timing, timing_ms

log = logging.getLogger(__name__)

WARMUP_RENDERS = 2
TSDF_BYTES_PER_VOXEL = 5 * 4  # tsdf + weight + 3 colour channels, float32
MAX_IK_SAMPLES = 20  # target candidates whose IK / trajectory are timed one by one
MIB = 1024 * 1024


def _render_timing(cfg, obj: str, scale: float, n: int) -> dict:
    from roboseg.objects import load_object
    from roboseg.sim.devices import make_sim_devices
    from roboseg.sim.scan import placement_for_seed
    from roboseg.sim.twin import DigitalTwin

    spec = load_object(name=obj)
    sim = cfg.sim.model_copy(update={"render_scale": cfg.sim.render_scale * scale})
    twin = DigitalTwin(sim, cfg.robot, spec, placement_for_seed(spec, 0), camera=cfg.camera)
    try:
        for _ in range(WARMUP_RENDERS):
            twin.render()
        render = []
        for _ in range(n):
            t = time.perf_counter()
            twin.render()
            render.append(time.perf_counter() - t)
        read = []
        with make_sim_devices(twin, seed=0, camera=cfg.camera).camera as cam:
            for _ in range(n):
                t = time.perf_counter()
                cam.read()
                read.append(time.perf_counter() - t)
        return {"scale": scale, "resolution": [twin.intrinsics.width, twin.intrinsics.height],
                "render": timing(render), "camera_read": timing(read)}
    finally:
        twin.close()


def _service_timings(rp) -> dict:
    tm = rp.timings
    return {"odometry": timing_ms(tm.get("pose_ms", [])) if rp.status.pose_source != "kinematic" else {"n": 0},
            "integration": timing_ms(tm.get("integration_ms", [])),
            "segmentation": timing_ms(tm.get("segment_ms", [])), "voting": timing_ms(tm.get("voting_ms", [])),
            "frame_latency": timing(tm.get("frame_latency_s", [])),
            "keyframe_latency": timing(tm.get("keyframe_latency_s", []))}


def _mapper_cfg(cfg, pose_source: str, voxel_m: float | None = None):
    c = cfg.mapper.model_copy(deep=True)
    c.pose_source = pose_source
    if voxel_m is not None:
        ratio = c.tsdf.truncation_m / c.tsdf.voxel_size_m  # keep the truncation in voxels
        c.tsdf = c.tsdf.model_copy(update={"voxel_size_m": voxel_m, "truncation_m": ratio * voxel_m})
    return c


def _grasp_after_scan(rp, cfg, task: str, seed: int, work: Path) -> dict:
    """Scan end -> grasp selected on a finished live replay: drain, snapshot, export, resolve, propose + assign,
    select (grasp-motion planning of candidates best first). Plus IK and trajectory timing per target candidate."""
    from roboseg.errors import ResolutionError, RoboSegError
    from roboseg.grasping import make_proposer, plan_grasp, select_grasp, target_candidates
    from roboseg.mapping.io import write_map
    from roboseg.motion.trajectory import plan_trajectory
    from roboseg.perception.resolver import make_resolver
    from roboseg.robot.model import RobotModel
    from roboseg.runtime.grasping import GraspPlanning

    st: dict[str, float] = {"drain_s": rp.extra["drained_at"] - rp.extra["scan_end"],
                            "snapshot_s": rp.extra["snapshot_s"]}
    m = rp.map
    t = time.perf_counter()
    write_map(work / "profile_map", m)
    st["export_files_s"] = time.perf_counter() - t
    t = time.perf_counter()
    try:
        targets = list(make_resolver(cfg.perception).resolve(task, m.part_names()).parts)
    except ResolutionError:
        targets = []
    st["resolve_s"] = time.perf_counter() - t
    part_of = {int(i): info.part for i, info in m.instances.items()}
    gp = plan_grasp(m.points, m.instance_ids, part_of, targets or ["?"], colours=m.colours, cfg=cfg.grasp,
                    proposer=make_proposer(None, cfg.grasp), feasible=None, rng=np.random.default_rng(seed))
    st["proposal_s"], st["assignment_s"] = gp.stats["proposal_time_s"], gp.stats["assignment_time_s"]
    t = time.perf_counter()
    planning = GraspPlanning(cfg)
    planning.set_scene(m.points)
    st["planning_scene_s"] = time.perf_counter() - t
    q_home = np.asarray(cfg.robot.home_q, dtype=np.float64)
    plans: list[float] = []

    def feasible(g):
        t0 = time.perf_counter()
        try:
            planning.plan(g, q_home)
        finally:
            plans.append(time.perf_counter() - t0)
        return True

    t = time.perf_counter()
    sel = select_grasp(gp.candidates, targets, known_parts=set(part_of.values()), feasible=feasible,
                       max_tries=cfg.run.max_plan_attempts) if targets else None
    st["selection_s"] = time.perf_counter() - t
    model = RobotModel(cfg.robot)
    ik_s, traj_s, unreachable = [], [], 0
    for _i, g in list(target_candidates(gp.candidates, targets))[:MAX_IK_SAMPLES]:
        try:
            res = model.ik(g.tcp_pose(cfg.grasp.gripper.tcp_behind_fingertips_m), RobotModel.TCP, q_current=q_home)
        except RoboSegError:
            unreachable += 1
            continue
        ik_s.append(res.time_s)
        t = time.perf_counter()
        plan_trajectory([q_home, res.q], cfg.robot)
        traj_s.append(time.perf_counter() - t)
    return {"stages_s": st, "total_s": float(sum(st.values())), "targets": targets,
            "selected_part": sel.grasp.part if sel is not None and sel.ok else None,
            "failure": None if sel is not None and sel.ok else (sel.reason.value if sel else "no target part"),
            "candidates": len(gp.candidates), "map_points": len(m),
            "ik": timing(ik_s), "ik_unreachable": unreachable, "trajectory": timing(traj_s),
            "grasp_plan": timing(plans), "proposal": timing([gp.stats["proposal_time_s"]]),
            "assignment": timing([gp.stats["assignment_time_s"]])}


def _measure(spec: dict) -> dict:
    """One profile point in a fresh process (so its peak memory is its own): load the recording's frames, replay
    them (``spec["kind"]``: live / voxel / resolution) and summarise the timings."""
    import resource

    from roboseg.grasping import make_proposer, plan_grasp
    from roboseg.perception.sim_segmenter import SimSegmenter
    from roboseg_app.config import load_config
    from roboseg_app.eval.recordings import load_frames, rescale_frames
    from roboseg_app.eval.replay import replay_live, replay_offline
    from roboseg_app.eval.segmentation import base_noise
    from roboseg_app.eval.stats import _status_kb

    cfg = load_config(**spec["config"])
    meta, frames = load_frames(spec["recording"], spec["frames"])
    if spec.get("scale", 1.0) != 1.0:
        frames = rescale_frames(frames, spec["scale"])
    part_names = list(meta["part_names"])
    prompts = list(dict.fromkeys(part_names))
    seg = SimSegmenter(base_noise(cfg), part_names=part_names, seed=spec["seed"])
    mcfg = _mapper_cfg(cfg, spec["pose_source"], spec.get("voxel_size_m"))
    baseline_mib = (_status_kb("VmRSS") or 0.0) / 1024
    if spec["kind"] == "live":
        rp = replay_live(frames, mcfg, seg, prompts, fps=spec["fps"])
    else:
        rp = replay_offline(frames, mcfg, seg, prompts)
    # VmHWM: this process's own peak (ru_maxrss would also count the parent's, inherited through fork)
    hwm = _status_kb("VmHWM")
    peak_mib = hwm / 1024 if hwm is not None else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    st = rp.status
    bytes_per_block = mcfg.tsdf.block_resolution ** 3 * TSDF_BYTES_PER_VOXEL
    row = {"pose_source": spec["pose_source"], "frames": len(frames),
           "resolution": [frames[0].intrinsics.width, frames[0].intrinsics.height], **_service_timings(rp),
           "frames_fused": st.frames_fused, "frames_dropped": st.frames_dropped,
           "keyframes_selected": st.keyframes_selected, "keyframes_done": st.keyframes_done,
           "keyframes_dropped": st.keyframes_dropped,
           "odometry_counts": {"accepted": st.odometry_accepted, "rejected": st.odometry_rejected,
                               "failed": st.odometry_failed},
           "snapshot_s": rp.extra["snapshot_s"], "map_points": len(rp.map), "tsdf_blocks": st.tsdf_blocks,
           "tsdf_used_mib": st.tsdf_blocks * bytes_per_block / MIB, "tsdf_allocated_mib": rp.extra["tsdf_bytes"] / MIB,
           "voxels_voted": rp.extra["voxels_voted"],
           "memory": {"baseline_mib": baseline_mib, "peak_mib": peak_mib, "growth_mib": peak_mib - baseline_mib}}
    if spec["kind"] == "live":
        row.update(geometry_fps=rp.extra["geometry_fps"], camera_fps=spec["fps"])
        if spec.get("task"):
            with tempfile.TemporaryDirectory(dir=spec["work"]) as tmp:
                row["scan_to_grasp"] = {"pose_source": spec["pose_source"], "task": spec["task"],
                                        **_grasp_after_scan(rp, cfg, spec["task"], spec["seed"], Path(tmp))}
    elif spec["kind"] == "voxel":
        m = rp.map
        part_of = {int(i): info.part for i, info in m.instances.items()}
        gp = plan_grasp(m.points, m.instance_ids, part_of, m.part_names() or ["?"], cfg=cfg.grasp,
                        proposer=make_proposer(None, cfg.grasp), rng=np.random.default_rng(spec["seed"]))
        row.update(voxel_size_m=spec["voxel_size_m"], proposal_s=gp.stats["proposal_time_s"],
                   assignment_s=gp.stats["assignment_time_s"], candidates=len(gp.candidates))
    else:
        row["scale"] = spec["scale"]
    return row


def _in_fresh_process(specs: list[dict]) -> list[dict]:
    """Each spec measured by :func:`_measure` in its own spawned process, one after another."""
    import concurrent.futures as cf
    import multiprocessing

    from roboseg_app.eval.runner import _worker_init

    out = []
    ctx = multiprocessing.get_context("spawn")
    for spec in specs:
        with cf.ProcessPoolExecutor(1, mp_context=ctx, initializer=_worker_init,
                                    initargs=(logging.getLogger().level,)) as pool:
            out.append(pool.submit(_measure, spec).result())
    return out


def run_profile(plan, cfg, recordings: Path, work: Path, *, config_args: dict, reuse_scans: bool = False) -> dict:
    """The runtime profile of ``plan.profile`` with ``cfg`` (the profile's config, built by
    ``load_config(**config_args)``, which the measuring processes repeat)."""
    from roboseg_app.eval.recordings import ensure_recording, read_meta

    pp = plan.profile
    out: dict = {"object": pp.object, "seed": pp.seed}
    path, scan = ensure_recording(recordings, pp.object, pp.seed, cfg, reuse=reuse_scans)
    meta = read_meta(path)
    n = min(pp.frames, int(meta.get("n_frames", pp.frames)))
    w, h = cfg.camera.intrinsics.width, cfg.camera.intrinsics.height
    out.update(recording=str(path), scan=scan, frames=n,
               resolution=[int(round(w * cfg.sim.render_scale)), int(round(h * cfg.sim.render_scale))])
    log.info("profile: render timing at scales %s", pp.resolution_scales)
    out["render"] = [_render_timing(cfg, pp.object, s, pp.render_frames) for s in pp.resolution_scales]
    base = {"recording": str(path), "seed": pp.seed, "config": config_args, "work": str(work)}
    log.info("profile: live replays at %.0f FPS (%s), %d voxel sizes, %d resolutions, each in a fresh process",
             pp.realtime_fps, ", ".join(pp.realtime_pose_sources), len(pp.voxel_sizes_m), len(pp.resolution_scales))
    live = [{**base, "kind": "live", "frames": n, "pose_source": src, "fps": pp.realtime_fps,
             "task": pp.task if k == 0 else None} for k, src in enumerate(pp.realtime_pose_sources)]
    voxel = [{**base, "kind": "voxel", "frames": pp.growth_frames, "pose_source": "kinematic", "voxel_size_m": v}
             for v in pp.voxel_sizes_m]
    res = [{**base, "kind": "resolution", "frames": pp.growth_frames, "pose_source": "fused", "scale": s}
           for s in pp.resolution_scales]
    rows = _in_fresh_process(live + voxel + res)
    out["live"] = rows[:len(live)]
    out["scan_to_grasp"] = out["live"][0].pop("scan_to_grasp", None)
    out["voxel_growth"] = rows[len(live):len(live) + len(voxel)]
    renders = {r["scale"]: r for r in out["render"]}
    out["resolution_growth"] = [{**r, "render": renders[r["scale"]]["render"],
                                 "camera_read": renders[r["scale"]]["camera_read"]}
                                for r in rows[len(live) + len(voxel):]]
    return out
