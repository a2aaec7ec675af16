"""Scan and map behaviours: start the mapper service, scan (frames stream into it), drain, export, coverage, rescan."""

from __future__ import annotations

import logging

import numpy as np
from py_trees.common import Status

from roboseg.errors import SafetyStop
from roboseg.runtime import mapping as rt
from trees import keys
from trees.behaviours.base import JobBehaviour, RoboSegBehaviour

log = logging.getLogger(__name__)

MAP_DIR = "map"
# Independent random streams of a run's scan planning (main scan, then one per rescan).
SCAN_PLANNING_STREAM = 12
RESCAN_PLANNING_STREAM = 13


class StartMapper(JobBehaviour):
    """Load the segmenter and start the mapper service with the discovered parts as its vocabulary.

    pose_source: None = ``mapper.pose_source``; ``kinematic`` for the fallback branch, which first stops (and
    discards) the service of the failed branch and scans again with fresh maps."""

    READS = (keys.PARTS, keys.DISCOVERY)
    WRITES = (keys.MAPPER_STATUS,)
    STAGE = "mapping"
    WORKER = "compute"
    SUMMARY = "segmenter + TSDF/voting service, parts as prompts"

    def __init__(self, name: str, ctx=None, pose_source: str | None = None):
        super().__init__(name, ctx)
        self.pose_source = pose_source

    def start(self):
        ctx = self.ctx
        parts = list(self.get(keys.PARTS))
        discovery = self.get(keys.DISCOVERY)
        old = ctx.mapper
        if old is not None and self.pose_source is None:  # a second round reuses the running service
            return self.succeed("mapper already running")

        def work(job):
            if old is not None:
                job.report("stopping the previous mapper")
                old.stop()
            job.report(f"loading the {ctx.cfg.perception.segmenter.backend} segmenter")
            seg = rt.KeyframeRecorder(ctx.backends.make_segmenter(discovery))
            mapper = rt.make_mapper(ctx.cfg, parts, seg, pose_source=self.pose_source)
            mapper.start()
            return seg, mapper
        return work

    def finish(self, result) -> Status:
        seg, mapper = result
        self.ctx.keyframes, self.ctx.mapper = seg, mapper
        self.set(keys.MAPPER_STATUS, rt.status_dict(mapper))
        sim = " (simulated stand-in)" if seg.simulated else ""
        poses = self.pose_source or self.ctx.cfg.mapper.pose_source
        return self.succeed(f"{seg.name} segmenter{sim}, prompts {self.get(keys.PARTS)}, {poses} poses")


class ScanObject(JobBehaviour):
    """Follow the scan trajectory around the object while every frame streams into the mapper."""

    READS = (keys.SCANS,)
    WRITES = (keys.SCANS,)
    STAGE = "scan"
    MOVES_ARM = True
    SUMMARY = "viewpoint cap, Ruckig trajectory, frames -> mapper"

    def start(self):
        ctx = self.ctx
        if ctx.mapper is None:
            return self.fail("the mapper service is not running")
        rng = np.random.default_rng([ctx.request.seed, SCAN_PLANNING_STREAM])

        def work(job):
            target = ctx.cell.scan_target()
            rec = rt.scan_into_mapper(ctx.cell, ctx.mapper, target, ctx.cfg.scan, ctx.cfg.robot, rng, job)
            if not rec.completed:
                raise SafetyStop(f"the scan was stopped after {rec.frames} frames")
            return rec
        return work

    def finish(self, rec) -> Status:
        self.set(keys.SCANS, list(self.get(keys.SCANS, []) or []) + [rec.to_dict()])
        return self.succeed(f"{rec.views} views, {rec.frames} frames, {rec.duration_s:.1f} s of motion")


