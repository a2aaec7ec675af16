"""The mapper service: a geometry stream (every frame -> TSDF) and a semantic stream (keyframes -> voxel votes).

Both streams share one coordinate frame (the robot base) and run concurrently in two threads of one process;
``submit(frame)`` never blocks and the geometry stream never waits for the semantic one:

- **Geometry thread.** Validates each frame, shows it to the online hand-eye refinement (image-based pose
  sources, :mod:`roboseg.mapping.hand_eye`; until the correction settles, frames are held back rather than fused
  with the uncorrected pose: ``status().frames_held``, released by ``flush()``), estimates its pose
  (:mod:`roboseg.mapping.odometry`), fuses it into the TSDF (:mod:`roboseg.mapping.tsdf`) and picks keyframes
  (every ``tau`` frames, or sooner after enough camera motion). Keyframes go into a bounded queue; when it is full the *oldest* queued keyframe is dropped and counted.
- **Semantic thread.** Runs the segmenter on the keyframe's colour image with the part names as prompts,
  back-projects each mask's valid pixels with the keyframe's depth and estimated pose, and votes
  (:mod:`roboseg.mapping.voting`).

Threads, not processes, chosen by measurement (``python -m benchmarks.mapper_streams``: 240 frames of the mug
scan at 640x480, fused poses, replayed as fast as possible with nothing dropped, quiet 2-core machine): geometry
alone 31.8 frames/s (10.4 ms median per frame); semantic stream as a second thread 29.0-30.6 frames/s (10.7-11.9
ms); semantic stream in a worker process 27.2 frames/s (12.5 ms) and 2.7 s more CPU, each keyframe (colour,
depth, labels: 3.4 MB) pickled across. Both variants voted the same 25,275 voxels. The per-frame work is in native
kernels (Open3D integration and odometry, OpenCV, numpy) that release the GIL, so a second process buys no
parallelism and costs the copies.

Bad input (empty or all-invalid depth, frames out of order, a segmenter exception, a mask of the wrong size) is
logged, counted and skipped. A bug in a stream stops the service: its traceback is kept
in ``status().last_error`` and re-raised as :class:`MapperError` by ``submit``, ``flush`` and ``snapshot``.
``stop()`` returns within ``stop_timeout_s`` per stream even if the segmenter hangs (the threads are daemons).
"""

from __future__ import annotations

import collections
import dataclasses
import logging
import threading
import time
import traceback
from dataclasses import dataclass

import numpy as np

from roboseg.camera.frame import RGBDFrame
from roboseg.cell import TABLE_TOP_Z_M
from roboseg.errors import MapperError
from roboseg.geometry.transforms import Transform, rotation_angle
from roboseg.mapping.config import MapperConfig
from roboseg.mapping.hand_eye import HandEyeRefiner
from roboseg.mapping.io import InstanceInfo, MapData
from roboseg.mapping.odometry import PoseTracker
from roboseg.mapping.tsdf import TSDFVolume
from roboseg.mapping.voting import VoxelVotes
from roboseg.perception.segmenter import PartMask, Segmenter
from roboseg.perception.sim_segmenter import ground_truth

log = logging.getLogger(__name__)

_POLL_S = 0.05  # how often idle threads re-check the stop flag
_MAX_TIMING_SAMPLES = 100_000  # per-frame / per-keyframe timings kept for benchmarks


@dataclass
class Keyframe:
    """A frame chosen for segmentation, with the pose the geometry stream fused it with."""

    frame: RGBDFrame
    T_base_cam: Transform
    number: int
    selected_at: float = 0.0  # time.perf_counter() when the geometry stream picked it [s]


