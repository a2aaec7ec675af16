"""Threads or processes for the mapper's two streams: the measurement behind ``MapperService``'s choice.

``python -m benchmarks.mapper_streams [--recording DIR] [--frames N]`` replays a recorded 640x480 scan (default:
the mug scan of ``benchmarks.mapper``) as fast as possible, nothing dropped, three ways:

- ``geometry_only``: the geometry stream alone (no keyframes): the floor;
- ``threads``: ``MapperService`` as shipped, the semantic stream a second thread of the same process;
- ``process``: the same service with the semantic stream moved into a worker process (``multiprocessing``): each
  keyframe (colour, depth, ground-truth labels, pose) is pickled through a queue, the worker segments and votes in
  its own vote table, which comes back at the end.

Reported per mode: geometry ms per frame (median / p95, wall, inside the geometry thread), total wall time until
both streams are drained, process CPU (parent + worker), and for ``process`` the bytes and time to ship a keyframe.
Results: ``benchmarks/results/mapper_streams.json``. The process variant exists only here, as the measured
alternative; the library keeps threads (see the result's ``verdict``).
"""

from __future__ import annotations

import argparse
import logging
import multiprocessing as mp
import pickle
import resource
import time
from pathlib import Path

import numpy as np

from benchmarks.common import stats_ms, write_results

log = logging.getLogger("benchmarks.mapper_streams")

DEFAULT_FRAMES = 240
POSE_SOURCE = "fused"
_STOP = None  # end-of-stream marker on the worker queue
WORKER_TIMEOUT_S = 600.0  # the worker must hand its vote table back within this [s]


def _children_cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _worker(cfg_json: str, part_names: list[str], prompts: list[str], seed: int, inbox, outbox) -> None:
    """Worker process: segment and vote every keyframe it receives; send back the vote table and timings."""
    from roboseg.mapping.config import MapperConfig
    from roboseg.mapping.service import Keyframe, MapperService
    from roboseg.perception.sim_segmenter import SimSegmenter

    cfg = MapperConfig.model_validate_json(cfg_json)
    svc = MapperService(cfg, segmenter=SimSegmenter(part_names=part_names, seed=seed), prompts=prompts)
    outbox.put("ready")  # start-up (imports) is not part of the measurement
    while True:
        item = inbox.get()
        if item is _STOP:
            break
        frame, T, number, selected_at = pickle.loads(item)
        svc._process_keyframe(Keyframe(frame, T, number, selected_at))
    # The vote table lives in an Open3D hash map (not picklable): its size comes back, enough to check that
    # both variants voted the same keyframes.
    outbox.put(pickle.dumps({"voxels_voted": len(svc.votes), "instances": len(svc.votes.instances),
                             "segment_ms": list(svc.timings["segment_ms"]),
                             "voting_ms": list(svc.timings["voting_ms"])}))


def _process_service_class():
    from roboseg.mapping.service import MapperService

    class ProcessSemanticMapper(MapperService):
        """MapperService whose semantic thread only forwards keyframes to a worker process."""

        def start_worker(self, part_names, seed):
            ctx = mp.get_context("spawn")  # no fork of a process that runs Open3D threads
            self._inbox, self._outbox = ctx.Queue(maxsize=self.cfg.keyframes.queue_size), ctx.Queue()
            self._proc = ctx.Process(target=_worker, args=(self.cfg.model_dump_json(), part_names, self.prompts,
                                                           seed, self._inbox, self._outbox), daemon=True)
            self._proc.start()
            if self._outbox.get(timeout=WORKER_TIMEOUT_S) != "ready":
                raise RuntimeError("the semantic worker process did not start")
            self.ship_ms, self.ship_bytes = [], []

        def _process_keyframe(self, kf):
            t0 = time.perf_counter()
            blob = pickle.dumps((kf.frame, kf.T_base_cam, kf.number, kf.selected_at),
                                protocol=pickle.HIGHEST_PROTOCOL)
            self._inbox.put(blob)  # blocks while the worker is behind: nothing dropped, like a lossless replay
            self.ship_ms.append((time.perf_counter() - t0) * 1e3)
            self.ship_bytes.append(len(blob))
            with self._cv:
                self._st.keyframes_done += 1

        def finish_worker(self):
            self._inbox.put(_STOP)
            out = pickle.loads(self._outbox.get(timeout=WORKER_TIMEOUT_S))
            self._proc.join(30)
            return out

    return ProcessSemanticMapper


