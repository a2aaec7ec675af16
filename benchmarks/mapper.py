"""Mapper benchmark: replay a recorded 640x480 scan at 30 FPS wall clock through the MapperService.

``python -m benchmarks.mapper [--recording DIR] [--frames N]`` (default: records a mug scan with the twin into
``out/bench/mapper_scan`` when none is given) measures, per pose source (kinematic / odometry / fused) and with
the semantic stream on or off: geometry FPS (frames fused per second of wall time while the camera runs), frames
dropped, pose (odometry) and integration ms per frame, frame latency, segmentation and voting ms per keyframe,
keyframe latency, keyframes dropped, process CPU per frame, peak RSS; then the CPU and wall time of each geometry
stage run in one thread (CPU time is what an idle machine needs; wall-clock depends on the other jobs sharing the
two cores). Results: ``benchmarks/results/mapper.json``.

``python -m benchmarks.mapper --objects [--seed S]``: the per-object accuracy table (mIoU, F1@5mm, ... per pose
source) on default simulated scans of every library object, written to ``benchmarks/results/mapper_objects.json``
(scans are recorded under ``out/bench/scans`` when missing, then replayed with ``roboseg map --recording``
semantics: every frame fused, the semantic stream drained).
"""

from __future__ import annotations

import argparse
import gc
import logging
import resource
import time
from pathlib import Path

import numpy as np

from benchmarks.common import stats_ms, write_results

log = logging.getLogger("benchmarks.mapper")

FPS = 30.0
DEFAULT_SCAN_DIR = Path("out/bench/mapper_scan")
DEFAULT_OBJECT_SCANS = Path("out/bench/scans")
POSE_SOURCES = ("kinematic", "odometry", "fused")


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _record(obj: str, seed: int, out: Path) -> Path:
    from roboseg.objects import load_object
    from roboseg.sim.scan import run_sim_scan
    from roboseg_app.config import load_config

    if (out / "meta.json").exists():
        return out
    cfg = load_config("sim")
    log.info("recording a scan of %s (seed %d) into %s", obj, seed, out)
    run_sim_scan(load_object(name=obj), seed=seed, sim=cfg.sim, robot=cfg.robot, camera=cfg.camera, scan=cfg.scan,
                 record_to=out)
    return out


def _load_frames(rec: Path, n: int | None):
    from roboseg.scan.recording import RecordedCamera

    cam = RecordedCamera(rec)
    cam.connect()
    frames = []
    for f in cam.frames():
        frames.append(f)
        if n is not None and len(frames) >= n:
            break
    return cam.meta, frames


