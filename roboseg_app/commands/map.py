"""``roboseg map``: scan an object in the twin (or replay a recording), map it online, export and evaluate.

Writes into ``--out``: ``cloud.ply``, ``instance_cloud.ply``, ``instances.json``, ``map.png`` (the map),
``gt_surface.ply`` + ``meta.json`` (the ground truth, as ``roboseg sim snapshot`` writes them) and
``metrics.json`` (part IoU, coverage IoU, accuracy / completeness / Chamfer in mm, F1 at 5 / 10 mm, the pose
source and the mapper's status counts).
"""

from __future__ import annotations

import json
import logging
import shutil
import time
from pathlib import Path

from roboseg.errors import ConfigError, MapperError, RecordingError

log = logging.getLogger(__name__)

GT_FILE = "gt_surface.ply"
META_FILE = "meta.json"
METRICS_FILE = "metrics.json"


def _segmenter(cfg, part_names: list[str], seed: int):
    from roboseg.perception.segmenter import make_segmenter

    seg_cfg = cfg.perception.segmenter
    if seg_cfg.backend == "sim":
        return make_segmenter(seg_cfg, part_names=list(part_names), seed=seed)
    return make_segmenter(seg_cfg)


def _map_recording(args, cfg, out: Path):
    from roboseg.mapping.pipeline import map_frames
    from roboseg.scan.recording import RecordedCamera

    rec = Path(args.recording)
    cam = RecordedCamera(rec)
    part_names = cam.meta.get("part_names")
    if not part_names:
        raise RecordingError(str(rec), "meta.json has no part_names (needed as the segmenter's prompts)")
    if args.object and cam.meta.get("object") not in (None, args.object):
        raise ConfigError(f"--object {args.object} but the recording is of {cam.meta.get('object')!r}")
    seed = int(cam.meta.get("seed", cfg.seed)) if args.seed is None else int(args.seed)
    seg = _segmenter(cfg, part_names, seed)
    cam.connect()
    try:
        res = map_frames(cam.frames(), cfg.mapper, seg, list(dict.fromkeys(part_names)),
                         flush_timeout_s=args.flush_timeout)
    finally:
        cam.disconnect()
        seg.close()
    for name in (GT_FILE, META_FILE):
        src = rec / name
        if src.exists():
            shutil.copyfile(src, out / name)
        else:
            log.warning("recording %s has no %s: the map cannot be evaluated", rec, name)
    return res, cam.meta.get("object", "?"), seed, part_names


def _map_live_scan(args, cfg, out: Path):
    """Scan in the twin with the mapper fed frame by frame as the camera produces them (online)."""
    from roboseg.mapping.pipeline import MapResult
    from roboseg.mapping.service import MapperService
    from roboseg.sim.scan import GT_SURFACE_POINTS_PER_SCAN, run_sim_scan
    from roboseg.sim.snapshot import gt_surface_points, parts_table, write_gt_surface_ply, write_json
    from roboseg_app.commands.sim import resolve_object, resolve_seed

    spec = resolve_object(args)
    seed = resolve_seed(args, cfg)
    seg = _segmenter(cfg, spec.part_names, seed)
    svc = MapperService(cfg.mapper, segmenter=seg, prompts=spec.unique_part_names).start()
    t0 = time.perf_counter()
    try:
        scan = run_sim_scan(spec, seed=seed, sim=cfg.sim, robot=cfg.robot, camera=cfg.camera, scan=cfg.scan,
                            record_to=args.record, on_frame=svc.submit)
        drained = svc.flush(args.flush_timeout)
        if not drained:
            log.warning("the mapper did not drain within %.0f s; exporting what it has", args.flush_timeout)
        data = svc.snapshot()
    finally:
        status = svc.stop()
        seg.close()
    if status.last_error:
        raise MapperError(status.last_error)
    data.meta["status"] = status.to_dict()
    if svc.hand_eye is not None:
        data.meta["hand_eye_refinement"] = svc.hand_eye_report()
    gt = gt_surface_points(spec, scan.T_base_obj, GT_SURFACE_POINTS_PER_SCAN, rng=seed)
    write_gt_surface_ply(out / GT_FILE, gt.points, gt.part_index, gt.normals)
    write_json(out / META_FILE, {
        "object": spec.name, "source": spec.source, "seed": seed, "simulated": True,
        "part_names": spec.part_names, "parts": parts_table(spec), "T_base_obj": scan.T_base_obj.to_list(),
        "hand_eye_error_m_rad": list(scan.hand_eye_error), "frames": scan.stats.frames,
        "scan_duration_s": scan.stats.duration_s, "views": len(scan.plan.views),
        "gt_surface_points": len(gt.points),
    })
    return MapResult(data, status, time.perf_counter() - t0, drained), spec.name, seed, spec.part_names


