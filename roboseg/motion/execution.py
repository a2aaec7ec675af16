"""Execute a planned grasp on the Arm / Gripper interfaces and verify the lift.

Sequence: open to the pre-grasp opening, move to the pre-grasp, approach, close with a force limit, lift, hold
(the arm servoes a constant set-point while the verifier samples every control cycle), verify, then place the
object back (lower, open, retreat along the approach) — or, when the lift failed, open and stay clear.

Verifiers:

- :class:`TwinLiftVerifier` (digital twin, ground truth): the object rose with the gripper by at least
  ``min_lift_ratio`` of the lift, both fingers kept touching it and it did not slide in the gripper (drift of the
  object in the TCP frame) through the hold; plus which object parts the fingers touch (part success).
- :class:`GripperLiftVerifier` (hardware): the gripper's object detection and final width (not closed empty,
  no width collapse during the hold), plus an optional wrist-depth check of the closing region.
"""

from __future__ import annotations

import abc
import logging
import time
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field

import numpy as np
from pydantic import Field

from roboseg.config_base import Section
from roboseg.interfaces.arm import Arm, JointTrajectory
from roboseg.interfaces.gripper import Gripper, GripperState
from roboseg.motion.grasp_motion import APPROACH, LIFT, PLACE, RETREAT, TO_PREGRASP, GraspMotion

log = logging.getLogger(__name__)


class ExecutionConfig(Section):
    """Grasp execution and lift verification."""

    grip_force_n: float = Field(100.0, gt=0,
                                description="closing force limit [N]: the force the twin grasp trials are measured "
                                            "with (roboseg.grasping.twin_trial) and the real profile's "
                                            "safety.max_gripper_force_n; a 1.5 kg pot lifted by one side "
                                            "handle needs about this much")
    grip_speed_mps: float = Field(0.05, gt=0, description="closing speed [m/s]")
    open_speed_mps: float = Field(0.08, gt=0, description="opening speed [m/s]")
    hold_s: float = Field(1.0, ge=0, description="how long the lifted object is held before verifying [s]")
    control_period_s: float = Field(0.008, gt=0, description="sample period of the hold set-point trajectory [s]")
    min_lift_ratio: float = Field(0.8, gt=0, le=1.0, description="object rise / lift height needed to succeed [-]")
    max_slip_m: float = Field(0.01, gt=0, description="largest drift of the object in the gripper during the "
                                                      "hold (twin) [m]")
    min_grip_width_m: float = Field(0.002, ge=0, description="a final width below this means the fingers closed "
                                                             "on nothing (hardware) [m]")
    max_width_drop_m: float = Field(0.004, gt=0, description="width decrease during the hold that means the "
                                                             "object slipped out (hardware) [m]")
    place_back: bool = Field(True, description="lower the object back, release it and retreat after verifying")


@dataclass
class LiftVerification:
    """Outcome of the lift check. lifted: physical success; part_success: fingers on a requested part (None when
    unknown, e.g. on hardware or without target parts)."""

    lifted: bool
    part_success: bool | None
    reason: str
    object_rise_m: float | None = None
    lift_height_m: float | None = None
    slip_m: float | None = None
    touched_parts: dict[str, list[int]] = field(default_factory=dict)
    gripper_width_m: float | None = None
    object_detected: bool | None = None
    samples: int = 0

    @property
    def success(self) -> bool:
        return self.lifted and self.part_success is not False

    def to_dict(self) -> dict:
        return asdict(self)


class LiftVerifier(abc.ABC):
    """Samples the hold and decides whether the lift worked."""

    def after_close(self, state: GripperState) -> None:
        """Called once the fingers have closed (before the lift)."""

    def before_hold(self) -> None:
        """Called when the lift is done, right before the hold."""

    def sample(self, t: float) -> None:
        """Called every control cycle of the hold, with the arm's time (s)."""

    @abc.abstractmethod
    def result(self, lift_height_m: float) -> LiftVerification: ...


