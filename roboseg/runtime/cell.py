"""The cell a run drives: arm, gripper and camera, where to scan, how to verify a lift, how to reset.

Two backends behind one interface, chosen by the config's ``profile``:

- :class:`SimCell` (``sim``, the default): the MuJoCo digital twin with its simulated devices. The object is placed
  from the run's seed; the lift is verified from ground truth (object pose, finger contacts per part), so part
  success is judged from which parts the fingers touch; ``reset(seed)`` puts the object at a new seeded placement.
- :class:`RealCell` (``real``): ur-rtde arm, Robotiq 2F-85 over its URCap socket and a RealSense D435i (or a
  recording), behind the safety layer; the lift is verified from the gripper's own sensing and part success is the
  operator's call.

Every method that touches a device must run on the run's device worker thread (see ``roboseg.runtime.jobs``).
"""

from __future__ import annotations

import abc
import logging
import re
from collections.abc import Iterable

import numpy as np

from roboseg.camera.frame import RGBDFrame
from roboseg.errors import DeviceError
from roboseg.geometry.transforms import Transform
from roboseg.interfaces.arm import Arm
from roboseg.interfaces.camera import Camera
from roboseg.interfaces.gripper import Gripper
from roboseg.motion.execution import ExecutionConfig, GripperLiftVerifier, LiftVerifier, TwinLiftVerifier
from roboseg.motion.trajectory import plan_trajectory
from roboseg.objects.spec import ObjectSpec

log = logging.getLogger(__name__)

# Joint distance (rad) below which the arm already counts as at a goal configuration.
AT_GOAL_TOLERANCE_RAD = 1e-3


def normalise_part_name(name: str) -> str:
    """Lower case, single spaces, no punctuation: how discovered and library part names are compared."""
    return " ".join(re.sub(r"[^a-z0-9 ]+", " ", str(name).lower().replace("_", " ")).split())


class Cell(abc.ABC):
    """What a task run needs from the robot cell."""

    name = "cell"
    simulated = False
    arm: Arm
    gripper: Gripper
    camera: Camera

    @abc.abstractmethod
    def connect(self) -> None:
        """Connect every device (idempotent). Raises DeviceError naming the device that cannot be reached."""

    @abc.abstractmethod
    def disconnect(self) -> None: ...

    @property
    def connected(self) -> bool:
        return all(getattr(self, d).is_connected for d in ("arm", "gripper", "camera"))

    @abc.abstractmethod
    def scan_target(self) -> np.ndarray:
        """The point (base frame, m) the scan viewpoints look at."""

    @abc.abstractmethod
    def lift_verifier(self, target_part_names: Iterable[str], cfg: ExecutionConfig) -> LiftVerifier:
        """A fresh verifier for one grasp attempt; part success is judged against ``target_part_names``."""

    def can_judge_part_success(self) -> bool:
        return False

    def read_frame(self) -> RGBDFrame:
        frame = self.camera.read()
        if frame is None:
            raise DeviceError("the camera gave no frame (end of the recording?)")
        return frame

    def move_to(self, q_goal, speed_scale: float | None = None) -> bool:
        """Joint-space Ruckig move from where the arm is to ``q_goal`` (rad). False when stopped."""
        q0 = self.arm.joint_positions()
        q1 = np.asarray(q_goal, dtype=np.float64)
        if np.max(np.abs(q1 - q0)) < AT_GOAL_TOLERANCE_RAD:
            return True
        traj = plan_trajectory([q0, q1], self.robot_cfg, speed_scale=speed_scale)
        return self.arm.execute(traj)

    def hold(self, seconds: float) -> None:
        """Let the arm come to rest after a stop (the twin steps its physics; hardware needs nothing)."""

    def arm_speed(self) -> float | None:
        """Fastest joint speed now (rad/s), where the cell can measure it."""
        return None

    def reset(self, seed: int) -> None:
        """Put the scene back for a new trial (the twin does it itself; on hardware the operator does)."""
        raise NotImplementedError(f"the {self.name} cell cannot reset itself: the operator resets the scene")

    def ground_truth(self) -> dict:
        """What the cell knows for evaluation (the twin: object name and pose); empty on hardware."""
        return {}

    def describe(self) -> dict:
        return {"cell": self.name, "simulated": self.simulated}


