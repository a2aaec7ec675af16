"""Intel RealSense (D435i) through pyrealsense2: live streams, recordings, kinematic poses per frame.

- Streams: colour (rgb8) and depth (z16), 640x480 @ 30 Hz by default, depth aligned to colour with the SDK's
  ``rs.align``; intrinsics come from the colour stream profile; depth in metres from the sensor's depth units.
- Frames are read from one frame queue per sensor and paired by timestamp (half a frame period), then bundled
  into a frameset for alignment, so the same code serves a live camera, a ``software_device`` (tests, simulated
  injection) and a playback device (``.bag`` / ``.db3`` recordings; librealsense >= 2.58 records ROS 2 ``.db3``).
- Timestamps: the frame's hardware timestamp (ms) in its domain. ``global_time`` and ``system_time`` are host
  epoch milliseconds; for the raw ``hardware_clock`` the offset to the host clock is estimated from the first frame.
- Kinematic pose: each frame gets the joint positions interpolated from a :class:`JointStateBuffer` at its
  timestamp (host seconds), and ``T_base_cam`` = FK x hand-eye of those joints. Without a joint source a fixed
  ``T_base_cam`` must be given (e.g. for a recording of a static camera).

pyrealsense2 is imported only when a camera is built.
"""

from __future__ import annotations

import bisect
import logging
import threading
import time
from collections import deque
from pathlib import Path

import numpy as np

from roboseg.camera.frame import RGBDFrame
from roboseg.camera.intrinsics import CameraIntrinsics
from roboseg.errors import DeviceError, MissingDependencyError, RecordingError
from roboseg.geometry.transforms import Transform
from roboseg.interfaces.camera import Camera

log = logging.getLogger(__name__)

DEFAULT_WIDTH, DEFAULT_HEIGHT, DEFAULT_FPS = 640, 480, 30
QUEUE_CAPACITY = 32
RECORDING_SUFFIXES = (".bag", ".db3")
# A frame whose timestamp lies this far (s) outside the joint-state history cannot be given a pose.
JOINT_EXTRAPOLATION_LIMIT_S = 0.05


def _rs():
    try:
        import pyrealsense2 as rs
    except ImportError:
        raise MissingDependencyError("pyrealsense2", backend="realsense camera",
                                     install="pip install pyrealsense2") from None
    return rs


class JointStateBuffer:
    """Timestamped joint positions (host seconds, rad), linearly interpolated at any time in its window."""

    def __init__(self, maxlen: int = 4096):
        self._t: deque[float] = deque(maxlen=maxlen)
        self._q: deque[np.ndarray] = deque(maxlen=maxlen)
        self._lock = threading.Lock()

    def add(self, t: float, q) -> None:
        q = np.asarray(q, dtype=np.float64).reshape(6)
        with self._lock:
            if self._t and t <= self._t[-1]:
                if t == self._t[-1]:
                    self._q[-1] = q
                    return
                raise ValueError(f"joint states must come in time order: {t} after {self._t[-1]} s")
            self._t.append(float(t))
            self._q.append(q)

    def __len__(self) -> int:
        return len(self._t)

    def at(self, t: float) -> np.ndarray:
        """Joint positions at host time ``t`` (s). Raises DeviceError outside the buffered window (+ tolerance)."""
        with self._lock:
            if not self._t:
                raise DeviceError("no joint states recorded yet: cannot give the camera frame a pose")
            ts = list(self._t)
            if t < ts[0] - JOINT_EXTRAPOLATION_LIMIT_S or t > ts[-1] + JOINT_EXTRAPOLATION_LIMIT_S:
                raise DeviceError(f"frame time {t:.3f} s is outside the joint-state history [{ts[0]:.3f}, "
                                  f"{ts[-1]:.3f}] s: the arm and camera clocks disagree or the arm is not polled")
            i = bisect.bisect_left(ts, t)
            if i <= 0:
                return self._q[0].copy()
            if i >= len(ts):
                return self._q[-1].copy()
            w = (t - ts[i - 1]) / (ts[i] - ts[i - 1])
            return (1.0 - w) * self._q[i - 1] + w * self._q[i]


class JointStatePoller:
    """A background thread that samples ``arm.joint_positions()`` into a JointStateBuffer at ``rate_hz``."""

    def __init__(self, arm, buffer: JointStateBuffer, rate_hz: float = 125.0, clock=time.time):
        self.arm, self.buffer, self.period = arm, buffer, 1.0 / rate_hz
        self.clock = clock
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="joint-state-poller", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.buffer.add(self.clock(), self.arm.joint_positions())
            self._stop.wait(self.period)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)


