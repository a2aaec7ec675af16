"""Jerk-limited, time-optimal joint trajectories with Ruckig.

Trajectories stop at every waypoint (rest-to-rest segments): that is what a scan needs (steady frames at each view
are not required, but stopping keeps the camera path predictable) and what grasp motions need between their
Cartesian segments. Limits are the robot's velocity / acceleration / jerk limits scaled by ``speed_scale``.
Units: rad, rad/s, rad/s², rad/s³, s.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from roboseg.errors import TrajectoryError
from roboseg.interfaces.arm import JointTrajectory
from roboseg.robot.config import RobotConfig

log = logging.getLogger(__name__)

DEFAULT_CONTROL_PERIOD_S = 0.008  # UR CB3 controller period (125 Hz); e-Series runs at 0.002 s
LIMIT_CHECK_TOLERANCE = 1e-6  # relative slack for floating-point round-off when checking limits


@dataclass(frozen=True)
class JointLimits:
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    @classmethod
    def from_config(cls, cfg: RobotConfig, speed_scale: float | None = None) -> "JointLimits":
        s = cfg.speed_scale if speed_scale is None else speed_scale
        if not 0.0 < s <= 1.0:
            raise TrajectoryError(f"speed scale must be in (0, 1], got {s}")
        return cls(np.asarray(cfg.max_velocity) * s, np.asarray(cfg.max_acceleration) * s,
                   np.asarray(cfg.max_jerk) * s)


def _segment(q0: np.ndarray, q1: np.ndarray, limits: JointLimits):
    from ruckig import InputParameter, Result, Ruckig, Trajectory

    dofs = len(q0)
    otg = Ruckig(dofs)
    inp = InputParameter(dofs)
    inp.current_position = q0.tolist()
    inp.current_velocity = [0.0] * dofs
    inp.current_acceleration = [0.0] * dofs
    inp.target_position = q1.tolist()
    inp.target_velocity = [0.0] * dofs
    inp.target_acceleration = [0.0] * dofs
    inp.max_velocity = limits.velocity.tolist()
    inp.max_acceleration = limits.acceleration.tolist()
    inp.max_jerk = limits.jerk.tolist()
    traj = Trajectory(dofs)
    result = otg.calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise TrajectoryError(f"Ruckig failed ({result}) from {np.round(q0, 3).tolist()} to {np.round(q1, 3).tolist()}")
    return traj


def plan_trajectory(waypoints: Sequence[np.ndarray], cfg: RobotConfig, *, dt: float = DEFAULT_CONTROL_PERIOD_S,
                    speed_scale: float | None = None, limits: JointLimits | None = None) -> JointTrajectory:
    """A rest-to-rest trajectory through ``waypoints`` (each (6,) rad), sampled every ``dt`` seconds."""
    if len(waypoints) < 2:
        raise TrajectoryError(f"a trajectory needs at least 2 waypoints, got {len(waypoints)}")
    if dt <= 0:
        raise TrajectoryError(f"sample period must be positive, got {dt} s")
    limits = limits or JointLimits.from_config(cfg, speed_scale)
    wps = [np.asarray(w, dtype=np.float64).reshape(-1) for w in waypoints]
    if any(w.shape != wps[0].shape or not np.all(np.isfinite(w)) for w in wps):
        raise TrajectoryError("waypoints must all be finite and of the same length")
    times, pos, vel = [np.zeros(1)], [wps[0][None, :]], [np.zeros((1, len(wps[0])))]
    t_offset = 0.0
    for q0, q1 in zip(wps[:-1], wps[1:]):
        if np.allclose(q0, q1, atol=1e-9):
            continue
        traj = _segment(q0, q1, limits)
        n = max(1, int(np.ceil(traj.duration / dt)))
        ts = np.linspace(0.0, traj.duration, n + 1)[1:]
        samples = [traj.at_time(float(t)) for t in ts]
        times.append(t_offset + ts)
        pos.append(np.array([s[0] for s in samples]))
        vel.append(np.array([s[1] for s in samples]))
        t_offset += traj.duration
    return JointTrajectory(np.concatenate(times), np.concatenate(pos), np.concatenate(vel))


def segment_duration(q0, q1, cfg: RobotConfig, speed_scale: float | None = None) -> float:
    """Time-optimal rest-to-rest duration (s) between two configurations."""
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    if np.allclose(q0, q1, atol=1e-9):
        return 0.0
    return float(_segment(q0, q1, JointLimits.from_config(cfg, speed_scale)).duration)


@dataclass
class LimitReport:
    ok: bool
    max_velocity_ratio: float
    max_acceleration_ratio: float
    message: str = ""


def check_limits(traj: JointTrajectory, cfg: RobotConfig, *, speed_scale: float | None = None,
                 limits: JointLimits | None = None) -> LimitReport:
    """Check velocity (from the trajectory) and acceleration (finite differences) against the limits."""
    limits = limits or JointLimits.from_config(cfg, speed_scale)
    if len(traj.times) < 3:
        return LimitReport(True, 0.0, 0.0)
    v = traj.velocities if traj.velocities is not None else np.gradient(traj.positions, traj.times, axis=0)
    dt = np.diff(traj.times)
    a = np.diff(v, axis=0) / dt[:, None]
    v_ratio = float(np.max(np.abs(v) / limits.velocity))
    a_ratio = float(np.max(np.abs(a) / limits.acceleration))
    ok = v_ratio <= 1.0 + LIMIT_CHECK_TOLERANCE and a_ratio <= 1.0 + 1e-2  # finite differences smear accelerations
    msg = "" if ok else f"velocity at {v_ratio:.3f}x and acceleration at {a_ratio:.3f}x of the limits"
    return LimitReport(ok, v_ratio, a_ratio, msg)
