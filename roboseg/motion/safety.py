"""Safety limits for the real robot, enforced in code before anything is sent.

- the TCP stays inside a workspace box and above a table-height floor, at every trajectory sample;
- joint speeds and the TCP speed stay below their limits (from the trajectory's velocities / finite differences);
- joint positions stay inside the model's limits, and a trajectory starts where the arm is;
- the gripper force stays below a maximum;
- dry-run mode plans and records (and can draw) every command, and never moves anything;
- Ctrl-C: :class:`InterruptGuard` installs a SIGINT handler that only sets a flag and calls ``arm.stop()``; the
  drivers' control loops check the flag every cycle and stop the arm (``stopJ`` on a UR) within one cycle.

A violation raises :class:`roboseg.errors.SafetyViolation` with the limit, the value, the bound and the sample
index; nothing of that command has been sent. Units: m, rad, s, N.
"""

from __future__ import annotations

import logging
import signal
import threading
from dataclasses import dataclass, field

import numpy as np
from pydantic import Field, field_validator

from roboseg.cell import TABLE_TOP_Z_M, WORKSPACE_BOX_M
from roboseg.config_base import Section
from roboseg.errors import SafetyViolation
from roboseg.interfaces.arm import Arm, JointTrajectory
from roboseg.interfaces.gripper import Gripper, GripperState

log = logging.getLogger(__name__)

# Numerical slack on limit comparisons (relative), so a trajectory planned exactly at a limit passes.
LIMIT_SLACK = 1e-6
# Robotiq 2F-85 grip force range.
ROBOTIQ_2F85_MAX_FORCE_N = 235.0


class SafetyConfig(Section):
    """Limits the real-robot backends enforce before sending a command."""

    workspace_box_m: tuple[float, float, float, float, float, float] = Field(
        WORKSPACE_BOX_M, description="allowed TCP region in the base frame (x_min, x_max, y_min, y_max, z_min, "
                                     "z_max) [m]")
    tcp_floor_z_m: float = Field(TABLE_TOP_Z_M + 0.005, description="lowest TCP height (table top + clearance) "
                                                                    "[m]")
    max_joint_velocity_rad_s: tuple[float, float, float, float, float, float] = Field(
        (1.5,) * 6, description="joint speed limits (UR5 maximum is 3.15-3.2 rad/s) [rad/s]")
    max_tcp_speed_mps: float = Field(0.25, gt=0, description="TCP linear speed limit [m/s]")
    max_gripper_force_n: float = Field(100.0, gt=0, le=ROBOTIQ_2F85_MAX_FORCE_N,
                                       description="largest gripper force that may be commanded [N]")
    max_start_deviation_rad: float = Field(0.02, gt=0, description="a trajectory must start this close to the "
                                                                    "measured joint positions [rad]")
    dry_run: bool = Field(False, description="plan and visualise every motion but never move the robot")

    @field_validator("workspace_box_m")
    @classmethod
    def _box(cls, v):
        if v[0] >= v[1] or v[2] >= v[3] or v[4] >= v[5]:
            raise ValueError("workspace box needs x_min < x_max, y_min < y_max, z_min < z_max")
        return v