@dataclass
class MapperStatus:
    """Counters of the service (a snapshot; ``to_dict`` gives plain JSON types)."""

    running: bool = False
    failed: bool = False
    pose_source: str = "kinematic"
    frames_submitted: int = 0
    frames_fused: int = 0
    frames_dropped: int = 0
    frames_skipped: int = 0
    frames_queued: int = 0
    keyframes_selected: int = 0
    keyframes_done: int = 0
    keyframes_queued: int = 0
    keyframes_in_flight: int = 0
    keyframes_dropped: int = 0
    keyframes_failed: int = 0
    masks_voted: int = 0
    masks_skipped: int = 0
    odometry_accepted: int = 0
    odometry_rejected: int = 0
    odometry_failed: int = 0
    odometry_propagated: int = 0
    odometry_prior_kept: int = 0
    frames_held: int = 0
    hand_eye_refinement: str = "off"
    hand_eye_anchors: int = 0
    hand_eye_correction_mm: float = 0.0
    hand_eye_correction_deg: float = 0.0
    instances: int = 0
    voxels_voted: int = 0
    tsdf_blocks: int = 0
    mean_pose_ms: float = 0.0
    mean_integration_ms: float = 0.0
    mean_segment_ms: float = 0.0
    mean_voting_ms: float = 0.0
    last_warning: str | None = None
    last_error: str | None = None

    @property
    def frames_taken(self) -> int:
        """Frames the geometry stream is done with for now: fused, skipped, dropped, or held for the hand-eye
        refinement (a live caller that waits for this to reach the frames submitted has caught up)."""
        return self.frames_fused + self.frames_skipped + self.frames_dropped + self.frames_held

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


class _Mean:
    __slots__ = ("n", "total")

    def __init__(self):
        self.n, self.total = 0, 0.0

    def add(self, v: float) -> None:
        self.n += 1
        self.total += v

    @property
    def value(self) -> float:
        return self.total / self.n if self.n else 0.0