class SimCell(Cell):
    """The MuJoCo digital twin: UR5 servos, parallel gripper, wrist camera and one library (or file) object."""

    name = "sim"
    simulated = True

    def __init__(self, cfg, spec: ObjectSpec, seed: int, *, T_base_obj: Transform | None = None,
                 gripper_wrapper=None):
        self.cfg = cfg
        self.robot_cfg = cfg.robot
        self.spec = spec
        self.seed = int(seed)
        self._T_base_obj = T_base_obj
        self._gripper_wrapper = gripper_wrapper
        self.twin = None
        self.devices = None

    def connect(self) -> None:
        if self.twin is not None:
            return
        from roboseg.sim.devices import make_sim_devices
        from roboseg.sim.scan import placement_for_seed
        from roboseg.sim.twin import DigitalTwin

        T = self._T_base_obj if self._T_base_obj is not None else placement_for_seed(self.spec, self.seed)
        log.info("cell: SIMULATED digital twin (MuJoCo) with %s, seed %d", self.spec.name, self.seed)
        self.twin = DigitalTwin(self.cfg.sim, self.cfg.robot, self.spec, T, camera=self.cfg.camera)
        self.devices = make_sim_devices(self.twin, seed=self.seed, camera=self.cfg.camera)
        self.arm, self.camera = self.devices.arm, self.devices.camera
        self.gripper = (self._gripper_wrapper(self.devices.gripper) if self._gripper_wrapper is not None
                        else self.devices.gripper)
        for d in (self.arm, self.gripper, self.camera):
            d.connect()

    def disconnect(self) -> None:
        if self.twin is None:
            return
        for d in (self.camera, self.gripper, self.arm):
            d.disconnect()
        self.twin.close()
        self.twin = None

    @property
    def connected(self) -> bool:
        return self.twin is not None and super().connected

    def scan_target(self) -> np.ndarray:
        from roboseg.sim.scan import object_centre

        if self.cfg.run.scan_target == "fixed":
            return np.asarray(self.cfg.run.scan_target_m, dtype=np.float64)
        # the twin knows where its object is; the real cell uses a configured placement spot instead
        return object_centre(self.spec, self.twin.object_pose())

    def target_part_indices(self, names: Iterable[str]) -> list[int]:
        """Library part indices whose names match ``names`` (normalised comparison)."""
        wanted = {normalise_part_name(n) for n in names}
        return [i for i, p in enumerate(self.spec.parts) if normalise_part_name(p.name) in wanted]

    def lift_verifier(self, target_part_names: Iterable[str], cfg: ExecutionConfig) -> LiftVerifier:
        names = list(target_part_names)
        idx = self.target_part_indices(names)
        if names and not idx:
            log.warning("none of the target parts %s is a part of %s (%s): part success cannot be judged", names,
                        self.spec.name, self.spec.part_names)
        return TwinLiftVerifier(self.twin, cfg, target_parts=idx if idx else None)

    def can_judge_part_success(self) -> bool:
        return True

    def hold(self, seconds: float) -> None:
        if self.twin is None or seconds <= 0:
            return
        self.twin.set_arm_targets(self.twin.joint_positions())
        self.twin.step(seconds)

    def arm_speed(self) -> float | None:
        if self.twin is None:
            return None
        return float(np.max(np.abs(self.twin.joint_velocities())))

    def reset(self, seed: int) -> None:
        from roboseg.sim.scan import placement_for_seed

        self.seed = int(seed)
        T = placement_for_seed(self.spec, self.seed)
        if self.twin is None:
            self._T_base_obj = T
            return
        self.twin.reset(T)
        log.info("twin reset: %s at a new placement (seed %d)", self.spec.name, self.seed)

    def ground_truth(self) -> dict:
        if self.twin is None:
            return {}
        return {"object": self.spec.name, "parts": self.spec.part_names, "seed": self.seed,
                "T_base_obj": self.twin.object_pose().to_list()}

    def describe(self) -> dict:
        return {"cell": self.name, "simulated": True, "object": self.spec.name, "seed": self.seed}