class SafetyLimits:
    """Checks trajectories and single commands against :class:`SafetyConfig` using the robot model's FK."""

    def __init__(self, cfg: SafetyConfig | None = None, model=None):
        from roboseg.robot.model import RobotModel

        self.cfg = cfg or SafetyConfig()
        self.model = model or RobotModel()
        self._box = np.asarray(self.cfg.workspace_box_m, dtype=np.float64).reshape(3, 2)

    # --- points ----------------------------------------------------------------------------------------
    def check_tcp_position(self, p, sample_index: int | None = None) -> None:
        p = np.asarray(p, dtype=np.float64)
        floor = max(self.cfg.tcp_floor_z_m, self._box[2, 0])
        if p[2] < floor - LIMIT_SLACK:
            raise SafetyViolation("floor", p[2], floor, sample_index=sample_index,
                                  detail=f"TCP at z = {p[2]:.4f} m, below the table-height floor")
        for axis, name in enumerate("xyz"):
            lo, hi = self._box[axis]
            if p[axis] < lo - LIMIT_SLACK or p[axis] > hi + LIMIT_SLACK:
                bound = lo if p[axis] < lo else hi
                raise SafetyViolation("workspace", p[axis], bound, sample_index=sample_index,
                                      detail=f"TCP {name} = {p[axis]:.4f} m outside [{lo}, {hi}] m")

    def check_joints(self, q, sample_index: int | None = None) -> None:
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise SafetyViolation("joint_values", float("nan"), 0.0, sample_index=sample_index,
                                  detail=f"joint command must be 6 finite angles, got {q.tolist()}")
        low, high = self.model.lower, self.model.upper
        bad = np.nonzero((q < low - LIMIT_SLACK) | (q > high + LIMIT_SLACK))[0]
        if len(bad):
            j = int(bad[0])
            raise SafetyViolation("joint_position", q[j], low[j] if q[j] < low[j] else high[j],
                                  sample_index=sample_index, detail=f"joint {self.model.joint_names[j]}")

    # --- trajectories ------------------------------------------------------------------------------------
    def check_trajectory(self, traj: JointTrajectory, *, q_measured=None) -> None:
        """Raise SafetyViolation at the first sample that breaks a limit; return None if every sample is fine."""
        pos = np.asarray(traj.positions, dtype=np.float64)
        times = np.asarray(traj.times, dtype=np.float64)
        if pos.ndim != 2 or pos.shape[1] != 6 or len(times) != len(pos) or not len(pos):
            raise SafetyViolation("trajectory_shape", len(times), len(pos),
                                  detail="times (T,) and positions (T, 6) must match")
        if len(times) > 1 and not np.all(np.diff(times) > 0):
            k = int(np.argmin(np.diff(times))) + 1
            raise SafetyViolation("time_order", times[k], times[k - 1], sample_index=k,
                                  detail="sample times must increase")
        if q_measured is not None:
            dev = float(np.max(np.abs(pos[0] - np.asarray(q_measured, dtype=np.float64))))
            if dev > self.cfg.max_start_deviation_rad:
                raise SafetyViolation("start_deviation", dev, self.cfg.max_start_deviation_rad, sample_index=0,
                                      detail="the trajectory does not start at the arm's measured joint positions")
        vmax = np.asarray(self.cfg.max_joint_velocity_rad_s)
        if traj.velocities is not None:
            vel = np.asarray(traj.velocities, dtype=np.float64)
        elif len(times) > 1:
            vel = np.vstack([np.zeros((1, 6)), np.diff(pos, axis=0) / np.diff(times)[:, None]])
        else:
            vel = np.zeros_like(pos)
        if len(times) > 1:  # also the speed implied by consecutive set-points, whatever velocities say
            vel_fd = np.vstack([np.zeros((1, 6)), np.diff(pos, axis=0) / np.diff(times)[:, None]])
            vel = np.where(np.abs(vel_fd) > np.abs(vel), vel_fd, vel)
        tcp = np.empty((len(pos), 3))
        for k, q in enumerate(pos):
            self.check_joints(q, k)
            over = np.nonzero(np.abs(vel[k]) > vmax * (1 + LIMIT_SLACK))[0]
            if len(over):
                j = int(over[0])
                raise SafetyViolation("joint_velocity", abs(vel[k, j]), vmax[j], sample_index=k,
                                      detail=f"joint {self.model.joint_names[j]}")
            tcp[k] = self.model.fk(q, "tcp").translation
            self.check_tcp_position(tcp[k], k)
        if len(pos) > 1:
            speed = np.linalg.norm(np.diff(tcp, axis=0), axis=1) / np.diff(times)
            k = int(np.argmax(speed))
            if speed[k] > self.cfg.max_tcp_speed_mps * (1 + LIMIT_SLACK):
                raise SafetyViolation("tcp_speed", speed[k], self.cfg.max_tcp_speed_mps, sample_index=k + 1)

    def check_step(self, q_prev, q, dt: float, sample_index: int | None = None) -> None:
        """Per-cycle check of one streamed set-point (second line of defence inside a control loop)."""
        self.check_joints(q, sample_index)
        v = np.abs(np.asarray(q) - np.asarray(q_prev)) / dt
        vmax = np.asarray(self.cfg.max_joint_velocity_rad_s)
        over = np.nonzero(v > vmax * (1 + LIMIT_SLACK))[0]
        if len(over):
            j = int(over[0])
            raise SafetyViolation("joint_velocity", v[j], vmax[j], sample_index=sample_index,
                                  detail=f"joint {self.model.joint_names[j]}, streamed set-point")

    def check_gripper(self, width_m: float, force_n: float, max_width_m: float) -> None:
        if not np.isfinite(force_n) or force_n > self.cfg.max_gripper_force_n:
            raise SafetyViolation("gripper_force", force_n, self.cfg.max_gripper_force_n)
        if not np.isfinite(width_m) or width_m < 0 or width_m > max_width_m + 1e-9:
            raise SafetyViolation("gripper_width", width_m, max_width_m, detail="width must be in [0, max] m")