class TwinLiftVerifier(LiftVerifier):
    """Ground-truth verification in the digital twin (object pose, TCP pose, finger-pad contacts per part)."""

    def __init__(self, twin, cfg: ExecutionConfig | None = None, target_parts: Iterable[int] | None = None):
        self.twin = twin
        self.cfg = cfg or ExecutionConfig()
        self.target_parts = None if target_parts is None else {int(p) for p in target_parts}
        self._z_obj0 = self._T_tcp_obj0 = None
        self._touched_close: dict[str, list[int]] = {}
        self._hold_touch: list[dict[str, list[int]]] = []
        self._slip = 0.0
        self._lost_contact = 0
        self._width = None

    def after_close(self, state: GripperState) -> None:
        self._z_obj0 = float(self.twin.object_pose().translation[2])
        self._touched_close = self.twin.pad_contacts()
        self._width = state.width_m

    def before_hold(self) -> None:
        self._T_tcp_obj0 = self.twin.tcp_pose().inverse() @ self.twin.object_pose()
        self.sample(self.twin.time)

    def sample(self, t: float) -> None:
        if self._T_tcp_obj0 is None:
            return
        T = self.twin.tcp_pose().inverse() @ self.twin.object_pose()
        self._slip = max(self._slip, float(np.linalg.norm(T.translation - self._T_tcp_obj0.translation)))
        touch = self.twin.pad_contacts()
        self._hold_touch.append(touch)
        if not (touch["left"] and touch["right"]):
            self._lost_contact += 1

    def result(self, lift_height_m: float) -> LiftVerification:
        if self._z_obj0 is None:
            return LiftVerification(False, None, "the gripper never closed")
        rise = float(self.twin.object_pose().translation[2]) - self._z_obj0
        touched = self._hold_touch[-1] if self._hold_touch else self.twin.pad_contacts()
        # which parts the fingers held: at the close, and still at the end of the hold
        seen = {side: sorted(set(self._touched_close.get(side, [])) | set(touched.get(side, [])))
                for side in ("left", "right")}
        reasons = []
        if rise < self.cfg.min_lift_ratio * lift_height_m:
            reasons.append(f"object rose {rise * 1e3:.0f} mm of {lift_height_m * 1e3:.0f} mm "
                           f"(< {self.cfg.min_lift_ratio:.0%})")
        if self._lost_contact:
            reasons.append(f"fingers lost contact in {self._lost_contact} of {len(self._hold_touch)} hold samples")
        if self._slip > self.cfg.max_slip_m:
            reasons.append(f"object slid {self._slip * 1e3:.1f} mm in the gripper (> {self.cfg.max_slip_m * 1e3:.0f} mm)")
        lifted = not reasons
        part_ok = None
        if self.target_parts is not None:
            part_ok = bool(set(self._touched_close.get("left", [])) & self.target_parts
                           and set(self._touched_close.get("right", [])) & self.target_parts)
            if not part_ok:
                reasons.append(f"fingers closed on parts {seen}, not on {sorted(self.target_parts)}")
        return LiftVerification(lifted, part_ok, "; ".join(reasons) or "lifted and held", rise, lift_height_m,
                                self._slip, seen, self._width, None, len(self._hold_touch))


class GripperLiftVerifier(LiftVerifier):
    """Hardware verification from the gripper's own sensing (object detection, width), optionally a depth check.

    depth_check: an optional callable ``() -> bool | None`` (e.g. :func:`wrist_depth_check`) run after the hold;
    None means it could not tell (the closing region is out of view or too close for the camera).
    """

    def __init__(self, gripper: Gripper, cfg: ExecutionConfig | None = None, depth_check=None):
        self.gripper = gripper
        self.cfg = cfg or ExecutionConfig()
        self.depth_check = depth_check
        self._closed: GripperState | None = None
        self._min_width = np.inf
        self._lost = 0
        self._n = 0

    def after_close(self, state: GripperState) -> None:
        self._closed = state

    def sample(self, t: float) -> None:
        if self._closed is None:
            return
        # reading the gripper every servo cycle would stall a real control loop: sample ~ every 10th cycle
        self._n += 1
        if self._n % 10:
            return
        st = self.gripper.state()
        self._min_width = min(self._min_width, st.width_m)
        if not st.object_detected:
            self._lost += 1

    def result(self, lift_height_m: float) -> LiftVerification:
        if self._closed is None:
            return LiftVerification(False, None, "the gripper never closed")
        st = self.gripper.state()
        reasons = []
        if not (self._closed.object_detected and st.object_detected):
            reasons.append("the gripper reports no object")
        if st.width_m < self.cfg.min_grip_width_m:
            reasons.append(f"fingers closed to {st.width_m * 1e3:.1f} mm: nothing between them")
        drop = self._closed.width_m - min(self._min_width, st.width_m)
        if drop > self.cfg.max_width_drop_m:
            reasons.append(f"width fell {drop * 1e3:.1f} mm during the hold: the object slipped")
        if self._lost:
            reasons.append(f"object detection dropped in {self._lost} hold samples")
        if self.depth_check is not None and not reasons:
            seen = self.depth_check()
            if seen is False:
                reasons.append("wrist depth shows nothing between the fingers")
        return LiftVerification(not reasons, None, "; ".join(reasons) or "gripper holds an object", None,
                                lift_height_m, None, {}, st.width_m, st.object_detected, self._n)