class RescanWeakPart(JobBehaviour):
    """Extra viewpoints, closer and all around the weakest target part (or the whole object when the part was
    never seen); frames go into the same running mapper."""

    READS = (keys.SCANS, keys.MAP, keys.WEAK_PART, keys.TARGETS)
    WRITES = (keys.SCANS,)
    STAGE = "rescan"
    MOVES_ARM = True
    SUMMARY = "closer views around the weak part"

    def start(self):
        ctx = self.ctx
        if ctx.mapper is None:
            return self.fail("the mapper service is not running")
        scans = self.get(keys.SCANS, []) or []
        m = self.get(keys.MAP)
        targets = self.get(keys.TARGETS, []) or []
        part = self.get(keys.WEAK_PART) or (targets[0] if targets else None)
        n = len(scans)
        rng = np.random.default_rng([ctx.request.seed, RESCAN_PLANNING_STREAM, n])
        scan_cfg = rt.rescan_config(ctx.cfg.scan, ctx.cfg.run.rescan)

        def work(job):
            fallback = ctx.cell.scan_target()
            target = rt.rescan_target(m, part, fallback) if m is not None else fallback
            rec = rt.scan_into_mapper(ctx.cell, ctx.mapper, target, scan_cfg, ctx.cfg.robot, rng, job,
                                      kind="rescan", part=part)
            if not rec.completed:
                raise SafetyStop(f"the rescan was stopped after {rec.frames} frames")
            return rec
        return work

    def finish(self, rec) -> Status:
        self.set(keys.SCANS, list(self.get(keys.SCANS, []) or []) + [rec.to_dict()])
        return self.succeed(f"rescan around {rec.part!r}: {rec.views} views, {rec.frames} frames")


class DrainMapper(JobBehaviour):
    """Wait for the semantic queue to drain (``run.drain_timeout_s``). A timeout is not fatal: the map goes on with
    the keyframes voted so far, and the feedback says how many were left."""

    READS = ()
    WRITES = (keys.MAPPER_STATUS,)
    STAGE = "mapping"
    WORKER = "compute"
    SUMMARY = "wait for the keyframe queue (timeout)"

    def start(self):
        ctx = self.ctx
        if ctx.mapper is None:
            return self.fail("the mapper service is not running")
        timeout = ctx.cfg.run.drain_timeout_s
        return lambda job: rt.drain(ctx.mapper, timeout, job)

    def finish(self, result) -> Status:
        drained, st = result
        self.set(keys.MAPPER_STATUS, st)
        if not drained:
            msg = (f"semantic queue not drained within {self.ctx.cfg.run.drain_timeout_s:.0f} s; continuing "
                   f"with the keyframes voted so far ({_brief(st)})")
            log.warning(msg)
            return self.succeed(msg)
        return self.succeed(_brief(st))


def _brief(st: dict) -> str:
    keys_ = ("frames_fused", "keyframes_done", "keyframes_queued", "keyframes_dropped")
    return ", ".join(f"{k.replace('_', ' ')} {st[k]}" for k in keys_ if k in st) or "drained"


class ExportMap(JobBehaviour):
    """Snapshot the map and write the map folder (``cloud.ply``, ``instances.json``, ``instance_cloud.ply``)."""

    READS = (keys.MAP_VERSION,)
    WRITES = (keys.MAP, keys.MAP_VERSION)
    STAGE = "mapping"
    WORKER = "compute"
    SUMMARY = "cloud.ply, instances.json, instance_cloud.ply"

    def start(self):
        ctx = self.ctx
        if ctx.mapper is None:
            return self.fail("the mapper service is not running")
        out = ctx.path(MAP_DIR)

        def work(job):
            from roboseg.mapping.io import write_map

            job.report("snapshot")
            m = ctx.mapper.snapshot()
            job.report(f"writing {len(m)} points")
            write_map(out, m)
            return m
        return work

    def finish(self, m) -> Status:
        self.set(keys.MAP, m)
        self.set(keys.MAP_VERSION, int(self.get(keys.MAP_VERSION, 0) or 0) + 1)
        self.ctx.add_artefact("map", self.ctx.run_dir / MAP_DIR)
        parts = {info.part for info in m.instances.values()}
        return self.succeed(f"{len(m)} points, {int(np.count_nonzero(m.labelled_mask))} labelled, "
                            f"{len(m.instances)} instances of {sorted(parts)}")