# --- interruption -------------------------------------------------------------------------------------------
class StopFlag:
    """A flag that control loops poll every cycle; set from a signal handler, another thread or code."""

    def __init__(self):
        self._event = threading.Event()
        self.reason = ""

    def set(self, reason: str = "stop requested") -> None:
        self.reason = reason
        self._event.set()

    def clear(self) -> None:
        self.reason = ""
        self._event.clear()

    def is_set(self) -> bool:
        return self._event.is_set()


class InterruptGuard:
    """While active, Ctrl-C (SIGINT) sets ``flag`` and calls ``stop()`` on the given devices instead of raising.

    The handler does nothing blocking: it sets a flag the control loop checks every cycle; the loop then calls
    ``stopJ`` and returns. A second Ctrl-C while stopping raises KeyboardInterrupt as usual.
    """

    def __init__(self, *devices, flag: StopFlag | None = None):
        self.devices = devices
        self.flag = flag or StopFlag()
        self._previous = None
        self.interrupted = False

    def _handler(self, signum, frame):
        if self.interrupted:
            raise KeyboardInterrupt
        self.interrupted = True
        reason = "operator interrupt (Ctrl-C)"
        self.flag.set(reason)
        for d in self.devices:
            flag = getattr(d, "stop_flag", None)
            if isinstance(flag, StopFlag):
                flag.set(reason)  # the driver's loop sees it at its next cycle
            else:
                d.stop()
        log.warning("Ctrl-C: stopping the robot")

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handler)
        else:
            log.warning("InterruptGuard outside the main thread: SIGINT cannot be caught here")
        return self

    def __exit__(self, *exc):
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None
        return False


# --- guarded devices ------------------------------------------------------------------------------------
@dataclass
class DryRunRecord:
    """What a dry run would have sent."""

    trajectories: list[JointTrajectory] = field(default_factory=list)
    gripper_commands: list[tuple[float, float, float]] = field(default_factory=list)  # width m, speed m/s, force N