def run_mode(mode: str, frames, meta, seed: int = 0) -> dict:
    from roboseg.mapping.config import MapperConfig
    from roboseg.mapping.service import MapperService
    from roboseg.perception.sim_segmenter import SimSegmenter

    cfg = MapperConfig(pose_source=POSE_SOURCE)
    if mode == "geometry_only":
        cfg.keyframes.interval_frames = 10 ** 9
        cfg.keyframes.motion_translation_m = 1e3
        cfg.keyframes.motion_rotation_deg = 1e3
    prompts = list(dict.fromkeys(meta["part_names"]))
    cls = _process_service_class() if mode == "process" else MapperService
    svc = cls(cfg, segmenter=SimSegmenter(part_names=meta["part_names"], seed=seed), prompts=prompts, lossless=True)
    if mode == "process":
        svc.start_worker(meta["part_names"], seed)
    cpu0, child0, t0 = time.process_time(), _children_cpu_s(), time.perf_counter()
    svc.start()
    for f in frames:
        svc.submit(f, block=True)
    svc.flush(600)
    extra = {}
    if mode == "process":
        out = svc.finish_worker()
        extra = {"voxels_voted": out["voxels_voted"], "instances": out["instances"],
                 "segment_ms": stats_ms(np.asarray(out["segment_ms"]) / 1e3),
                 "voting_ms": stats_ms(np.asarray(out["voting_ms"]) / 1e3),
                 "ship_ms": stats_ms(np.asarray(svc.ship_ms) / 1e3),
                 "ship_mb_per_keyframe": float(np.mean(svc.ship_bytes)) / 1e6 if svc.ship_bytes else 0.0}
    wall = time.perf_counter() - t0
    cpu, child = time.process_time() - cpu0, _children_cpu_s() - child0
    st = svc.stop()
    tm = svc.timings
    geo = (np.asarray(tm["pose_ms"]) + np.asarray(tm["integration_ms"])) / 1e3
    if mode != "process":
        extra = {"voxels_voted": len(svc.votes), "instances": len(svc.votes.instances),
                 "segment_ms": stats_ms(np.asarray(tm["segment_ms"]) / 1e3),
                 "voting_ms": stats_ms(np.asarray(tm["voting_ms"]) / 1e3)}
    return {"mode": mode, "frames": len(frames), "frames_fused": st.frames_fused,
            "keyframes_done": st.keyframes_done, "wall_s": wall, "frames_per_s": len(frames) / wall,
            "geometry_ms_per_frame": stats_ms(geo), "process_cpu_s": cpu, "worker_cpu_s": child, **extra}


def main(argv=None) -> None:
    from benchmarks.mapper import DEFAULT_SCAN_DIR, _load_avg, _load_frames, _record

    p = argparse.ArgumentParser(prog="python -m benchmarks.mapper_streams", description=__doc__.splitlines()[0])
    p.add_argument("--recording", help="recorded scan folder (default: the mapper benchmark's mug scan)")
    p.add_argument("--frames", type=int, default=DEFAULT_FRAMES, help="frames replayed per mode")
    args = p.parse_args([] if argv is None else argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)-7s %(name)s: %(message)s",
                        datefmt="%H:%M:%S")
    for noisy in ("roboseg.mapping", "roboseg.perception", "roboseg.scan"):
        logging.getLogger(noisy).setLevel(logging.WARNING)
    rec = Path(args.recording) if args.recording else _record("mug", 0, DEFAULT_SCAN_DIR)
    meta, frames = _load_frames(rec, args.frames)
    rows = []
    for mode in ("geometry_only", "threads", "process", "threads"):  # threads twice: the run-to-run spread
        r = run_mode(mode, frames, meta)
        r["load_avg"] = _load_avg()
        rows.append(r)
        g = r["geometry_ms_per_frame"]
        print(f"{mode:13s}: {r['frames_per_s']:.1f} frames/s to drained, geometry {g['median_ms']:.1f} ms median "
              f"/ {g['p95_ms']:.1f} p95 per frame, CPU {r['process_cpu_s']:.1f} s + worker {r['worker_cpu_s']:.1f} s,"
              f" keyframes {r['keyframes_done']}, voxels voted {r['voxels_voted']}, load {r['load_avg'][:1]}"
              + (f", ship {r['ship_ms']['median_ms']:.1f} ms / {r['ship_mb_per_keyframe']:.1f} MB per keyframe"
                 if mode == "process" else ""), flush=True)
    thr = [r for r in rows if r["mode"] == "threads"]
    proc = next(r for r in rows if r["mode"] == "process")
    best_thr = max(r["frames_per_s"] for r in thr)
    verdict = ("threads" if best_thr >= proc["frames_per_s"] * 0.95 else "process")
    write_results("mapper_streams", {"recording": str(rec), "pose_source": POSE_SOURCE, "rows": rows,
                                     "verdict": verdict,
                                     "verdict_rule": "threads unless the process variant drains >5 % faster"})
    print(f"verdict: {verdict}")


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
