"""Simulated devices over one :class:`~roboseg.sim.twin.DigitalTwin`: ``SimArm``, ``SimGripper``, ``SimCamera``.

They implement the same interfaces as the real ur-rtde / Robotiq / RealSense backends and say that they are
simulated (``is_simulated`` and a log line at connect). Arm and camera share one :class:`PoseErrorModel`, so
the joint readings the arm reports and the kinematic camera poses carry the same kind of error a real cell has.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass

import numpy as np

from roboseg.camera.frame import RGBDFrame
from roboseg.camera.intrinsics import CameraIntrinsics
from roboseg.errors import DeviceError, TrajectoryError
from roboseg.interfaces.arm import Arm, JointTrajectory
from roboseg.interfaces.camera import Camera
from roboseg.interfaces.gripper import Gripper, GripperState
from roboseg.sim.config import CameraConfig, PoseErrorConfig
from roboseg.sim.noise import STREAM_DEPTH, DepthNoiseModel, PoseErrorModel, rng_for
from roboseg.sim.scene import GRIPPER_CLOSE_OVERTRAVEL_M, GRIPPER_MAX_OPENING_M
from roboseg.sim.twin import GRIPPER_REST_SPEED_MPS, DigitalTwin

log = logging.getLogger(__name__)

# A trajectory must start this close (rad, per joint) to where the arm is: a real controller would jump.
TRAJECTORY_START_TOLERANCE_RAD = 0.02
# The gripper reports an object when it stalls this far (m) above a closing target.
OBJECT_DETECT_MARGIN_M = 0.0005
# Extra time (s) a blocking gripper move may take beyond stroke / speed before it counts as finished.
GRIPPER_SETTLE_TIMEOUT_S = 1.0
# Consecutive control periods at rest that end a blocking gripper move.
GRIPPER_REST_PERIODS = 5


class _SimDevice:
    """Connection bookkeeping shared by the simulated devices."""

    backend = "mujoco"

    def __init__(self, twin: DigitalTwin):
        self.twin = twin
        self._connected = False

    @property
    def is_simulated(self) -> bool:
        return True

    @property
    def is_connected(self) -> bool:
        return self._connected

    def connect(self) -> None:
        if not self._connected:
            self._connected = True
            log.info("%s: SIMULATED (MuJoCo digital twin), not a real device", self.name)

    def disconnect(self) -> None:
        self._connected = False

    def _require(self):
        if not self._connected:
            raise DeviceError(f"simulated {self.name} is not connected; call connect() or use it in a `with` block")


class SimArm(_SimDevice, Arm):
    """The twin's UR5: position servos that track joint trajectories; encoder readings carry noise."""

    name = "arm"

    def __init__(self, twin: DigitalTwin, pose_error: PoseErrorModel):
        super().__init__(twin)
        self.pose_error = pose_error
        self._stop = threading.Event()

    def joint_positions(self) -> np.ndarray:
        """Encoder reading (6,) rad: true angles plus encoder noise."""
        return self.pose_error.read_joints(self.twin.joint_positions())

    def time(self) -> float:
        return self.twin.time

    def stop(self) -> None:
        """Stop now and stay stopped: the stop latches until ``clear_stop()``, so a stop that arrives between two
        trajectories (e.g. while the gripper closes) still holds the next one back."""
        self._stop.set()

    def clear_stop(self) -> None:
        """Re-arm after a stop (an operator decision, never automatic)."""
        self._stop.clear()

    def execute(self, trajectory: JointTrajectory, *, on_step=None) -> bool:
        """Track ``trajectory`` in simulated time, one control period (``sim.control_substeps`` physics steps) at a
        time; ``on_step(t)`` gets the twin's time (s) after every period. Returns False if stopped (also when a
        latched stop is pending: nothing moves)."""
        self._require()
        if self._stop.is_set():
            log.warning("simulated arm: a stop is latched, trajectory not executed (clear_stop() re-arms)")
            return False
        pos = np.asarray(trajectory.positions, dtype=np.float64)
        times = np.asarray(trajectory.times, dtype=np.float64)
        if pos.ndim != 2 or pos.shape[1] != 6 or len(times) != len(pos) or len(times) == 0:
            raise TrajectoryError(f"a joint trajectory needs times (T,) and positions (T, 6), got {times.shape} "
                                  f"and {pos.shape}")
        if not (np.all(np.isfinite(pos)) and np.all(np.diff(times) > 0)):
            raise TrajectoryError("trajectory positions must be finite and its times strictly increasing")
        gap = np.max(np.abs(pos[0] - self.twin.joint_positions()))
        if gap > TRAJECTORY_START_TOLERANCE_RAD:
            raise TrajectoryError(f"trajectory starts {gap:.3f} rad away from the arm's joint positions (tolerance "
                                  f"{TRAJECTORY_START_TOLERANCE_RAD} rad); plan it from the current configuration")
        vel = (np.asarray(trajectory.velocities, dtype=np.float64) if trajectory.velocities is not None
               else (np.gradient(pos, times, axis=0) if len(times) > 1 else np.zeros_like(pos)))
        acc = np.gradient(vel, times, axis=0) if len(times) > 1 else np.zeros_like(pos)
        period = self.twin.control_period
        n = max(1, int(np.ceil((times[-1] - times[0]) / period - 1e-9)))
        for k in range(1, n + 1):
            if self._stop.is_set():
                self.twin.set_arm_targets(self.twin.joint_positions())
                log.warning("simulated arm stopped at t=%.3f s", self.twin.time)
                return False
            t = min(times[0] + k * period, times[-1])
            q = np.array([np.interp(t, times, pos[:, j]) for j in range(6)])
            if k < n:
                qd = np.array([np.interp(t, times, vel[:, j]) for j in range(6)])
                qdd = np.array([np.interp(t, times, acc[:, j]) for j in range(6)])
            else:
                qd, qdd = np.zeros(6), None
            self.twin.set_arm_targets(q, qd, qdd)
            self.twin.step_control()
            if on_step is not None:
                on_step(self.twin.time)
        return True

    def hold(self, seconds: float, *, on_step=None) -> None:
        """Keep the current targets for ``seconds`` of simulated time."""
        self._require()
        for _ in range(max(1, int(round(seconds / self.twin.control_period)))):
            self.twin.step_control()
            if on_step is not None:
                on_step(self.twin.time)