class ReuseMap(JobBehaviour):
    """Load the map folder of an earlier run (``run.reuse_map``) instead of scanning, and copy it into this run's
    folder. The earlier run must have had the same object and seed (in the twin: the same placement)."""

    READS = (keys.REQUEST, keys.MAP_VERSION)
    WRITES = (keys.MAP, keys.MAP_VERSION)
    STAGE = "mapping"
    WORKER = "compute"
    SUMMARY = "map folder of an earlier run"

    def start(self):
        import json
        import shutil
        from pathlib import Path

        from roboseg.errors import ConfigError
        from roboseg.mapping.io import load_map

        ctx = self.ctx
        src = Path(ctx.cfg.run.reuse_map)
        req = self.get(keys.REQUEST)
        out = ctx.path(MAP_DIR)

        def work(job):
            earlier = src.parent / "result.json"
            if earlier.exists():
                r = json.loads(earlier.read_text())
                if (r.get("object"), r.get("seed")) != (req.object_name, req.seed):
                    raise ConfigError(f"run.reuse_map {src} comes from a run of {r.get('object')!r} with seed "
                                      f"{r.get('seed')}, not {req.object_name!r} with seed {req.seed}: the object "
                                      "would not be where the map says")
            else:
                log.warning("reusing %s without its run's result.json: make sure the object has not moved", src)
            m = load_map(src)
            out.mkdir(parents=True, exist_ok=True)
            for f in src.iterdir():
                if f.is_file():
                    shutil.copy2(f, out / f.name)
            return m
        return work

    def finish(self, m) -> Status:
        self.set(keys.MAP, m)
        self.set(keys.MAP_VERSION, int(self.get(keys.MAP_VERSION, 0) or 0) + 1)
        self.ctx.add_artefact("map", self.ctx.run_dir / MAP_DIR)
        return self.succeed(f"reused {self.ctx.cfg.run.reuse_map}: {len(m)} points, {len(m.instances)} instances")


class CheckPoseTracking(RoboSegBehaviour):
    """With odometry (or fused) poses: FAILURE when more than ``run.max_odometry_bad_share`` of the frames had
    their odometry rejected or failed, so the tree falls back to a scan with kinematic poses."""

    READS = (keys.MAPPER_STATUS,)
    WRITES = ()
    STAGE = "mapping"
    SUMMARY = "odometry accepted on enough frames?"

    def update(self) -> Status:
        st = self.get(keys.MAPPER_STATUS) or {}
        share = rt.odometry_bad_share(st)
        bound = self.ctx.cfg.run.max_odometry_bad_share
        if share is None:
            return self.succeed("no odometry ran")
        msg = (f"odometry rejected or failed on {100 * share:.0f} % of the frames ({st.get('odometry_rejected', 0)} "
               f"rejected, {st.get('odometry_failed', 0)} failed, {st.get('odometry_accepted', 0)} accepted, "
               f"{st.get('odometry_prior_kept', 0)} kept the hand-eye refined prior)")
        if share > bound:
            return self.fail(f"{msg}: more than {100 * bound:.0f} % (run.max_odometry_bad_share)")
        return self.succeed(msg)


class CheckCoverage(RoboSegBehaviour):
    """SUCCESS when every target part has at least ``run.coverage_min_points`` labelled map points; otherwise
    FAILURE naming the weakest part (written for the rescan)."""

    READS = (keys.MAP, keys.TARGETS)
    WRITES = (keys.COVERAGE, keys.WEAK_PART)
    STAGE = "coverage"
    SUMMARY = "labelled points per target part"

    def update(self) -> Status:
        m = self.get(keys.MAP)
        targets = list(self.get(keys.TARGETS, []) or [])
        if m is None:
            return self.fail("no map exported yet")
        cov = rt.part_coverage(m, targets)
        self.set(keys.COVERAGE, cov)
        need = self.ctx.cfg.run.coverage_min_points
        weak = [p for p in targets if cov[p] < need]
        if not weak:
            self.set(keys.WEAK_PART, None)
            return self.succeed(", ".join(f"{p}: {n} points" for p, n in cov.items()))
        worst = min(weak, key=lambda p: cov[p])
        self.set(keys.WEAK_PART, worst)
        return self.fail(f"target part {worst!r} has {cov[worst]} labelled map points (need {need}); "
                         f"coverage {cov}")


class StopMapper(JobBehaviour):
    """Stop the mapper service (it never hangs: the service bounds its own shutdown)."""

    READS = ()
    WRITES = (keys.MAPPER_STATUS,)
    STAGE = "mapping"
    WORKER = "compute"
    SUMMARY = "stop the streams"

    def start(self):
        ctx = self.ctx
        if ctx.mapper is None:
            return self.succeed("not running")
        mapper = ctx.mapper

        def work(job):
            st = mapper.stop()
            return st.to_dict() if hasattr(st, "to_dict") else rt.status_dict(mapper)
        return work

    def finish(self, st) -> Status:
        self.ctx.mapper_stopped = True
        self.set(keys.MAPPER_STATUS, st)
        return self.succeed(_brief(st))