def _handler(args) -> int:
    from roboseg.mapping.export import export_map
    from roboseg.metrics import evaluate_map, load_gt_surface
    from roboseg_app.config import config_from_args

    extra = {"mapper": {"pose_source": args.pose_source}} if args.pose_source else None
    cfg = config_from_args(args, extra)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.recording:
        res, obj, seed, part_names = _map_recording(args, cfg, out)
    else:
        res, obj, seed, part_names = _map_live_scan(args, cfg, out)
    st = res.status
    title = (f"{obj} (seed {seed}), pose source {cfg.mapper.pose_source}, {st.keyframes_done} keyframes"
             + (" - SIMULATED segmenter" if cfg.perception.segmenter.backend == "sim" else ""))
    paths = export_map(res.map, out, title=title)
    metrics: dict = {"object": obj, "seed": seed, "pose_source": cfg.mapper.pose_source,
                     "top_k": cfg.mapper.voting.top_k, "segmenter": cfg.perception.segmenter.backend,
                     "segmenter_simulated": cfg.perception.segmenter.backend == "sim", "wall_s": res.wall_s,
                     "drained": res.drained}
    if (out / GT_FILE).exists():
        gt = load_gt_surface(out / GT_FILE, list(part_names))
        metrics.update(evaluate_map(res.map, gt))
    metrics["status"] = st.to_dict()
    metrics["hand_eye_refinement"] = res.map.meta.get("hand_eye_refinement")
    (out / METRICS_FILE).write_text(json.dumps(metrics, indent=2))
    print(f"map of {obj} (seed {seed}, pose source {cfg.mapper.pose_source}): {len(res.map)} points, "
          f"{len(res.map.instances)} instances -> {out}")
    print(f"  frames fused {st.frames_fused}/{st.frames_submitted} (skipped {st.frames_skipped}, dropped "
          f"{st.frames_dropped}), keyframes done {st.keyframes_done} (dropped {st.keyframes_dropped}, failed "
          f"{st.keyframes_failed}), odometry rejected {st.odometry_rejected}")
    if st.hand_eye_refinement != "off":
        print(f"  hand-eye refinement: {st.hand_eye_refinement} from {st.hand_eye_anchors} views, correction "
              f"{st.hand_eye_correction_mm:.2f} mm / {st.hand_eye_correction_deg:.3f} deg")
    if "miou" in metrics:
        per = ", ".join(f"{k} {v:.3f}" for k, v in metrics["iou_per_part"].items())
        print(f"  mIoU {metrics['miou']:.3f} ({per}); coverage mIoU {metrics['coverage_miou']:.3f}")
        print(f"  accuracy {metrics['accuracy_mm']:.2f} mm, completeness {metrics['completeness_mm']:.2f} mm, "
              f"Chamfer {metrics['chamfer_mm']:.2f} mm, F1@5mm {metrics['f1_5mm']:.3f}, "
              f"F1@10mm {metrics['f1_10mm']:.3f}")
    print(f"  picture: {paths['picture']}; metrics: {out / METRICS_FILE}")
    return 0


def register(sub) -> None:
    from roboseg_app.commands.sim import add_object_arguments

    p = sub.add_parser("map", help="scan an object in the twin (or replay a recording) and build its part-labelled "
                                   "map; export and evaluate it")
    add_object_arguments(p)
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    p.add_argument("--pose-source", choices=("kinematic", "odometry", "fused"), default=None,
                   help="camera pose of the geometry stream (default: mapper.pose_source)")
    p.add_argument("--recording", metavar="DIR", default=None,
                   help="replay this recorded scan (from `roboseg sim scan`) instead of scanning")
    p.add_argument("--record", metavar="DIR", default=None, help="also record the live scan into this folder")
    p.add_argument("--flush-timeout", type=float, default=600.0, metavar="S",
                   help="longest wait for the semantic stream after the scan [s]")
    p.set_defaults(handler=_handler)