class RealCell(Cell):
    """UR5 over ur-rtde, Robotiq 2F-85 over the URCap socket, RealSense D435i on the wrist, all behind the safety
    limits of ``motion.safety`` (``dry_run`` plans and records every motion without moving)."""

    name = "real"
    simulated = False

    def __init__(self, cfg):
        from roboseg.hardware.realsense import JointStateBuffer, JointStatePoller, RealSenseCamera
        from roboseg.hardware.robotiq import RobotiqGripper
        from roboseg.hardware.ur_rtde_arm import URRtdeArm
        from roboseg.motion.safety import SafeArm, SafeGripper, SafetyLimits
        from roboseg.robot.model import RobotModel

        self.cfg = cfg
        self.robot_cfg = cfg.robot
        hw = cfg.hardware
        model = RobotModel(cfg.robot)
        limits = SafetyLimits(cfg.motion.safety, model)
        arm = URRtdeArm(hw.ur_host, safety=limits, frequency_hz=hw.rtde_frequency_hz,
                        lookahead_time_s=hw.servo_lookahead_s, gain=hw.servo_gain)
        gripper = RobotiqGripper(hw.gripper_host or hw.ur_host, hw.gripper_port, safety=limits,
                                 open_position=hw.gripper_open_position, closed_position=hw.gripper_closed_position)
        self.arm = SafeArm(arm, limits)
        self.gripper = SafeGripper(gripper, limits, dry_run_record=self.arm.dry_run)
        self._joints = JointStateBuffer()
        self._poller = JointStatePoller(arm, self._joints, hw.joint_poll_hz)
        if hw.camera_recording:
            self.camera = RealSenseCamera(recording=hw.camera_recording, joint_source=self._joints,
                                          robot_model=model)
        else:
            self.camera = RealSenseCamera(serial=hw.camera_serial, joint_source=self._joints, robot_model=model,
                                          fps=int(cfg.camera.fps))

    def connect(self) -> None:
        self.arm.connect()
        self.gripper.connect()
        self._poller.start()
        self.camera.connect()

    def disconnect(self) -> None:
        for d in (self.camera, self.gripper):
            try:
                d.disconnect()
            except Exception:  # noqa: BLE001 - disconnect everything we can
                log.exception("disconnecting the %s failed", d.name)
        self._poller.stop()
        self.arm.disconnect()

    def scan_target(self) -> np.ndarray:
        return np.asarray(self.cfg.run.scan_target_m, dtype=np.float64)

    def lift_verifier(self, target_part_names: Iterable[str], cfg: ExecutionConfig) -> LiftVerifier:
        return GripperLiftVerifier(self.gripper, cfg)

    def describe(self) -> dict:
        hw = self.cfg.hardware
        return {"cell": self.name, "simulated": False, "ur_host": hw.ur_host,
                "camera": hw.camera_recording or hw.camera_serial or "first RealSense found",
                "dry_run": self.cfg.motion.safety.dry_run}


def make_cell(cfg, spec: ObjectSpec | None, seed: int, **sim_options) -> Cell:
    """The cell of ``cfg.profile``: ``sim`` needs the object description (library or file)."""
    if cfg.profile == "sim":
        if spec is None:
            raise ValueError("the simulated cell needs an object: pass --object NAME or --object-file PATH")
        return SimCell(cfg, spec, seed, **sim_options)
    if cfg.profile == "real":
        return RealCell(cfg)
    from roboseg.errors import UnknownBackendError

    raise UnknownBackendError(cfg.profile, ["sim", "real"])