class SafeArm(Arm):
    """An Arm that checks every trajectory against :class:`SafetyLimits` before the inner arm sees it.

    In dry-run mode nothing reaches the inner arm: trajectories are checked, recorded (``dry_run.trajectories``)
    and reported as executed, and the believed joint state follows them.
    """

    def __init__(self, inner: Arm, limits: SafetyLimits, *, dry_run: bool | None = None):
        self.inner = inner
        self.limits = limits
        self.dry_run_mode = limits.cfg.dry_run if dry_run is None else dry_run
        self.dry_run = DryRunRecord()
        self._dry_q: np.ndarray | None = None
        self._dry_t = 0.0
        self.name = getattr(inner, "name", "arm")

    def connect(self) -> None:
        self.inner.connect()
        if self.dry_run_mode:
            log.warning("arm in DRY-RUN mode: motions are planned and recorded, the robot never moves")

    def disconnect(self) -> None:
        self.inner.disconnect()

    @property
    def is_connected(self) -> bool:
        return self.inner.is_connected

    @property
    def is_simulated(self) -> bool:
        return self.inner.is_simulated

    def joint_positions(self) -> np.ndarray:
        if self.dry_run_mode and self._dry_q is not None:
            return self._dry_q.copy()
        return self.inner.joint_positions()

    def time(self) -> float:
        return self._dry_t if self.dry_run_mode and self._dry_q is not None else self.inner.time()

    def stop(self) -> None:
        self.inner.stop()

    def clear_stop(self) -> None:
        self.inner.clear_stop()

    def execute(self, trajectory: JointTrajectory, *, on_step=None) -> bool:
        self.limits.check_trajectory(trajectory, q_measured=self.joint_positions())
        if self.dry_run_mode:
            self.dry_run.trajectories.append(trajectory)
            self._dry_q = np.asarray(trajectory.positions[-1], dtype=np.float64).copy()
            self._dry_t += trajectory.duration
            log.info("DRY RUN: would execute a %.2f s trajectory (%d samples), not sent", trajectory.duration,
                     len(trajectory.times))
            return True
        return self.inner.execute(trajectory, on_step=on_step)


class SafeGripper(Gripper):
    """A Gripper whose commands are checked (force, width) first; dry-run records them instead of moving."""

    def __init__(self, inner: Gripper, limits: SafetyLimits, *, dry_run: bool | None = None,
                 dry_run_record: DryRunRecord | None = None):
        self.inner = inner
        self.limits = limits
        self.dry_run_mode = limits.cfg.dry_run if dry_run is None else dry_run
        self.dry_run = dry_run_record or DryRunRecord()
        self.max_width_m = inner.max_width_m
        self._dry_width = inner.max_width_m
        self.name = getattr(inner, "name", "gripper")

    def connect(self) -> None:
        self.inner.connect()

    def disconnect(self) -> None:
        self.inner.disconnect()

    @property
    def is_connected(self) -> bool:
        return self.inner.is_connected

    @property
    def is_simulated(self) -> bool:
        return self.inner.is_simulated

    def move(self, width_m: float, *, speed_mps: float = 0.05, force_n: float = 40.0, wait: bool = True) -> GripperState:
        self.limits.check_gripper(width_m, force_n, self.max_width_m)
        if self.dry_run_mode:
            self.dry_run.gripper_commands.append((float(width_m), float(speed_mps), float(force_n)))
            self._dry_width = float(width_m)
            log.info("DRY RUN: would move the gripper to %.1f mm at %.0f N, not sent", width_m * 1e3, force_n)
            return self.state()
        return self.inner.move(width_m, speed_mps=speed_mps, force_n=force_n, wait=wait)

    def state(self) -> GripperState:
        if self.dry_run_mode:
            return GripperState(self._dry_width, False, False)
        return self.inner.state()


def plot_dry_run(record: DryRunRecord, model, path, *, workspace_box_m=WORKSPACE_BOX_M) -> None:
    """Draw the TCP paths of a dry run (and the workspace box) into an image file."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    for k, traj in enumerate(record.trajectories):
        p = np.array([model.fk(q, "tcp").translation for q in traj.positions[::max(1, len(traj.positions) // 200)]])
        ax.plot(p[:, 0], p[:, 1], p[:, 2], label=f"motion {k} ({traj.duration:.1f} s)")
        ax.scatter(*p[-1], s=12)
    b = np.asarray(workspace_box_m).reshape(3, 2)
    for x in b[0]:
        for y in b[1]:
            ax.plot([x, x], [y, y], b[2], color="0.7", lw=0.6)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("dry run: planned TCP paths (base frame)")
    if record.trajectories:
        ax.legend(fontsize=7)
    fig.savefig(str(path), dpi=100)
    plt.close(fig)