def replay(frames, meta, pose_source: str, semantic: bool, seed: int = 0) -> dict:
    """One wall-clock replay at 30 FPS; returns the measurements."""
    from roboseg.mapping.config import MapperConfig
    from roboseg.mapping.service import MapperService
    from roboseg.perception.sim_segmenter import SimSegmenter

    cfg = MapperConfig(pose_source=pose_source)
    if not semantic:
        cfg.keyframes.interval_frames = 10 ** 9
        cfg.keyframes.motion_translation_m = 1e3
        cfg.keyframes.motion_rotation_deg = 1e3
    seg = SimSegmenter(part_names=meta["part_names"], seed=seed)
    svc = MapperService(cfg, segmenter=seg, prompts=list(dict.fromkeys(meta["part_names"]))).start()
    gc.collect()
    cpu0 = time.process_time()
    t0 = time.perf_counter()
    for n, f in enumerate(frames):
        delay = t0 + n / FPS - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        svc.submit(f)  # live: never blocks, drops the oldest frame when the geometry stream falls behind
    t_camera_done = time.perf_counter()
    while True:  # geometry only: wait for the frame queue to empty
        st = svc.status()
        if st.frames_queued == 0 and st.frames_taken >= len(frames):
            break
        time.sleep(0.005)
    t_geometry_done = time.perf_counter()
    cpu_geometry = time.process_time() - cpu0
    drained = svc.flush(120)
    t_all_done = time.perf_counter()
    data = svc.snapshot()
    st = svc.stop()
    tm = svc.timings
    geometry_wall = t_geometry_done - t0
    return {
        "pose_source": pose_source,
        "semantic_stream": semantic,
        "frames": len(frames),
        "camera_s": t_camera_done - t0,
        "geometry_s": geometry_wall,
        "geometry_fps": st.frames_fused / geometry_wall,
        # CPU time of the whole process (all threads, both streams) while the camera ran, per frame: what an
        # idle machine would need; wall-clock numbers above depend on the other jobs sharing the 2 cores.
        "process_cpu_ms_per_frame": 1e3 * cpu_geometry / max(len(frames), 1),
        "frames_fused": st.frames_fused,
        "frames_dropped": st.frames_dropped,
        "frames_skipped": st.frames_skipped,
        "pose_ms": stats_ms(np.asarray(tm["pose_ms"]) / 1e3),
        "integration_ms": stats_ms(np.asarray(tm["integration_ms"]) / 1e3),
        "hand_eye_ms": stats_ms(np.asarray(tm["hand_eye_ms"]) / 1e3),
        "hand_eye": {"state": st.hand_eye_refinement, "anchors": st.hand_eye_anchors,
                     "correction_mm": st.hand_eye_correction_mm, "correction_deg": st.hand_eye_correction_deg},
        "geometry_ms_per_frame": stats_ms((np.asarray(tm["pose_ms"]) + np.asarray(tm["integration_ms"])) / 1e3),
        "frame_latency": stats_ms(tm["frame_latency_s"]),
        "keyframes_selected": st.keyframes_selected,
        "keyframes_done": st.keyframes_done,
        "keyframes_dropped": st.keyframes_dropped,
        "segment_ms": stats_ms(np.asarray(tm["segment_ms"]) / 1e3),
        "voting_ms": stats_ms(np.asarray(tm["voting_ms"]) / 1e3),
        "keyframe_latency": stats_ms(tm["keyframe_latency_s"]),
        "semantic_drain_s": t_all_done - t_geometry_done,
        "drained": drained,
        "odometry": {"accepted": st.odometry_accepted, "rejected": st.odometry_rejected,
                     "prior_kept": st.odometry_prior_kept,
                     "failed": st.odometry_failed},
        "map_points": len(data),
        "instances": len(data.instances),
        "tsdf_blocks": st.tsdf_blocks,
        "peak_rss_mb": _peak_rss_mb(),
    }


def stage_costs(frames, pose_source: str) -> dict:
    """CPU and wall time per geometry stage, frames processed one after the other in this thread (no service):
    CPU time is what an idle machine needs; wall time includes waiting for a core on a shared machine."""
    from roboseg.mapping.config import MapperConfig
    from roboseg.mapping.odometry import PoseTracker
    from roboseg.mapping.tsdf import TSDFVolume

    from roboseg.mapping.hand_eye import HandEyeRefiner

    cfg = MapperConfig(pose_source=pose_source)
    vol = TSDFVolume(cfg.tsdf)
    tr = PoseTracker(pose_source, cfg.odometry, cfg.tsdf.crop_box_m, cfg.tsdf.depth_min_m, cfg.tsdf.depth_max_m)
    he = None if pose_source == "kinematic" else HandEyeRefiner(cfg.hand_eye, cfg.tsdf.crop_box_m,
                                                                 (cfg.tsdf.depth_min_m, cfg.tsdf.depth_max_m))
    cpu = {"hand_eye": [], "pose": [], "prepare": [], "integrate": []}
    wall = {k: [] for k in cpu}

    def timed(name, fn, *a):
        c, w = time.process_time(), time.perf_counter()
        out = fn(*a)
        cpu[name].append(time.process_time() - c)
        wall[name].append(time.perf_counter() - w)
        return out

    for f in frames:
        # The refinement's cost lands on anchor frames (a solve per new anchor); its mean is per frame.
        if he is not None and timed("hand_eye", he.observe, f) and he.correction is not None:
            tr.set_hand_eye(he.correction)
        elif he is None:
            cpu["hand_eye"].append(0.0)
            wall["hand_eye"].append(0.0)
        est = timed("pose", tr.update, f)
        d, col, k = timed("prepare", vol.prepare, f.depth, f.colour, f.intrinsics)
        timed("integrate", vol.integrate, d, col, k, est.T_base_cam)
    total_cpu = np.sum([cpu[k] for k in cpu], axis=0)
    return {"pose_source": pose_source, "frames": len(frames),
            "cpu_ms_mean": {k: 1e3 * float(np.mean(v)) for k, v in cpu.items()},
            "cpu_ms_max": {k: 1e3 * float(np.max(v)) for k, v in cpu.items()},
            "wall_ms_median": {k: 1e3 * float(np.median(v)) for k, v in wall.items()},
            "cpu_ms_per_frame": 1e3 * float(total_cpu.mean()),
            "fps_at_cpu_cost": 1.0 / float(total_cpu.mean())}