def wrist_depth_check(camera, T_cam_tcp, closing_region, *, min_valid_fraction: float = 0.3, tolerance_m: float = 0.02):
    """A depth check of the closing region: ``() -> True/False/None``.

    T_cam_tcp: TCP pose in the camera frame (hand-eye^-1 x tcp offset); closing_region: (lower, upper) corners in
    the TCP frame. Projects the region's centre into the image; returns None when it is out of view or nearer than
    the camera can measure (as with the default wrist mount), True when the pixels there see something at the
    region's depth, False when they see past it.
    """
    lo, hi = (np.asarray(v, dtype=np.float64) for v in closing_region)
    centre_cam = T_cam_tcp.apply((lo + hi) / 2.0)

    def check():
        frame = camera.read()
        intr = frame.intrinsics
        if centre_cam[2] <= 0:
            return None
        uv, _ = intr.project(centre_cam[None])
        u, v = (int(round(x)) for x in uv[0])
        r = 5
        if not (r <= u < intr.width - r and r <= v < intr.height - r):
            return None
        win = frame.depth[v - r:v + r + 1, u - r:u + r + 1]
        valid = win[win > 0]
        if valid.size < min_valid_fraction * win.size:
            return None  # too close for the sensor or occluded: cannot tell
        return bool(np.median(valid) <= centre_cam[2] + tolerance_m)
    return check


@dataclass
class ExecutionResult:
    """What happened: stages done in order, the verification, and whether the arm was stopped."""

    success: bool
    stages: list[str]
    verification: LiftVerification | None = None
    stopped: bool = False
    error: str | None = None
    gripper_after_close: GripperState | None = None
    duration_s: float = 0.0

    def to_dict(self) -> dict:
        return {"success": self.success, "stages": self.stages, "stopped": self.stopped, "error": self.error,
                "verification": None if self.verification is None else self.verification.to_dict(),
                "gripper_after_close": None if self.gripper_after_close is None else asdict(self.gripper_after_close),
                "duration_s": self.duration_s}


def hold_trajectory(q, seconds: float, period_s: float) -> JointTrajectory:
    """A constant set-point at ``q`` for ``seconds`` (s), sampled every ``period_s``."""
    n = max(2, int(np.ceil(seconds / period_s)) + 1)
    t = np.linspace(0.0, max(seconds, period_s), n)
    return JointTrajectory(t, np.repeat(np.asarray(q, dtype=np.float64)[None], n, axis=0), np.zeros((n, 6)))


class GraspExecutor:
    """Runs a :class:`GraspMotion` on an arm and a gripper and verifies the lift."""

    def __init__(self, arm: Arm, gripper: Gripper, cfg: ExecutionConfig | None = None):
        self.arm = arm
        self.gripper = gripper
        self.cfg = cfg or ExecutionConfig()

    def execute(self, motion: GraspMotion, verifier: LiftVerifier) -> ExecutionResult:
        cfg = self.cfg
        t0 = time.perf_counter()
        stages: list[str] = []

        def run(name: str, traj: JointTrajectory, on_step=None) -> bool:
            ok = self.arm.execute(traj, on_step=on_step)
            if ok:
                stages.append(name)
            else:
                log.warning("grasp execution stopped during %s", name)
            return ok

        def stopped(verification=None, closed=None) -> ExecutionResult:
            return ExecutionResult(False, stages, verification, True, "arm stopped", closed, time.perf_counter() - t0)

        self.gripper.move(motion.opening_m, speed_mps=cfg.open_speed_mps, force_n=cfg.grip_force_n)
        stages.append("open")
        if not run(TO_PREGRASP, motion.segment(TO_PREGRASP).trajectory):
            return stopped()
        if not run(APPROACH, motion.segment(APPROACH).trajectory):
            return stopped()
        closed = self.gripper.move(0.0, speed_mps=cfg.grip_speed_mps, force_n=cfg.grip_force_n)
        stages.append("close")
        log.info("gripper closed to %.1f mm (object detected: %s)", closed.width_m * 1e3, closed.object_detected)
        verifier.after_close(closed)
        if not run(LIFT, motion.segment(LIFT).trajectory):
            return stopped(closed=closed)
        verifier.before_hold()
        q_hold = motion.segment(LIFT).trajectory.positions[-1]
        if cfg.hold_s > 0 and not run("hold", hold_trajectory(q_hold, cfg.hold_s, cfg.control_period_s),
                                      on_step=verifier.sample):
            return stopped(closed=closed)
        verification = verifier.result(motion.lift_height_m)
        stages.append("verify")
        log.info("lift verification: %s (%s)", "success" if verification.success else "FAILED", verification.reason)
        if verification.lifted and cfg.place_back:
            if not run(PLACE, motion.segment(PLACE).trajectory):
                return stopped(verification, closed)
            self.gripper.move(motion.opening_m, speed_mps=cfg.open_speed_mps, force_n=cfg.grip_force_n)
            stages.append("release")
            if not run(RETREAT, motion.segment(RETREAT).trajectory):
                return stopped(verification, closed)
        else:
            # nothing (reliable) in the hand: open where we are, above the scene
            self.gripper.move(motion.opening_m, speed_mps=cfg.open_speed_mps, force_n=cfg.grip_force_n)
            stages.append("release")
        return ExecutionResult(verification.success, stages, verification, False, None, closed,
                               time.perf_counter() - t0)
