"""Execute a grasp in the digital twin, gripper only and kinematically: the acceptance check that proposals hold.

The arm is set by IK (``RobotModel``) along a straight approach from a pre-grasp stand-off, tracked at
``TCP_SPEED_MPS`` by the twin's position servos (targets interpolated every control period, velocity fed forward),
the gripper closes with ``CLOSE_FORCE_N``, the TCP lifts straight up by ``LIFT_HEIGHT_M``, and the object's rise
tells whether it held. No motion planning and no arm-collision check here: this tests the grasp, not the path
(``reach_check`` offers the planner's IK + collision test as a feasibility callable for selection).
Simulation only (MuJoCo twin); every call logs that it is simulated.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from roboseg.errors import RoboSegError
from roboseg.geometry.transforms import Transform
from roboseg.grasping.grasp import Grasp
from roboseg.motion.execution import ExecutionConfig

log = logging.getLogger(__name__)

PREGRASP_STANDOFF_M = 0.10
LIFT_HEIGHT_M = 0.10
# A lift counts as held when the object rose at least this share of the lift.
HELD_FRACTION = 0.8
CARTESIAN_STEP_M = 0.01
# Straight approach and lift at this TCP speed, the joint targets interpolated every control period with a velocity
# feed-forward: a staircase of targets lets the position servos lag the path by centimetres, and a gripper off its
# path sweeps into parts the plan kept clear of (a mug handle's upper bow) [m/s].
TCP_SPEED_MPS = 0.05
CLOSE_TIME_S = 1.2
HOLD_TIME_S = 0.5
# Closing force limit [N]: the pipeline's own (``ExecutionConfig.grip_force_n``, 100 N: 0.43 of a Robotiq 2F-85's
# 235 N and the safety limit's default), so the trials measure what a run executes. A 1.5 kg pot lifted by one side
# handle (centre of mass ~0.14 m out) loads a 6 mm handle bar with ~2 N m; pads of friction 1.5 squeezing it resist
# rolling with about 2 * mu * F * r = 2 * 1.5 * 100 N * 0.006 m = 1.8 N m, plus the pressure along any clamped arm.
CLOSE_FORCE_N = float(ExecutionConfig.model_fields["grip_force_n"].default)
# Extra opening before closing, beyond the grasp's own width, capped at the stroke [m].
OPENING_MARGIN_M = 0.0


@dataclass
class TwinTrial:
    """Outcome: held (object rose >= HELD_FRACTION of the lift), part_ok (both fingers touch the grasp's part),
    rise_m, contacts (part indices per finger after the lift), error (why it could not run, else '')."""


    held: bool
    part_ok: bool
    rise_m: float
    contacts: dict
    error: str = ""
    tcp_error_m: float = float("nan")  # TCP position error at the grasp pose, before closing
    object_pushed_m: float = float("nan")  # how far the approach pushed the object before closing


def _line(a: Transform, b: Transform, step_m: float) -> list[Transform]:
    n = max(1, int(np.ceil(np.linalg.norm(b.translation - a.translation) / step_m)))
    return [Transform.from_rt(a.rotation, a.translation + (b.translation - a.translation) * k / n, a.parent, a.child)
            for k in range(1, n + 1)]


def _follow(twin, qs: list[np.ndarray]) -> None:
    """Track the joint path ``qs`` (one configuration per ``CARTESIAN_STEP_M`` of TCP travel) at
    ``TCP_SPEED_MPS``: targets interpolated every control period, with the segment's joint velocity fed forward."""
    seg_time = CARTESIAN_STEP_M / TCP_SPEED_MPS
    n = max(1, int(round(seg_time / twin.control_period)))
    for q0, q1 in zip(qs[:-1], qs[1:]):
        qd = (q1 - q0) / seg_time
        for k in range(1, n + 1):
            twin.set_arm_targets(q0 + (q1 - q0) * (k / n), qd)
            twin.step_control()
    twin.set_arm_targets(qs[-1])


def execute_grasp(twin, robot, grasp: Grasp, part_index: int | None = None, *,
                  tcp_behind_fingertips_m: float | None = None, force_n: float = CLOSE_FORCE_N) -> TwinTrial:
    """Run ``grasp`` in ``twin`` (a ``roboseg.sim.twin.DigitalTwin``) with ``robot`` (a ``RobotModel``).

    part_index: the object part the grasp should land on (checked against the pad contacts); force_n: closing
    force limit [N].
    """
    from roboseg.sim.scene import GRIPPER_MAX_OPENING_M

    log.info("simulated grasp trial in the MuJoCo twin (gripper only, kinematic arm placement)")
    kw = {} if tcp_behind_fingertips_m is None else {"tcp_behind_fingertips_m": tcp_behind_fingertips_m}
    T_grasp = grasp.tcp_pose(**kw)
    T_pre = grasp.pregrasp_tcp_pose(PREGRASP_STANDOFF_M, **kw)
    T_lift = Transform.from_rt(T_grasp.rotation, T_grasp.translation + [0.0, 0.0, LIFT_HEIGHT_M], "base", "tcp")
    try:
        q = robot.ik(T_pre, robot.TCP, q_current=robot.cfg.home_q).q
        path_in = [robot.ik(T, robot.TCP, q_current=q).q for T in _line(T_pre, T_grasp, CARTESIAN_STEP_M)]
        q_grasp = path_in[-1] if path_in else q
        path_up = []
        qc = q_grasp
        for T in _line(T_grasp, T_lift, CARTESIAN_STEP_M):
            qc = robot.ik(T, robot.TCP, q_current=qc).q
            path_up.append(qc)
    except RoboSegError as exc:
        return TwinTrial(False, False, 0.0, {}, f"IK: {exc}")
    start_xyz = twin.object_pose().translation.copy()
    z0 = float(start_xyz[2])
    twin.set_gripper(min(GRIPPER_MAX_OPENING_M, grasp.width_m + OPENING_MARGIN_M))
    twin.set_arm_state(q)
    twin.step(0.3)
    _follow(twin, [q] + path_in)
    twin.step(0.2)
    reached, rot_err = T_grasp.distance(twin.tcp_pose())
    moved = float(np.linalg.norm(twin.object_pose().translation - np.asarray(start_xyz)))
    twin.set_gripper(0.0, force_n=force_n)
    twin.step(CLOSE_TIME_S)
    _follow(twin, [q_grasp] + path_up)
    twin.step(HOLD_TIME_S)
    rise = float(twin.object_pose().translation[2]) - z0
    contacts = twin.pad_contacts()
    part_ok = part_index is not None and part_index in contacts["left"] and part_index in contacts["right"]
    held = rise >= HELD_FRACTION * LIFT_HEIGHT_M
    return TwinTrial(held, part_ok, rise, contacts, tcp_error_m=reached, object_pushed_m=moved)


def reach_check(robot, checker=None, *, standoff_m: float = PREGRASP_STANDOFF_M,
                tcp_behind_fingertips_m: float | None = None):
    """A feasibility callable for selection: IK along the straight approach from the pre-grasp stand-off, and, with
    a ``roboseg.motion.collision.CollisionChecker`` (its scene set to the map cloud), no collision of the arm,
    gripper or camera on the way (points between the fingers allowed)."""
    kw = {} if tcp_behind_fingertips_m is None else {"tcp_behind_fingertips_m": tcp_behind_fingertips_m}

    def feasible(grasp: Grasp):
        T_grasp = grasp.tcp_pose(**kw)
        T_pre = grasp.pregrasp_tcp_pose(standoff_m, **kw)
        q = robot.ik(T_pre, robot.TCP, q_current=robot.cfg.home_q).q  # UnreachableError -> infeasible
        path = [q] + [q := robot.ik(T, robot.TCP, q_current=q).q for T in _line(T_pre, T_grasp, CARTESIAN_STEP_M)]
        if checker is not None:
            opening = min(grasp.width_m, checker.gripper.max_opening_m)
            for k, qq in enumerate(path):
                rep = checker.check(qq, opening, allow_object_between_fingers=True)
                if rep.colliding:
                    return False, f"collision at approach sample {k}: {rep.pairs[:3]}"
        return True, "reachable"

    return feasible