def _load_avg() -> list[float]:
    try:
        return [round(v, 2) for v in __import__("os").getloadavg()]
    except OSError:
        return []


def run_speed(args) -> None:
    rec = Path(args.recording) if args.recording else _record("mug", 0, DEFAULT_SCAN_DIR)
    meta, frames = _load_frames(rec, args.frames)
    h, w = frames[0].depth.shape
    log.info("replaying %d frames (%dx%d) of %s at %.0f FPS", len(frames), w, h, rec, FPS)
    runs = []
    for src in POSE_SOURCES:
        for semantic in (True, False) if src == "fused" else (True,):
            r = replay(frames, meta, src, semantic)
            r["load_avg"] = _load_avg()
            runs.append(r)
            print(f"{src:9s} semantic={semantic!s:5s}: geometry {r['geometry_fps']:.1f} FPS, CPU "
                  f"{r['process_cpu_ms_per_frame']:.1f} ms/frame, load {r['load_avg'][:1]}, dropped "
                  f"{r['frames_dropped']}, pose {r['pose_ms'].get('median_ms', 0):.1f} ms, integration "
                  f"{r['integration_ms'].get('median_ms', 0):.1f} ms, voting {r['voting_ms'].get('median_ms', 0):.1f}"
                  f" ms/keyframe, keyframes dropped {r['keyframes_dropped']}, peak RSS {r['peak_rss_mb']:.0f} MB")
    stages = []
    for src in POSE_SOURCES:
        c = stage_costs(frames[: min(len(frames), 150)], src)
        c["load_avg"] = _load_avg()
        stages.append(c)
        print(f"{src:9s} geometry stages, one thread: CPU {c['cpu_ms_per_frame']:.1f} ms/frame "
              f"({', '.join(f'{k} {v:.1f}' for k, v in c['cpu_ms_mean'].items())}) -> {c['fps_at_cpu_cost']:.0f} FPS "
              f"of CPU; wall medians {', '.join(f'{k} {v:.1f}' for k, v in c['wall_ms_median'].items())} ms "
              f"at load {c['load_avg'][:1]}")
    write_results("mapper", {"recording": str(rec), "object": meta.get("object"), "resolution": [w, h],
                             "fps": FPS, "runs": runs, "geometry_stages": stages})


# Pose error is reported as the displacement of a point this far in front of the camera (an object at scan
# distance): it combines the translation and the rotation error the way the map sees them [m].
POSE_ERROR_DEPTH_M = 0.35