class SimGripper(_SimDevice, Gripper):
    """The twin's parallel gripper: 0-85 mm, speed-ramped, force-limited closing."""

    name = "gripper"
    max_width_m = GRIPPER_MAX_OPENING_M

    def move(self, width_m: float, *, speed_mps: float = 0.05, force_n: float = 40.0, wait: bool = True) -> GripperState:
        self._require()
        if not 0.0 <= width_m <= self.max_width_m:
            raise ValueError(f"gripper width must be within 0-{self.max_width_m} m, got {width_m}")
        tw = self.twin
        tw.set_gripper(width_m, speed_mps=speed_mps, force_n=force_n)
        if wait:
            budget = ((abs(tw.gripper_width() - width_m) + GRIPPER_CLOSE_OVERTRAVEL_M) / speed_mps
                      + GRIPPER_SETTLE_TIMEOUT_S)
            rest = 0
            t_end = tw.time + budget
            while tw.time < t_end and rest < GRIPPER_REST_PERIODS:
                tw.step_control()
                rest = rest + 1 if self._at_rest() else 0
        return self.state()

    def _at_rest(self) -> bool:
        """Fingers still, and either at the commanded width or stalled at the force limit (object or end stop)."""
        tw = self.twin
        return tw.gripper_speed() < GRIPPER_REST_SPEED_MPS and (tw.gripper_reference_done() or tw.gripper_force_limited())

    def state(self) -> GripperState:
        tw = self.twin
        w = max(0.0, tw.gripper_width())  # end-stop compliance can read a hair below zero
        at_rest = self._at_rest()
        # like the Robotiq's object detection: the fingers stopped short of the commanded width
        stalled_on_object = at_rest and w > tw.gripper_target + OBJECT_DETECT_MARGIN_M
        return GripperState(width_m=w, object_detected=bool(stalled_on_object), moving=not at_rest)


class SimCamera(_SimDevice, Camera):
    """The wrist camera of the twin: renders the current state on every ``read()``.

    Frames carry the noisy depth, the encoder readings, the kinematic pose (FK of those readings x the
    believed hand-eye transform), and for evaluation only the true pose and the part labels. Reading is
    instantaneous in simulated time: the caller decides when frames are taken (e.g. at 30 Hz from
    ``SimArm.execute``'s ``on_step``).
    """

    name = "camera"

    def __init__(self, twin: DigitalTwin, pose_error: PoseErrorModel, camera_cfg: CameraConfig | None = None,
                 seed: int = 0, robot_model=None):
        super().__init__(twin)
        from roboseg.robot.model import RobotModel

        self.camera_cfg = camera_cfg or twin.camera_cfg
        self.pose_error = pose_error
        self.noise = DepthNoiseModel(self.camera_cfg.depth_noise, rng_for(seed, STREAM_DEPTH),
                                     fx_px=twin.intrinsics_full.fx)
        T_flange_cam = twin.robot_cfg.hand_eye.transform("tool0", "cam")
        self.T_flange_cam_believed = pose_error.believed_hand_eye(T_flange_cam)
        self.robot_model = robot_model or RobotModel(twin.robot_cfg, hand_eye=self.T_flange_cam_believed)
        self._index = 0

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self.twin.intrinsics

    def read(self, timeout_s: float = 1.0) -> RGBDFrame:
        self._require()
        tw = self.twin
        out = tw.render()
        q_meas = self.pose_error.read_joints(tw.joint_positions())
        T_base_cam = self.robot_model.fk(q_meas, self.robot_model.FLANGE) @ self.T_flange_cam_believed
        frame = RGBDFrame(colour=out.colour, depth=self.noise.apply(out.depth, out.intrinsics),
                          intrinsics=out.intrinsics, timestamp=tw.time, joint_positions=q_meas,
                          T_base_cam=T_base_cam, index=self._index, labels=out.labels,
                          T_base_cam_true=tw.camera_pose_true(), meta={"simulated": True})
        self._index += 1
        return frame


@dataclass
class SimDevices:
    arm: SimArm
    gripper: SimGripper
    camera: SimCamera
    pose_error: PoseErrorModel

    def __enter__(self):
        for d in (self.arm, self.gripper, self.camera):
            d.connect()
        return self

    def __exit__(self, *exc):
        for d in (self.camera, self.gripper, self.arm):
            d.disconnect()
        return False


def make_sim_devices(twin: DigitalTwin, *, seed: int = 0, pose_error: PoseErrorConfig | None = None,
                     camera: CameraConfig | None = None) -> SimDevices:
    """Arm, gripper and camera over ``twin`` sharing one seeded pose-error model (not yet connected)."""
    model = PoseErrorModel(pose_error or twin.sim_cfg.pose_error, seed)
    return SimDevices(arm=SimArm(twin, model), gripper=SimGripper(twin), camera=SimCamera(twin, model, camera, seed),
                      pose_error=model)
