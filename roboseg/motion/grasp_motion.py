"""Collision-aware grasp motions: pre-grasp, straight-line approach, lift; and their way back.

For a grasp TCP pose ``T_base_tcp`` (z = approach, x = closing direction, origin at the pad centres) and an
approach direction, the planner

1. solves IK for the grasp, vetoing colliding solutions (the object may sit between the fingers) and solutions
   within ``joint_limit_margin_rad`` of a joint limit; several IK branches are tried in turn;
2. walks the approach line back to the pre-grasp (``pregrasp_distance_m`` against the approach) and the lift line
   up (+z of the base) in ``cartesian_step_m`` steps, each IK-solved from the previous sample: a joint jump above
   ``max_joint_step_rad`` is an IK discontinuity (a branch switch or a singularity), every sample is checked for
   joint limits and collisions;
3. times the Cartesian segments with a 1-DoF jerk-limited Ruckig profile along the path length (Cartesian speed
   limit and the joint limits mapped through dq/ds), and the transit start -> pre-grasp with the joint-space
   Ruckig planner (:func:`roboseg.motion.trajectory.plan_trajectory`), collision-checked every
   ``joint_check_step_rad`` of joint motion;
4. returns a :class:`GraspMotion` (segments to_pregrasp, approach, lift, place, retreat) or raises
   :class:`roboseg.errors.MotionPlanningError` naming the stage, the reason and the colliding bodies.

Units: m, rad, s.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
from pydantic import Field

from roboseg.config_base import Section
from roboseg.errors import MotionPlanningError, TrajectoryError, UnreachableError
from roboseg.geometry.transforms import Transform
from roboseg.interfaces.arm import JointTrajectory
from roboseg.motion.collision import CollisionChecker
from roboseg.motion.trajectory import DEFAULT_CONTROL_PERIOD_S, JointLimits, check_limits, plan_trajectory
from roboseg.robot.config import RobotConfig
from roboseg.robot.model import RobotModel

log = logging.getLogger(__name__)

TO_PREGRASP, APPROACH, LIFT, PLACE, RETREAT = "to_pregrasp", "approach", "lift", "place", "retreat"
# A dense-path sample this close (m) to the end is merged with it.
PATH_END_TOLERANCE_M = 1e-6
# Cartesian timing is re-planned this much slower when the sampled joint motion overshoots a joint limit.
CARTESIAN_SLOWDOWN = 0.7
CARTESIAN_TIMING_ATTEMPTS = 4
# TCP speed of joint-space moves is estimated from FK samples this far apart (s).
TCP_SPEED_SAMPLE_PERIOD_S = 0.04


class GraspMotionConfig(Section):
    """How grasp motions are built."""

    pregrasp_distance_m: float = Field(0.08, gt=0, description="pre-grasp stand-off against the approach [m]")
    lift_height_m: float = Field(0.10, gt=0, description="lift distance along base +z [m]")
    cartesian_step_m: float = Field(0.005, gt=0, description="spacing of IK samples on straight-line segments [m]")
    max_joint_step_rad: float = Field(0.12, gt=0, description="largest joint change between consecutive "
                                                              "Cartesian samples before it is a discontinuity [rad]")
    joint_check_step_rad: float = Field(0.02, gt=0, description="collision-check spacing along joint-space "
                                                                "segments (max joint change) [rad]")
    joint_limit_margin_rad: float = Field(0.02, ge=0, description="required distance to the joint limits [rad]")
    approach_speed_mps: float = Field(0.05, gt=0, description="TCP speed on the approach and retreat [m/s]")
    lift_speed_mps: float = Field(0.05, gt=0, description="TCP speed on the lift and place-back [m/s]")
    max_tcp_speed_mps: float = Field(0.25, gt=0, description="TCP speed cap of joint-space moves (they are "
                                                             "slowed down to respect it; keep it within "
                                                             "motion.safety.max_tcp_speed_mps) [m/s]")
    cartesian_acceleration_mps2: float = Field(0.25, gt=0, description="TCP acceleration on straight lines [m/s^2]")
    cartesian_jerk_mps3: float = Field(2.5, gt=0, description="TCP jerk on straight lines [m/s^3]")
    transit_raise_m: float = Field(0.15, ge=0, description="height above the pre-grasp of the detour waypoint "
                                                           "tried when the direct transit collides [m]")
    ik_branches: int = Field(4, ge=1, description="grasp IK solutions (branches) tried before giving up [-]")
    dt_s: float = Field(DEFAULT_CONTROL_PERIOD_S, gt=0, description="trajectory sample period [s]")


@dataclass
class MotionSegment:
    """One piece of a grasp motion: a trajectory and the gripper opening it is checked (and executed) with."""

    name: str
    trajectory: JointTrajectory
    opening_m: float
    cartesian: bool
    object_between_fingers: bool

    @property
    def duration(self) -> float:
        return self.trajectory.duration


@dataclass
class GraspMotion:
    """A planned grasp: start -> pre-grasp -> approach -> (close) -> lift, and place -> (open) -> retreat."""

    T_base_tcp: Transform
    approach: np.ndarray
    opening_m: float
    q_start: np.ndarray
    q_pregrasp: np.ndarray
    q_grasp: np.ndarray
    q_lift: np.ndarray
    segments: dict[str, MotionSegment]
    lift_height_m: float = 0.0
    collision_checks: int = 0
    planning_time_s: float = 0.0
    ik_branch: int = 0
    meta: dict = field(default_factory=dict)

    def segment(self, name: str) -> MotionSegment:
        if name not in self.segments:
            raise KeyError(f"no segment {name!r}; segments: {', '.join(self.segments)}")
        return self.segments[name]

    @property
    def duration(self) -> float:
        return float(sum(s.duration for s in self.segments.values()))

    def summary(self) -> dict:
        return {"segments": {n: round(s.duration, 3) for n, s in self.segments.items()},
                "collision_checks": self.collision_checks, "planning_time_s": round(self.planning_time_s, 4),
                "ik_branch": self.ik_branch, "opening_m": self.opening_m}


def reversed_trajectory(traj: JointTrajectory) -> JointTrajectory:
    """The same path run backwards with the same timing."""
    t = traj.times[-1] - traj.times[::-1]
    v = None if traj.velocities is None else -traj.velocities[::-1]
    return JointTrajectory(t.copy(), traj.positions[::-1].copy(), None if v is None else v.copy())


class GraspMotionPlanner:
    """Plans grasp motions with a :class:`RobotModel` (IK) and a :class:`CollisionChecker` (its current scene)."""

    def __init__(self, model: RobotModel, checker: CollisionChecker, cfg: GraspMotionConfig | None = None,
                 robot_cfg: RobotConfig | None = None):
        self.model = model
        self.checker = checker
        self.cfg = cfg or GraspMotionConfig()
        self.robot_cfg = robot_cfg or model.cfg
        self.limits = JointLimits.from_config(self.robot_cfg)
        self._checks = 0

    # --- public --------------------------------------------------------------------------------------------
    def plan(self, T_base_tcp: Transform, *, opening_m: float, q_start, approach=None) -> GraspMotion:
        """Plan the grasp at TCP pose ``T_base_tcp`` with the fingers ``opening_m`` apart before closing.

        approach: unit direction (base frame) of the final straight move; default the TCP z axis.
        Raises MotionPlanningError (stage, reason, colliding bodies) when no IK branch gives a valid motion.
        """
        t0 = time.perf_counter()
        self._checks = 0
        q_start = self.model._check_q(q_start)
        if T_base_tcp.parent not in ("base", "?"):
            raise ValueError(f"grasp target must be expressed in the base frame, got {T_base_tcp.name}")
        T_base_tcp = T_base_tcp.renamed("base", "tcp")
        opening = float(opening_m)
        if not 0.0 < opening <= self.checker.gripper.max_opening_m + 1e-9:
            raise ValueError(f"opening must be in (0, {self.checker.gripper.max_opening_m}] m, got {opening}")
        a = T_base_tcp.rotation[:, 2] if approach is None else np.asarray(approach, dtype=np.float64)
        if a.shape != (3,) or not np.isfinite(a).all() or np.linalg.norm(a) < 1e-9:
            raise ValueError(f"approach must be a non-zero 3-vector in the base frame, got {approach}")
        a = a / np.linalg.norm(a)

        accept = self._acceptor(opening)
        tried: list[np.ndarray] = []
        failures: list[MotionPlanningError] = []
        for branch in range(self.cfg.ik_branches):
            def accept_new(q, _tried=tuple(tried)):
                return all(np.max(np.abs(q - p)) > self.cfg.max_joint_step_rad for p in _tried) and accept(q)
            try:
                ik = self.model.ik(T_base_tcp, "tcp", q_current=q_start, accept=accept_new,
                                   rng=np.random.default_rng(branch))
            except UnreachableError as exc:
                if not failures:
                    failures.append(self._ik_failure(T_base_tcp, opening, q_start, exc))
                break
            tried.append(ik.q)
            try:
                motion = self._plan_branch(T_base_tcp, a, opening, q_start, ik.q)
            except MotionPlanningError as exc:
                log.debug("grasp IK branch %d failed: %s", branch, exc)
                failures.append(exc)
                continue
            motion.ik_branch = branch
            motion.collision_checks = self._checks
            motion.planning_time_s = time.perf_counter() - t0
            log.info("grasp motion planned in %.1f ms (branch %d, %d collision checks, %.2f s of motion)",
                     motion.planning_time_s * 1e3, branch, self._checks, motion.duration)
            return motion
        raise _most_informative(failures)

    def plan_for_grasp(self, grasp, *, q_start, opening_m: float | None = None) -> GraspMotion:
        """Plan for a :class:`roboseg.grasping.grasp.Grasp` (x approach, y closing, origin at the fingertips).

        The TCP goes to ``grasp.tcp_pose()`` (the convention of ``roboseg.grasping.grasp.grasp_to_tcp``: the pad
        centre behind the fingertips, z along the grasp's approach, x along its closing direction).
        """
        T = grasp.tcp_pose(self.checker.gripper.tip_z_m)
        opening = min(float(grasp.width_m if opening_m is None else opening_m), self.checker.gripper.max_opening_m)
        return self.plan(T, opening_m=opening, q_start=q_start, approach=grasp.approach)

    def plan_joint_move(self, q_start, q_goal, *, opening_m: float | None = None, name: str = "move",
                        object_between_fingers: bool = False) -> MotionSegment:
        """A collision-checked joint-space Ruckig move (e.g. back home)."""
        q0, q1 = self.model._check_q(q_start), self.model._check_q(q_goal)
        opening = self.checker.gripper.max_opening_m if opening_m is None else float(opening_m)
        traj = self._joint_segment(name, q0, q1, opening, object_between_fingers)
        return MotionSegment(name, traj, opening, False, object_between_fingers)

    # --- internals -----------------------------------------------------------------------------------------
    def _acceptor(self, opening: float):
        margin = self.cfg.joint_limit_margin_rad

        def accept(q) -> bool:
            if not self.model.within_limits(q, margin):
                return False
            self._checks += 1
            return self.checker.is_free(q, opening, allow_object_between_fingers=True)
        return accept

    def _ik_failure(self, T: Transform, opening: float, q_start, exc: UnreachableError) -> MotionPlanningError:
        """Explain an IK failure: out of reach, or every solution vetoed (say by what)."""
        if "vetoed" not in exc.reason:
            return MotionPlanningError("grasp IK", "unreachable", str(exc))
        try:  # the solution without the veto tells what was wrong with it
            q = self.model.ik(T, "tcp", q_current=q_start).q
        except UnreachableError:
            return MotionPlanningError("grasp IK", "unreachable", str(exc))
        if not self.model.within_limits(q, self.cfg.joint_limit_margin_rad):
            return MotionPlanningError("grasp IK", "joint_limit", _limit_detail(self.model, q,
                                                                                self.cfg.joint_limit_margin_rad))
        rep = self.checker.check(q, opening, allow_object_between_fingers=True)
        return MotionPlanningError("grasp IK", "collision", "every IK solution collides", pairs=rep.pairs)

    def _plan_branch(self, T_grasp: Transform, a: np.ndarray, opening: float, q_start: np.ndarray,
                     q_grasp: np.ndarray) -> GraspMotion:
        cfg = self.cfg
        # approach, walked backwards from the grasp to the pre-grasp
        back = self._cartesian_path(APPROACH, T_grasp, -a, cfg.pregrasp_distance_m, q_grasp, opening, True)
        q_pre = back[-1]
        rep = self.checker.check(q_pre, opening)
        self._checks += 1
        if rep.colliding:
            raise MotionPlanningError("pre-grasp", "collision", pairs=rep.pairs)
        up = self._cartesian_path(LIFT, T_grasp, np.array([0.0, 0.0, 1.0]), cfg.lift_height_m, q_grasp, opening,
                                  True)
        approach_path = back[::-1]
        approach_traj = self._time_cartesian(APPROACH, approach_path, cfg.pregrasp_distance_m,
                                             cfg.approach_speed_mps)
        lift_traj = self._time_cartesian(LIFT, up, cfg.lift_height_m, cfg.lift_speed_mps)
        to_pre = self._transit(q_start, q_pre, T_grasp, a, opening)
        segments = {
            TO_PREGRASP: MotionSegment(TO_PREGRASP, to_pre, opening, False, False),
            APPROACH: MotionSegment(APPROACH, approach_traj, opening, True, True),
            LIFT: MotionSegment(LIFT, lift_traj, opening, True, True),
            PLACE: MotionSegment(PLACE, reversed_trajectory(lift_traj), opening, True, True),
            RETREAT: MotionSegment(RETREAT, reversed_trajectory(approach_traj), opening, True, True),
        }
        return GraspMotion(T_grasp, a, opening, q_start.copy(), q_pre.copy(), q_grasp.copy(), up[-1].copy(), segments,
                           lift_height_m=cfg.lift_height_m)

    def _transit(self, q_start: np.ndarray, q_pre: np.ndarray, T_grasp: Transform, a: np.ndarray,
                 opening: float) -> JointTrajectory:
        """start -> pre-grasp in joint space; if that sweeps through something, via a waypoint above the pre-grasp."""
        try:
            return self._joint_segment(TO_PREGRASP, q_start, q_pre, opening, False)
        except MotionPlanningError as exc:
            if exc.reason != "collision":
                raise
            direct = exc  # Python unbinds the ``as`` name when the except block ends
        m = T_grasp.matrix.copy()
        m[:3, 3] += -a * self.cfg.pregrasp_distance_m + np.array([0.0, 0.0, self.cfg.transit_raise_m])
        try:
            q_up = self.model.ik(Transform(m, "base", "tcp"), "tcp", q_current=q_pre, accept=self._acceptor(opening)).q
            first = self._joint_segment(TO_PREGRASP, q_start, q_up, opening, False)
            second = self._joint_segment(TO_PREGRASP, q_up, q_pre, opening, False)
        except (UnreachableError, MotionPlanningError) as exc:
            raise MotionPlanningError(TO_PREGRASP, direct.reason, f"{direct.detail}; via a waypoint "
                                      f"{self.cfg.transit_raise_m} m above the pre-grasp: {exc}", pairs=direct.pairs,
                                      sample_index=direct.sample_index) from None
        log.debug("transit to the pre-grasp goes via a raised waypoint")
        return JointTrajectory(np.concatenate([first.times, first.times[-1] + second.times[1:]]),
                               np.concatenate([first.positions, second.positions[1:]]),
                               np.concatenate([first.velocities, second.velocities[1:]]))

    def _cartesian_path(self, stage: str, T0: Transform, direction: np.ndarray, length: float, q0: np.ndarray,
                        opening: float, allow_object: bool) -> list[np.ndarray]:
        """Joint samples along the straight TCP line T0 + s * direction, s in [0, length], orientation fixed."""
        cfg = self.cfg
        n = max(1, int(np.ceil(length / cfg.cartesian_step_m - PATH_END_TOLERANCE_M)))
        qs = [q0]
        q = q0
        margin = cfg.joint_limit_margin_rad
        for i in range(1, n + 1):
            m = T0.matrix.copy()
            m[:3, 3] += direction * (length * i / n)
            target = Transform(m, "base", "tcp")
            try:
                q_new = self.model.ik(target, "tcp", q_current=q, n_random_seeds=0, max_solutions=1).q
            except UnreachableError as exc:
                raise MotionPlanningError(stage, "unreachable", f"{length * i / n * 1e3:.0f} mm along the line: {exc}",
                                          sample_index=i) from None
            jump = float(np.max(np.abs(q_new - q)))
            if jump > cfg.max_joint_step_rad:
                j = int(np.argmax(np.abs(q_new - q)))
                raise MotionPlanningError(stage, "ik_discontinuity",
                                          f"joint {self.model.joint_names[j]} jumps {jump:.3f} rad between samples "
                                          f"{length * (i - 1) / n * 1e3:.0f} and {length * i / n * 1e3:.0f} mm "
                                          f"(limit {cfg.max_joint_step_rad} rad)", sample_index=i)
            if not self.model.within_limits(q_new, margin):
                raise MotionPlanningError(stage, "joint_limit", _limit_detail(self.model, q_new, margin),
                                          sample_index=i)
            rep = self.checker.check(q_new, opening, allow_object_between_fingers=allow_object)
            self._checks += 1
            if rep.colliding:
                raise MotionPlanningError(stage, "collision", f"{length * i / n * 1e3:.0f} mm along the line",
                                          pairs=rep.pairs, sample_index=i)
            qs.append(q_new)
            q = q_new
        return qs

    def _time_cartesian(self, stage: str, path: list[np.ndarray], length: float, speed_mps: float) -> JointTrajectory:
        """Jerk-limited timing of a dense joint path along its Cartesian length (1-DoF Ruckig on s)."""
        from ruckig import InputParameter, Result, Ruckig, Trajectory

        cfg = self.cfg
        P = np.asarray(path)
        n = len(P) - 1
        s_knots = np.linspace(0.0, length, n + 1)
        dq_ds = np.abs(np.diff(P, axis=0)) / (length / n)  # (n, 6) rad/m
        peak = np.maximum(dq_ds.max(axis=0), 1e-9)
        v_max = min(speed_mps, float(np.min(self.limits.velocity / peak)))
        a_max = min(cfg.cartesian_acceleration_mps2, float(np.min(self.limits.acceleration / peak)))
        j_max = min(cfg.cartesian_jerk_mps3, float(np.min(self.limits.jerk / peak)))
        for _attempt in range(CARTESIAN_TIMING_ATTEMPTS):
            otg, inp, tr = Ruckig(1), InputParameter(1), Trajectory(1)
            inp.current_position, inp.target_position = [0.0], [length]
            inp.current_velocity = inp.current_acceleration = [0.0]
            inp.target_velocity = inp.target_acceleration = [0.0]
            inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v_max], [a_max], [j_max]
            if otg.calculate(inp, tr) not in (Result.Working, Result.Finished):
                raise MotionPlanningError(stage, "trajectory", "Ruckig could not time the straight line")
            steps = max(1, int(np.ceil(tr.duration / cfg.dt_s)))
            ts = np.linspace(0.0, tr.duration, steps + 1)
            s = np.empty_like(ts)
            sd = np.empty_like(ts)
            for k, t in enumerate(ts):
                pos, vel, _acc = tr.at_time(float(t))
                s[k], sd[k] = pos[0], vel[0]
            s = np.clip(s, 0.0, length)
            q = np.column_stack([np.interp(s, s_knots, P[:, j]) for j in range(P.shape[1])])
            seg = np.clip(np.searchsorted(s_knots, s, side="right") - 1, 0, n - 1)
            qd = (np.diff(P, axis=0) / (length / n))[seg] * sd[:, None]
            traj = JointTrajectory(ts, q, qd)
            if check_limits(traj, self.robot_cfg, limits=self.limits).ok:
                return traj
            v_max, a_max, j_max = v_max * CARTESIAN_SLOWDOWN, a_max * CARTESIAN_SLOWDOWN, j_max * CARTESIAN_SLOWDOWN
        raise MotionPlanningError(stage, "trajectory", "joint limits exceeded even at reduced Cartesian speed")

    def _peak_tcp_speed(self, traj: JointTrajectory) -> float:
        """Largest TCP speed (m/s) of a joint-space trajectory, from FK every few samples."""
        step = max(1, int(round(TCP_SPEED_SAMPLE_PERIOD_S / self.cfg.dt_s)))
        idx = np.unique(np.r_[np.arange(0, len(traj.times), step), len(traj.times) - 1])
        if len(idx) < 2:
            return 0.0
        p = np.array([self.model.fk(traj.positions[i], "tcp").translation for i in idx])
        return float(np.max(np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(traj.times[idx])))

    def _joint_segment(self, stage: str, q0: np.ndarray, q1: np.ndarray, opening: float,
                       allow_object: bool) -> JointTrajectory:
        limits = self.limits
        for _attempt in range(CARTESIAN_TIMING_ATTEMPTS):
            try:
                traj = plan_trajectory([q0, q1], self.robot_cfg, dt=self.cfg.dt_s, limits=limits)
            except TrajectoryError as exc:
                raise MotionPlanningError(stage, "trajectory", str(exc)) from None
            speed = self._peak_tcp_speed(traj)
            if speed <= self.cfg.max_tcp_speed_mps:
                break
            # slow the whole profile down: velocity by s, acceleration by s^2, jerk by s^3 keeps its shape
            s = CARTESIAN_SLOWDOWN * self.cfg.max_tcp_speed_mps / speed
            limits = JointLimits(limits.velocity * s, limits.acceleration * s ** 2, limits.jerk * s ** 3)
        else:
            raise MotionPlanningError(stage, "trajectory", f"TCP speed {speed:.2f} m/s stays above "
                                                           f"{self.cfg.max_tcp_speed_mps} m/s")
        margin = self.cfg.joint_limit_margin_rad
        last = None
        for k, q in enumerate(traj.positions):
            if last is not None and k != len(traj.positions) - 1 and \
                    np.max(np.abs(q - last)) < self.cfg.joint_check_step_rad:
                continue
            last = q
            if not self.model.within_limits(q, margin):
                raise MotionPlanningError(stage, "joint_limit", _limit_detail(self.model, q, margin), sample_index=k)
            rep = self.checker.check(q, opening, allow_object_between_fingers=allow_object)
            self._checks += 1
            if rep.colliding:
                raise MotionPlanningError(stage, "collision", f"at t = {traj.times[k]:.2f} s", pairs=rep.pairs,
                                          sample_index=k)
        return traj


def _limit_detail(model: RobotModel, q: np.ndarray, margin: float) -> str:
    low = q - (model.lower + margin)
    high = (model.upper - margin) - q
    j = int(np.argmin(np.minimum(low, high)))
    bound = model.lower[j] + margin if low[j] < high[j] else model.upper[j] - margin
    return f"joint {model.joint_names[j]} at {q[j]:.3f} rad, limit {bound:.3f} rad (with {margin} rad margin)"


_STAGE_ORDER = {"grasp IK": 0, APPROACH: 1, "pre-grasp": 2, LIFT: 3, TO_PREGRASP: 4}


def _most_informative(failures: list[MotionPlanningError]) -> MotionPlanningError:
    """The failure of the branch that got furthest (later stages say more about what is wrong)."""
    if not failures:
        return MotionPlanningError("grasp IK", "unreachable", "no IK branch to try")
    best = max(failures, key=lambda e: _STAGE_ORDER.get(e.stage, 0))
    if len(failures) > 1:
        others = "; ".join(f"{e.stage}: {e.reason}" for e in failures if e is not best)
        detail = (best.detail + "; " if best.detail else "") + f"other IK branches: {others}"
        return MotionPlanningError(best.stage, best.reason, detail, pairs=best.pairs, sample_index=best.sample_index)
    return best