def pose_errors(poses, frames) -> dict:
    """Mean / p95 error of the fused poses against the twin's true camera poses (mm at 0.35 m, deg)."""
    true = {f.index: f.T_base_cam_true for f in frames if f.T_base_cam_true is not None}
    point = np.array([0.0, 0.0, POSE_ERROR_DEPTH_M, 1.0])
    mm, deg = [], []
    for index, _status, T in poses:
        if index not in true:
            continue
        Tt = true[index].matrix
        mm.append(np.linalg.norm((T.matrix @ point - Tt @ point)[:3]) * 1e3)
        c = (np.trace(T.rotation.T @ Tt[:3, :3]) - 1.0) / 2.0
        deg.append(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
    if not mm:
        return {}
    return {"pose_error_mm_mean": float(np.mean(mm)), "pose_error_mm_p95": float(np.percentile(mm, 95)),
            "pose_error_deg_mean": float(np.mean(deg)), "pose_error_deg_p95": float(np.percentile(deg, 95))}


_MAP_METRICS = ("miou", "coverage_miou", "accuracy_mm", "completeness_mm", "chamfer_mm", "f1_5mm", "f1_10mm")


def run_objects(args) -> None:
    """Per object and pose source: pose error against the twin's truth, and the map metrics as the mean over
    ``--segmenter-seeds`` runs (the simulated segmenter's noise moves a small part's IoU by about +-0.01 from run
    to run, as much as the pose source does; ``--true-poses`` adds a reference row mapped with the true poses)."""
    import dataclasses

    from roboseg.mapping.config import MapperConfig
    from roboseg.mapping.pipeline import map_frames
    from roboseg.metrics import evaluate_map, load_gt_surface
    from roboseg.objects import list_objects
    from roboseg.perception.sim_segmenter import SimSegmenter

    table = []
    objects = args.object or list_objects()
    seg_seeds = [args.seed + k for k in range(args.segmenter_seeds)]
    for obj in objects:
        rec = _record(obj, args.seed, Path(args.scans) / f"{obj}_s{args.seed}")
        meta, frames = _load_frames(rec, None)
        gt = load_gt_surface(rec / "gt_surface.ply", meta["part_names"])
        variants = [(src, src, frames) for src in POSE_SOURCES]
        if args.true_poses:
            variants.append(("true_poses", "kinematic",
                             [dataclasses.replace(f, T_base_cam=f.T_base_cam_true) for f in frames]))
        for name, src, fr in variants:
            runs = []
            for seg_seed in seg_seeds:
                cfg = MapperConfig(pose_source=src)
                seg = SimSegmenter(part_names=meta["part_names"], seed=seg_seed)
                res = map_frames(fr, cfg, seg, list(dict.fromkeys(meta["part_names"])))
                runs.append((evaluate_map(res.map, gt), res))
            m0, res0 = runs[0]
            perr = pose_errors(res0.poses, frames)
            st = res0.status
            row = {"object": obj, "pose_source": name, "frames": len(frames), "segmenter_seeds": seg_seeds,
                   "hand_eye_error_m_rad": meta.get("hand_eye_error_m_rad"),
                   **{k: float(np.mean([m[k] for m, _ in runs])) for k in _MAP_METRICS},
                   "miou_per_seed": [m["miou"] for m, _ in runs],
                   "miou_std": float(np.std([m["miou"] for m, _ in runs])),
                   "iou_per_part": {p: float(np.mean([m["iou_per_part"][p] for m, _ in runs]))
                                    for p in m0["iou_per_part"]},
                   "instances_per_part": m0["instances_per_part"],
                   **perr, "hand_eye_refinement": st.hand_eye_refinement,
                   "hand_eye_correction_mm_deg": [st.hand_eye_correction_mm, st.hand_eye_correction_deg],
                   "hand_eye_anchors": st.hand_eye_anchors,
                   "odometry_rejected": st.odometry_rejected, "odometry_failed": st.odometry_failed,
                   "odometry_prior_kept": st.odometry_prior_kept,
                   "keyframes_done": st.keyframes_done, "wall_s": float(np.mean([r.wall_s for _, r in runs]))}
            table.append(row)
            print(f"{obj:18s} {name:10s} pose {perr.get('pose_error_mm_mean', float('nan')):.2f} mm "
                  f"mIoU {row['miou']:.3f}+-{row['miou_std']:.3f} cov {row['coverage_miou']:.3f} "
                  f"acc {row['accuracy_mm']:.2f} comp {row['completeness_mm']:.2f} F1@5 {row['f1_5mm']:.3f} "
                  f"F1@10 {row['f1_10mm']:.3f} inst {m0['instances_per_part']} hand-eye {st.hand_eye_refinement} "
                  f"{st.hand_eye_correction_mm:.2f} mm {st.hand_eye_correction_deg:.3f} deg", flush=True)
        del frames
        gc.collect()
    write_results("mapper_objects", {"seed": args.seed, "rows": table})


def main(argv=None) -> None:
    p = argparse.ArgumentParser(prog="python -m benchmarks.mapper", description=__doc__.splitlines()[0])
    p.add_argument("--recording", help="recorded scan folder to replay (default: record a mug scan)")
    p.add_argument("--frames", type=int, default=None, help="replay only the first N frames")
    p.add_argument("--objects", action="store_true", help="per-object accuracy table instead of the speed replay")
    p.add_argument("--object", action="append", help="with --objects: only these objects (repeatable)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scans", default=str(DEFAULT_OBJECT_SCANS), help="with --objects: folder of recorded scans")
    p.add_argument("--segmenter-seeds", type=int, default=3, help="with --objects: map metrics are the mean over "
                                                                  "this many simulated-segmenter seeds")
    p.add_argument("--true-poses", action="store_true", help="with --objects: add a reference row mapped with "
                                                             "the twin's true camera poses")
    args = p.parse_args([] if argv is None else argv)  # `python -m benchmarks` calls main() with no arguments
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)-7s %(name)s: %(message)s",
                        datefmt="%H:%M:%S")
    for noisy in ("roboseg.mapping", "roboseg.perception", "roboseg.scan"):
        logging.getLogger(noisy).setLevel(logging.WARNING)
    if args.objects:
        run_objects(args)
    else:
        run_speed(args)


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