class RealSenseCamera(Camera):
    """A RealSense colour + depth stream as a :class:`Camera`.

    Exactly one source: ``serial`` (a connected camera; None = the first one found), ``recording`` (a .bag/.db3
    file, played back as fast as it is read, ``read()`` returns None at its end) or ``device`` (any rs.device,
    e.g. a ``software_device`` fed by the caller).
    Pose: ``joint_source`` (JointStateBuffer or callable t -> q) with ``robot_model`` (FK with its hand-eye ``cam``
    frame), or a fixed ``T_base_cam``.
    """

    backend = "realsense"
    name = "camera"

    def __init__(self, *, serial: str | None = None, recording: str | Path | None = None, device=None,
                 width: int = DEFAULT_WIDTH, height: int = DEFAULT_HEIGHT, fps: int = DEFAULT_FPS,
                 joint_source=None, robot_model=None, T_base_cam: Transform | None = None,
                 record_to: str | Path | None = None):
        if sum(x is not None for x in (recording, device)) > 1 or (serial is not None and
                                                                    (recording is not None or device is not None)):
            raise ValueError("give one camera source: serial=, recording= or device=")
        if joint_source is not None and robot_model is None:
            from roboseg.robot.model import RobotModel

            robot_model = RobotModel()
        if joint_source is None and T_base_cam is None:
            raise ValueError("a camera frame needs a pose: pass joint_source= (with robot_model=) or a fixed "
                             "T_base_cam=")
        if recording is not None:
            recording = Path(recording)
            if recording.suffix not in RECORDING_SUFFIXES:
                raise RecordingError(str(recording), f"expected a RealSense recording ({', '.join(RECORDING_SUFFIXES)})")
            if not recording.exists():
                raise RecordingError(str(recording), "file not found")
        self.serial, self.recording, self._device_in = serial, recording, device
        self.width, self.height, self.fps = width, height, fps
        self.joint_source, self.robot_model, self.fixed_pose = joint_source, robot_model, T_base_cam
        self.record_to = record_to
        self._rs = None
        self._device = None
        self._sensors: list = []
        self._queues: dict[str, object] = {}
        self._pending: dict[str, deque] = {}
        self._align = None
        self._intrinsics: CameraIntrinsics | None = None
        self._depth_scale = 0.001
        self._index = 0
        self._hw_offset_s: float | None = None
        self._recorder = None
        self.dropped_frames = 0

    # --- lifecycle ---------------------------------------------------------------------------------------
    def connect(self) -> None:
        if self._device is not None:
            return
        rs = self._rs = _rs()
        if self._device_in is not None:
            dev = self._device_in
        elif self.recording is not None:
            ctx = rs.context()
            dev = ctx.load_device(str(self.recording))
            dev.as_playback().set_real_time(False)  # deliver every frame, as fast as they are read
        else:
            ctx = rs.context()
            devices = list(ctx.query_devices())
            if self.serial is not None:
                devices = [d for d in devices if d.get_info(rs.camera_info.serial_number) == self.serial]
            if not devices:
                raise DeviceError(f"no RealSense camera{' ' + self.serial if self.serial else ''} connected (check "
                                  "the USB 3 cable and `rs-enumerate-devices`)")
            dev = devices[0]
        if self.record_to is not None:
            self._recorder = rs.recorder(str(self.record_to), dev)
            dev = self._recorder
        self._device = dev
        self._open_streams(dev)
        log.info("RealSense %s started: %dx%d @ %d Hz, depth aligned to colour", self._describe(),
                 self._intrinsics.width, self._intrinsics.height, self.fps)

    def _describe(self) -> str:
        if self.recording is not None:
            return f"recording {self.recording}"
        try:
            return f"camera {self._device.get_info(self._rs.camera_info.serial_number)}"
        except RuntimeError:
            return "device"

    def _open_streams(self, dev) -> None:
        rs = self._rs
        want = {"depth": (rs.stream.depth, rs.format.z16), "colour": (rs.stream.color, rs.format.rgb8)}
        found = {}
        for sensor in dev.query_sensors():
            for p in sensor.get_stream_profiles():
                for key, (stream, fmt) in want.items():
                    if key in found or p.stream_type() != stream or p.format() != fmt:
                        continue
                    vp = p.as_video_stream_profile()
                    live = self.recording is None
                    if live and (vp.width() != self.width or vp.height() != self.height or p.fps() != self.fps):
                        continue
                    found[key] = (sensor, p)
        missing = [k for k in want if k not in found]
        if missing:
            raise DeviceError(f"RealSense {self._describe()} offers no {' / '.join(missing)} stream at "
                              f"{self.width}x{self.height} @ {self.fps} Hz (rgb8 colour, z16 depth)")
        by_sensor: dict[int, tuple] = {}
        for key, (sensor, p) in found.items():
            by_sensor.setdefault(id(sensor), (sensor, []))[1].append((key, p))
        for sensor, items in by_sensor.values():
            sensor.open([p for _k, p in items])
            queue = rs.frame_queue(QUEUE_CAPACITY, keep_frames=True)
            sensor.start(queue)
            self._sensors.append(sensor)
            for key, _p in items:
                self._queues[key] = queue
                self._pending[key] = deque()
            if sensor.is_depth_sensor():
                self._depth_scale = float(sensor.as_depth_sensor().get_depth_scale())
        ci = found["colour"][1].as_video_stream_profile().get_intrinsics()
        self._intrinsics = CameraIntrinsics(ci.width, ci.height, ci.fx, ci.fy, ci.ppx, ci.ppy)
        self._align = rs.align(rs.stream.color)
        self._bundler_out = rs.frame_queue(2, keep_frames=True)

    def disconnect(self) -> None:
        for s in self._sensors:
            try:
                s.stop()
                s.close()
            except RuntimeError as exc:
                log.debug("closing sensor: %s", exc)
        self._sensors, self._queues, self._pending = [], {}, {}
        if self._recorder is not None:
            self._recorder.pause()
            self._recorder = None
        self._device = None

    @property
    def is_connected(self) -> bool:
        return self._device is not None

    @property
    def intrinsics(self) -> CameraIntrinsics:
        if self._intrinsics is None:
            raise DeviceError("camera not connected: intrinsics come from the stream profile")
        return self._intrinsics

    @property
    def depth_scale(self) -> float:
        return self._depth_scale

    # --- frames ------------------------------------------------------------------------------------------
    def _pull(self, key: str, timeout_ms: int) -> bool:
        ok, f = self._queues[key].try_wait_for_frame(timeout_ms)
        if ok:
            stype = f.get_profile().stream_type()
            real_key = "depth" if stype == self._rs.stream.depth else "colour"
            self._pending[real_key].append(f)
        return ok

    def _pair(self, timeout_s: float):
        """Oldest (depth, colour) pair whose timestamps agree within half a frame period."""
        tol_ms = 500.0 / self.fps
        deadline = time.monotonic() + timeout_s
        while True:
            d, c = self._pending["depth"], self._pending["colour"]
            while d and c:
                dt = d[0].get_timestamp() - c[0].get_timestamp()
                if abs(dt) <= tol_ms:
                    return d.popleft(), c.popleft()
                (d if dt < 0 else c).popleft()  # the older one has no partner any more
                self.dropped_frames += 1
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            key = "depth" if not d else "colour"
            if not self._pull(key, max(1, int(min(remaining, 0.1) * 1000))) and self._at_end():
                return None

    def _at_end(self) -> bool:
        if self.recording is None:
            return False
        status = self._device.as_playback().current_status() if hasattr(self._device, "as_playback") else None
        return status == self._rs.playback_status.stopped

    def _bundle(self, depth, colour):
        """A frameset of the two frames (for rs.align), built in a processing block."""
        rs = self._rs

        def make(frame, source):
            source.frame_ready(source.allocate_composite_frame([depth, colour]))

        block = rs.processing_block(make)
        block.start(self._bundler_out)
        block.invoke(depth)
        ok, fs = self._bundler_out.try_wait_for_frame(1000)
        if not ok:
            raise DeviceError("could not bundle the depth and colour frames")
        return fs.as_frameset()

    def read(self, timeout_s: float = 1.0) -> RGBDFrame | None:
        if self._device is None:
            raise DeviceError("camera not connected; call connect() or use it in a `with` block")
        pair = self._pair(timeout_s)
        if pair is None:
            if self.recording is not None:
                return None
            raise DeviceError(f"no frames from the RealSense within {timeout_s} s (USB bandwidth? another process "
                              "using the camera?)")
        depth_f, colour_f = pair
        aligned = self._align.process(self._bundle(depth_f, colour_f))
        d = aligned.get_depth_frame()
        c = aligned.get_color_frame()
        depth = np.asanyarray(d.get_data()).astype(np.float32) * self._depth_scale
        colour = np.ascontiguousarray(np.asanyarray(c.get_data()))
        t = self._host_time(c)
        q, T_base_cam = self._pose(t)
        frame = RGBDFrame(colour=colour, depth=depth, intrinsics=self.intrinsics, timestamp=t, joint_positions=q,
                          T_base_cam=T_base_cam, index=self._index,
                          meta={"realsense_frame_number": int(c.get_frame_number()),
                                "timestamp_domain": str(c.get_frame_timestamp_domain()).split(".")[-1],
                                "hardware_timestamp_ms": float(c.get_timestamp())})
        self._index += 1
        return frame

    def _host_time(self, frame) -> float:
        """Frame time in host seconds (see the module docstring for the clock domains)."""
        rs = self._rs
        t_ms = float(frame.get_timestamp())
        domain = frame.get_frame_timestamp_domain()
        if domain in (rs.timestamp_domain.global_time, rs.timestamp_domain.system_time):
            return t_ms / 1000.0
        if self._hw_offset_s is None:
            self._hw_offset_s = time.time() - t_ms / 1000.0
            log.warning("RealSense timestamps are in the camera's own clock (%s): host offset estimated from the "
                        "first frame; enable global time on the camera for exact joint interpolation", domain)
        return t_ms / 1000.0 + self._hw_offset_s

    def _pose(self, t: float) -> tuple[np.ndarray, Transform]:
        if self.joint_source is None:
            return np.full(6, np.nan), self.fixed_pose.renamed("base", "cam")
        q = self.joint_source.at(t) if hasattr(self.joint_source, "at") else np.asarray(self.joint_source(t))
        return q, self.robot_model.fk(q, self.robot_model.CAMERA)