class MapperService:
    """Online part-level mapping of a scan. ``start()``, ``submit(frame)`` ..., ``flush()``, ``snapshot()``, ``stop()``.

    cfg: the ``mapper`` config section. segmenter: any :class:`Segmenter` (the simulated one reads the keyframe's
    ground-truth labels through :func:`roboseg.perception.sim_segmenter.ground_truth`). prompts: part names.
    """

    def __init__(self, cfg: MapperConfig | None = None, *, segmenter: Segmenter, prompts: list[str],
                 lossless: bool = False):
        self.cfg = cfg or MapperConfig()
        #: Offline replay: the geometry stream waits for room in the keyframe queue instead of dropping the
        #: oldest keyframe, so the result does not depend on machine load. Never for a live camera.
        self.lossless = bool(lossless)
        if not prompts or any(not isinstance(p, str) or not p.strip() for p in prompts):
            raise ValueError(f"the mapper needs a non-empty list of part names as prompts, got {prompts!r}")
        self.prompts = list(dict.fromkeys(prompts))
        self.segmenter = segmenter
        self.tsdf = TSDFVolume(self.cfg.tsdf)
        v = self.cfg.voting
        self.votes = VoxelVotes(self.cfg.tsdf.voxel_size_m, v.top_k, v.min_overlap)
        self.tracker = PoseTracker(self.cfg.pose_source, self.cfg.odometry, self.cfg.tsdf.crop_box_m,
                                   self.cfg.tsdf.depth_min_m, self.cfg.tsdf.depth_max_m)
        #: Online hand-eye refinement (image-based pose sources only: 'kinematic' is FK x hand-eye as calibrated).
        self.hand_eye: HandEyeRefiner | None = None
        if self.cfg.pose_source != "kinematic" and self.cfg.hand_eye.enabled:
            self.hand_eye = HandEyeRefiner(self.cfg.hand_eye, self.cfg.tsdf.crop_box_m,
                                           (self.cfg.tsdf.depth_min_m, self.cfg.tsdf.depth_max_m))
        # Frames held back (not yet fused) until the hand-eye correction settles; holding ends for good once
        # released (settled, buffer full, refused, or a flush()).
        self._held: collections.deque[tuple[RGBDFrame, float]] = collections.deque()
        # Solves run on their own worker thread so a live geometry stream never waits for one (a lossless
        # replay waits, so its result does not depend on machine load).
        self._he_pool = None
        self._he_future = None
        self._he_due = False
        self._holding = self.hand_eye is not None and self.cfg.hand_eye.hold_max_frames > 0
        self._release_requested = False
        self._frames: collections.deque[tuple[RGBDFrame, float]] = collections.deque()  # (frame, submit time)
        self._keyframes: collections.deque[Keyframe] = collections.deque()
        self._cv = threading.Condition()
        self._tsdf_lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._geometry_busy = False
        self._semantic_busy = False
        self._crash: tuple[str, BaseException, str] | None = None
        self._st = MapperStatus(pose_source=self.cfg.pose_source)
        self._pose_ms, self._integ_ms, self._seg_ms, self._vote_ms = _Mean(), _Mean(), _Mean(), _Mean()
        #: Per-frame / per-keyframe timings (ms) and latencies (s), for benchmarks and reports.
        self.timings: dict[str, collections.deque] = {
            k: collections.deque(maxlen=_MAX_TIMING_SAMPLES)
            for k in ("pose_ms", "integration_ms", "frame_latency_s", "segment_ms", "voting_ms",
                      "keyframe_latency_s", "hand_eye_ms")}
        self._last_time: float | None = None
        self._last_index: int | None = None
        self._intrinsics = None
        self._last_kf_pose: Transform | None = None
        self._since_kf = 0
        self._started = False
        self.keyframe_poses: list[tuple[int, Transform]] = []
        self.pose_log: list[tuple[int, str, Transform]] = []
        if getattr(segmenter, "simulated", False):
            log.info("mapper: segmenter %r is a SIMULATED stand-in (ground-truth labels through a noise model)",
                     getattr(segmenter, "name", type(segmenter).__name__))

    # --- lifecycle ------------------------------------------------------------------------------------------
    def start(self) -> "MapperService":
        if self._started:
            raise MapperError("the mapper service was already started (make a new one per scan)")
        self._started = True
        self._st.running = True
        self._threads = [threading.Thread(target=self._run, args=("geometry", self._geometry_loop),
                                          name="mapper-geometry", daemon=True),
                         threading.Thread(target=self._run, args=("semantic", self._semantic_loop),
                                          name="mapper-semantic", daemon=True)]
        for t in self._threads:
            t.start()
        log.info("mapper started: pose source %s, %.1f mm voxels, keyframe every %d frames, top-%d votes",
                 self.cfg.pose_source, self.cfg.tsdf.voxel_size_m * 1e3, self.cfg.keyframes.interval_frames,
                 self.cfg.voting.top_k)
        return self

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()
        return False

    def submit(self, frame: RGBDFrame, *, block: bool = False) -> None:
        """Queue a frame for the geometry stream. Live use (``block=False``) never waits: when the queue is full
        the oldest queued frame is dropped and counted. ``block=True`` (offline replay) waits for room instead."""
        self._raise_if_failed()
        if not self._started or self._stop.is_set():
            raise MapperError("submit() on a mapper that is not running: call start() first (and not after stop())")
        with self._cv:
            while block and len(self._frames) >= self.cfg.frame_queue_size and not self._stop.is_set():
                self._cv.wait(_POLL_S)
                self._raise_if_failed()
            self._st.frames_submitted += 1
            if len(self._frames) >= self.cfg.frame_queue_size:
                self._frames.popleft()
                self._st.frames_dropped += 1
                self._warn(f"geometry stream behind: dropped the oldest queued frame "
                           f"({self._st.frames_dropped} so far)", level=logging.DEBUG)
            self._frames.append((frame, time.perf_counter()))
            self._cv.notify_all()

    def feed(self, camera, *, realtime: bool = False, max_frames: int | None = None) -> int:
        """Submit every frame a :class:`roboseg.interfaces.camera.Camera` yields (a live camera or a
        ``RecordedCamera``); ``realtime`` paces a recording by its timestamps. Returns the number submitted."""
        n = 0
        t0_wall = t0_stamp = None
        for frame in camera.frames():
            if realtime:
                if t0_wall is None:
                    t0_wall, t0_stamp = time.perf_counter(), frame.timestamp
                delay = (frame.timestamp - t0_stamp) - (time.perf_counter() - t0_wall)
                if delay > 0:
                    time.sleep(delay)
            self.submit(frame)
            n += 1
            if max_frames is not None and n >= max_frames:
                break
        return n

    def flush(self, timeout: float | None = None) -> bool:
        """Wait until every queued frame is fused and every queued keyframe voted. True if drained in time."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cv:
            self._release_requested = True  # frames held for the hand-eye refinement are fused now
            self._cv.notify_all()
            while True:
                self._raise_if_failed()
                idle = (not self._frames and not self._keyframes and not self._geometry_busy
                        and not self._semantic_busy and not self._held)
                if idle:
                    return True
                if not any(t.is_alive() for t in self._threads):
                    return False
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return False
                self._cv.wait(_POLL_S if remaining is None else min(remaining, _POLL_S))

    def stop(self, timeout: float | None = None) -> MapperStatus:
        """Stop both streams now (queued frames/keyframes are discarded: call ``flush`` first to keep them).

        Returns within ``timeout`` (default ``stop_timeout_s``) per stream even if the segmenter is stuck.
        Never raises for a stream crash: read ``status().last_error`` (or call :meth:`raise_if_failed`).
        """
        timeout = self.cfg.stop_timeout_s if timeout is None else timeout
        self._stop.set()
        with self._cv:
            self._cv.notify_all()
        for t in self._threads:
            t.join(timeout)
            if t.is_alive():
                self._warn(f"{t.name} did not stop within {timeout:.1f} s (left running as a daemon thread; "
                           f"a segmenter call that never returns?)")
        if self._he_pool is not None:
            self._he_pool.shutdown(wait=False, cancel_futures=True)
        with self._cv:
            dropped_frames, dropped_kf = len(self._frames) + len(self._held), len(self._keyframes)
            self._frames.clear()
            self._held.clear()
            self._keyframes.clear()
            self._st.frames_dropped += dropped_frames
            self._st.keyframes_dropped += dropped_kf
            self._st.running = False
        if dropped_frames or dropped_kf:
            log.info("mapper stopped with %d frames and %d keyframes unprocessed", dropped_frames, dropped_kf)
        return self.status()

    def status(self) -> MapperStatus:
        with self._cv:
            st = dataclasses.replace(self._st)
            st.frames_queued = len(self._frames)
            st.frames_held = len(self._held)
            st.keyframes_queued = len(self._keyframes)
            st.keyframes_in_flight = int(self._semantic_busy)
        st.odometry_accepted = self.tracker.accepted
        st.odometry_rejected = self.tracker.rejected
        st.odometry_failed = self.tracker.failed
        st.odometry_propagated = self.tracker.propagated
        st.odometry_prior_kept = self.tracker.prior_kept
        he = self.hand_eye
        if he is not None:
            st.hand_eye_anchors = len(he.anchors)
            st.hand_eye_refinement = ("refused" if he.refused else "settled" if he.settled
                                      else "estimating" if self._holding else "not settled")
            if he.correction is not None:
                st.hand_eye_correction_mm = float(np.linalg.norm(he.correction.translation) * 1e3)
                st.hand_eye_correction_deg = float(np.degrees(rotation_angle(he.correction.rotation)))
        st.instances = len(self.votes.instances)
        st.voxels_voted = len(self.votes)
        st.tsdf_blocks = self.tsdf.num_blocks
        st.mean_pose_ms = self._pose_ms.value
        st.mean_integration_ms = self._integ_ms.value
        st.mean_segment_ms = self._seg_ms.value
        st.mean_voting_ms = self._vote_ms.value
        if self._crash is not None:
            st.failed = True
            st.last_error = f"{self._crash[0]} stream crashed: {self._crash[1]!r}\n{self._crash[2]}"
        return st

    def hand_eye_report(self) -> dict | None:
        """The hand-eye refinement's last estimate (correction, sd, anchors, settled), or None when it is off."""
        if self.hand_eye is None:
            return None
        est = self.hand_eye.estimate
        out = {"state": self.status().hand_eye_refinement, "anchors": len(self.hand_eye.anchors)}
        if est is not None:
            out.update(est.to_dict())
        applied = self.hand_eye.correction
        out["applied"] = None if applied is None else applied.to_list()
        return out

    def raise_if_failed(self) -> None:
        """Raise :class:`MapperError` with the traceback if a stream crashed."""
        self._raise_if_failed()

    def _raise_if_failed(self) -> None:
        if self._crash is not None:
            stream, exc, tb = self._crash
            raise MapperError(f"the mapper's {stream} stream crashed: {exc!r}\n{tb}") from exc

    def _warn(self, message: str, level: int = logging.WARNING) -> None:
        log.log(level, "mapper: %s", message)
        self._st.last_warning = message

    def _run(self, stream: str, loop) -> None:
        try:
            loop()
        except BaseException as exc:  # a bug: keep the traceback for the caller, stop the other stream
            tb = traceback.format_exc()
            log.error("mapper %s stream crashed:\n%s", stream, tb)
            self._crash = (stream, exc, tb)
            self._stop.set()
        finally:
            with self._cv:
                if stream == "geometry":
                    self._geometry_busy = False
                else:
                    self._semantic_busy = False
                self._cv.notify_all()

    # --- geometry stream --------------------------------------------------------------------------------------
    def _geometry_loop(self) -> None:
        while not self._stop.is_set():
            with self._cv:
                while not self._frames and not self._stop.is_set() and not (self._release_requested and self._held):
                    self._cv.wait(_POLL_S)
                if self._stop.is_set():
                    return
                self._geometry_busy = True
                if not self._frames:  # flush() with frames held for the hand-eye refinement: fuse them now
                    item = None
                else:
                    item = self._frames.popleft()
            try:
                if item is None:
                    self._hand_eye_finish()
                    self._release_held("flush() requested")
                else:
                    self._process_frame(*item)
            finally:
                with self._cv:
                    self._geometry_busy = False
                    self._cv.notify_all()

    def _check_frame(self, frame: RGBDFrame) -> str | None:
        """Why a frame cannot be fused, or None."""
        if not isinstance(frame, RGBDFrame):
            return f"not an RGBDFrame ({type(frame).__name__})"
        if self._intrinsics is not None and frame.intrinsics != self._intrinsics:
            return (f"intrinsics changed mid-scan ({frame.intrinsics.width}x{frame.intrinsics.height} after "
                    f"{self._intrinsics.width}x{self._intrinsics.height})")
        if self._last_time is not None and frame.timestamp <= self._last_time:
            return (f"out of order (timestamp {frame.timestamp:.3f} s after {self._last_time:.3f} s, "
                    f"index {frame.index} after {self._last_index})")
        if not np.all(np.isfinite(frame.T_base_cam.matrix)):
            return "its camera pose is not finite"
        d = frame.depth
        valid = np.count_nonzero(np.isfinite(d) & (d >= self.cfg.tsdf.depth_min_m) & (d <= self.cfg.tsdf.depth_max_m))
        if valid < self.cfg.min_valid_depth_fraction * d.size:
            return (f"only {valid} of {d.size} depth pixels are valid within "
                    f"[{self.cfg.tsdf.depth_min_m}, {self.cfg.tsdf.depth_max_m}] m (empty or all-invalid depth)")
        return None

    def _process_frame(self, frame: RGBDFrame, submitted_at: float) -> None:
        problem = self._check_frame(frame)
        if problem is not None:
            with self._cv:
                self._st.frames_skipped += 1
            self._warn(f"skipped frame {getattr(frame, 'index', '?')}: {problem}")
            return
        self._intrinsics = frame.intrinsics
        self._last_time, self._last_index = frame.timestamp, frame.index
        if self.hand_eye is not None:
            t_he = time.perf_counter()
            self._hand_eye_step(frame)
            self.timings["hand_eye_ms"].append((time.perf_counter() - t_he) * 1e3)
        if self._holding:
            he = self.hand_eye
            # A flush() releases the held frames once every queued frame has been seen by the refinement.
            flushing = self._release_requested and not self._frames
            applied = self.tracker.hand_eye is not None  # not he.settled: a solve thread may set it any time
            if not (applied or he.refused or flushing):
                if len(self._held) < self.cfg.hand_eye.hold_max_frames:
                    with self._cv:
                        self._held.append((frame, submitted_at))
                    return
                self._warn(f"hand-eye refinement has not settled after {len(self._held)} frames "
                           f"({len(he.anchors)} anchor views; the scan may not rotate the camera enough): "
                           f"fusing with the calibrated hand-eye")
            if flushing:
                self._hand_eye_finish()
            self._release_held("settled" if self.tracker.hand_eye is not None else "refused" if he.refused
                               else "flush() before it settled")
        self._fuse(frame, submitted_at)

    def _hand_eye_step(self, frame: RGBDFrame | None) -> None:
        """Offer a frame to the refinement, start a solve when one is due and none runs, apply finished ones."""
        he = self.hand_eye
        if frame is not None and he.add(frame):
            self._he_due = True
        if self._he_future is not None and self._he_future.done():
            self._he_future.result()  # a bug in the solve raises here, in the geometry stream
            self._he_future = None
        if self._he_due and self._he_future is None:
            if self._he_pool is None:
                import concurrent.futures

                self._he_pool = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="mapper-hand-eye")
            self._he_due = False
            self._he_future = self._he_pool.submit(he.solve)
            if self.lossless:
                self._he_future.result()
                self._he_future = None
        self._apply_hand_eye()

    def _hand_eye_finish(self) -> None:
        """Before a flush releases held frames: wait for the solve in flight, run the one still due, apply."""
        if self._he_future is not None:
            self._he_future.result()
            self._he_future = None
        if self._he_due:
            self._he_due = False
            self.hand_eye.solve()
        self.hand_eye.finalize()
        self._apply_hand_eye()

    def _apply_hand_eye(self) -> None:
        """Hand the refinement's applied correction to the pose tracker when it changed."""
        D = self.hand_eye.correction
        if D is not None and D is not self.tracker.hand_eye:
            self.tracker.set_hand_eye(D)

    def _release_held(self, why: str) -> None:
        """Fuse the frames held for the hand-eye refinement (in order) and stop holding."""
        self._holding = False
        if self._held:
            log.info("mapper: fusing %d frames held for the hand-eye refinement (%s)", len(self._held), why)
        while self._held:
            with self._cv:
                frame, submitted_at = self._held.popleft()
            self._fuse(frame, submitted_at)

    def _fuse(self, frame: RGBDFrame, submitted_at: float) -> None:
        t0 = time.perf_counter()
        est = self.tracker.update(frame)
        t1 = time.perf_counter()
        depth, colour, intr = self.tsdf.prepare(frame.depth, frame.colour, frame.intrinsics)
        with self._tsdf_lock:
            self.tsdf.integrate(depth, colour, intr, est.T_base_cam)
        t2 = time.perf_counter()
        self._pose_ms.add((t1 - t0) * 1e3)
        self._integ_ms.add((t2 - t1) * 1e3)
        self.timings["pose_ms"].append((t1 - t0) * 1e3)
        self.timings["integration_ms"].append((t2 - t1) * 1e3)
        self.timings["frame_latency_s"].append(t2 - submitted_at)
        self.pose_log.append((frame.index, est.status, est.T_base_cam))
        with self._cv:
            self._st.frames_fused += 1
        self._maybe_keyframe(frame, est.T_base_cam)

    def _maybe_keyframe(self, frame: RGBDFrame, T: Transform) -> None:
        kc = self.cfg.keyframes
        self._since_kf += 1
        due = self._last_kf_pose is None or self._since_kf >= kc.interval_frames
        if not due:
            dt, dr = self._last_kf_pose.distance(T)
            due = dt >= kc.motion_translation_m or dr >= np.radians(kc.motion_rotation_deg)
        if not due:
            return
        self._since_kf = 0
        self._last_kf_pose = T
        with self._cv:
            self._st.keyframes_selected += 1
            kf = Keyframe(frame, T, self._st.keyframes_selected - 1, time.perf_counter())
            while self.lossless and len(self._keyframes) >= kc.queue_size and not self._stop.is_set():
                self._cv.wait(_POLL_S)
            if len(self._keyframes) >= kc.queue_size:
                old = self._keyframes.popleft()
                self._st.keyframes_dropped += 1
                log.debug("semantic stream behind: dropped keyframe %d (frame %d)", old.number, old.frame.index)
            self._keyframes.append(kf)
            self._cv.notify_all()

    # --- semantic stream --------------------------------------------------------------------------------------
    def _semantic_loop(self) -> None:
        while not self._stop.is_set():
            with self._cv:
                while not self._keyframes and not self._stop.is_set():
                    self._cv.wait(_POLL_S)
                if self._stop.is_set():
                    return
                kf = self._keyframes.popleft()
                self._semantic_busy = True
                self._cv.notify_all()  # a lossless geometry stream may be waiting for room
            try:
                self._process_keyframe(kf)
            finally:
                with self._cv:
                    self._semantic_busy = False
                    self._cv.notify_all()

    def _segment(self, kf: Keyframe) -> list[PartMask] | None:
        t0 = time.perf_counter()
        try:
            seg_frame = getattr(self.segmenter, "segment_frame", None)
            if seg_frame is not None:
                masks = seg_frame(kf.frame, list(self.prompts))
            else:
                with ground_truth(kf.frame.labels):
                    masks = self.segmenter.segment(kf.frame.colour, list(self.prompts))
        except Exception as exc:  # a failing model is bad input to the map, not a crash of the service
            with self._cv:
                self._st.keyframes_failed += 1
            self._warn(f"segmenter failed on keyframe {kf.number} (frame {kf.frame.index}): {exc!r}; skipped")
            return None
        self._seg_ms.add((time.perf_counter() - t0) * 1e3)
        self.timings["segment_ms"].append((time.perf_counter() - t0) * 1e3)
        return list(masks or [])

    def _process_keyframe(self, kf: Keyframe) -> None:
        masks = self._segment(kf)
        if masks is None:
            return
        if self._stop.is_set():  # stopped while the segmenter ran: the keyframe is abandoned
            with self._cv:
                self._st.keyframes_dropped += 1
            return
        t0 = time.perf_counter()
        voted, skipped = self._vote(kf, masks)
        self._vote_ms.add((time.perf_counter() - t0) * 1e3)
        self.timings["voting_ms"].append((time.perf_counter() - t0) * 1e3)
        self.timings["keyframe_latency_s"].append(time.perf_counter() - kf.selected_at)
        self.keyframe_poses.append((kf.frame.index, kf.T_base_cam))
        with self._cv:
            self._st.keyframes_done += 1
            self._st.masks_voted += voted
            self._st.masks_skipped += skipped

    def _keyframe_points(self, kf: Keyframe) -> tuple[np.ndarray, np.ndarray, int]:
        """Base-frame points (h', w', 3) of the stride-subsampled pixel grid and their validity (h', w')."""
        s = self.cfg.voting.pixel_stride
        intr = kf.frame.intrinsics
        d = np.nan_to_num(kf.frame.depth[::s, ::s], nan=0.0, posinf=0.0)
        rows = np.arange(0, intr.height, s, dtype=np.float64)
        cols = np.arange(0, intr.width, s, dtype=np.float64)
        x = (cols[None, :] - intr.cx) / intr.fx * d
        y = (rows[:, None] - intr.cy) / intr.fy * d
        p_cam = np.stack([x, y, d.astype(np.float64)], axis=-1)
        p = p_cam @ kf.T_base_cam.rotation.T + kf.T_base_cam.translation
        t = self.cfg.tsdf
        valid = (d >= t.depth_min_m) & (d <= t.depth_max_m)
        valid &= np.all((p >= self.tsdf.crop_lo) & (p <= self.tsdf.crop_hi), axis=-1)
        return p, valid, s

    def _vote(self, kf: Keyframe, masks: list[PartMask]) -> tuple[int, int]:
        vc = self.cfg.voting
        h, w = kf.frame.depth.shape
        p, valid, s = self._keyframe_points(kf)
        entries: list[tuple[str, np.ndarray]] = []
        covered = np.zeros((h, w), bool)
        skipped = 0
        for m in masks:
            mask = np.asarray(getattr(m, "mask", None))
            problem = None
            if mask.shape != (h, w):
                problem = f"mask of size {mask.shape} for a {(h, w)} image"
            elif m.label not in self.prompts:
                problem = f"label {m.label!r} is not one of the prompts {self.prompts}"
            if problem is not None:
                skipped += 1
                self._warn(f"keyframe {kf.number}: skipped a mask: {problem}")
                continue
            mask = mask.astype(bool, copy=False)
            covered |= mask
            if float(m.score) < vc.min_score:  # a weak detection: neither a part vote nor background
                skipped += 1
                continue
            if np.count_nonzero(mask) < vc.min_mask_pixels:
                skipped += 1
                continue
            sel = mask[::s, ::s] & valid
            if not sel.any():
                skipped += 1
                continue
            entries.append((m.label, self.votes.voxel_keys(p[sel])))
        background = None
        if vc.background_votes and covered.any():
            # Only near the masks: bleed and spurious blobs happen there; the far table needs no votes.
            import cv2

            r = vc.background_margin_px
            near = cv2.dilate(covered.astype(np.uint8), np.ones((2 * r + 1, 2 * r + 1), np.uint8)).astype(bool)
            sel = valid & (near & ~covered)[::s, ::s]
            if sel.any():
                background = self.votes.voxel_keys(p[sel])
        if entries or background is not None:
            self.votes.vote_masks(entries, background, keyframe=kf.number)
        return len(entries), skipped

    # --- output -------------------------------------------------------------------------------------------------
    def snapshot(self) -> MapData:
        """The map as it stands: TSDF surface points (base frame) with colours, instance ids and the instance table.

        Safe while the streams run (the geometry stream pauses for the extraction).
        """
        self._raise_if_failed()
        with self._tsdf_lock:
            pts, col = self.tsdf.extract()
        return build_map(pts, col, self.votes, self.cfg, meta={"status": self.status().to_dict()})


def build_map(points: np.ndarray, colours: np.ndarray, votes: VoxelVotes, cfg: MapperConfig,
              meta: dict | None = None) -> MapData:
    """Label TSDF surface points with the vote winners; instances winning too few voxels are dropped."""
    vc = cfg.voting
    dropped = votes.small_instances(vc.min_instance_voxels, vc.min_instance_fraction,
                                    min_z_m=TABLE_TOP_Z_M + cfg.table_margin_m)
    ids = votes.label_points(points, search_radius_m=vc.label_search_radius_m, exclude=dropped)
    voxels = votes.voxel_counts(dropped)
    instances = {i: InstanceInfo(i, inst.part, inst.votes, voxels.get(i, 0))
                 for i, inst in votes.instances.items() if i not in dropped}
    present = set(np.unique(ids).tolist()) - {-1}
    missing = present - set(instances)
    if missing:  # cannot happen unless the exclusion and the look-up disagree; never export unknown ids
        ids = np.where(np.isin(ids, list(missing)), -1, ids).astype(np.int32)
    if dropped:
        log.info("map: dropped %d instance(s) winning fewer than %d voxels above the table or %.0f%% of their "
                 "part's largest instance: %s", len(dropped), vc.min_instance_voxels, 100 * vc.min_instance_fraction,
                 sorted(dropped))
    m = dict(meta or {})
    m.update({"pose_source": cfg.pose_source, "voxel_size_m": cfg.tsdf.voxel_size_m, "top_k": vc.top_k,
              "dropped_instances": sorted(dropped), "table_top_z_m": TABLE_TOP_Z_M})
    return MapData(points, colours, ids, instances, m)
