"""UR5 kinematics with Pinocchio: forward kinematics and numerical inverse kinematics.

The model is the ``example-robot-data`` UR5 URDF. Poses are expressed in the UR controller's ``base`` frame
(the URDF's ``base_link`` is rotated 180° about z from it). Two operational frames are added from config:
``tcp`` (flange -> gripper TCP between the fingertips) and ``cam`` (flange -> camera optical frame, the
hand-eye transform). Units: rad, m.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from roboseg.errors import FrameNotFound, UnreachableError
from roboseg.geometry.transforms import Transform
from roboseg.robot.config import RobotConfig
from roboseg.robot.description import UR5_JOINT_NAMES, ur5_urdf_path

log = logging.getLogger(__name__)

# IK convergence: these are far below the 1 mm / 0.01 rad that grasping needs.
IK_POSITION_TOLERANCE_M = 1e-5
IK_ROTATION_TOLERANCE_RAD = 1e-4
IK_MAX_ITERATIONS = 120
IK_DAMPING = 1e-6  # Levenberg-Marquardt damping of the 6x6 system
IK_STEP_LIMIT_RAD = 0.5  # max joint step per iteration, keeps DLS from jumping across branches
IK_DEFAULT_RANDOM_SEEDS = 12
# A solution this close (joint-space norm, rad) to the current configuration is taken at once: descending from
# the current configuration found it, so no other branch can be nearer in practice.
IK_NEAR_ENOUGH_RAD = 0.6


@dataclass
class IKResult:
    q: np.ndarray
    position_error_m: float
    rotation_error_rad: float
    iterations: int
    seeds_tried: int
    time_s: float


class RobotModel:
    """Pinocchio model of the UR5 plus the configured TCP and camera frames."""

    BASE = "base"
    FLANGE = "tool0"
    TCP = "tcp"
    CAMERA = "cam"

    def __init__(self, cfg: RobotConfig | None = None, *, hand_eye: Transform | None = None):
        import pinocchio as pin

        self._pin = pin
        self.cfg = cfg or RobotConfig()
        self.urdf_path = self.cfg.urdf or str(ur5_urdf_path())
        self.model = pin.buildModelFromUrdf(self.urdf_path)
        self.data = self.model.createData()
        names = [self.model.names[i] for i in range(1, self.model.njoints)]
        if tuple(names) != UR5_JOINT_NAMES:
            raise ValueError(f"URDF {self.urdf_path} has joints {names}, expected the UR5's {UR5_JOINT_NAMES}")
        self.nq = self.model.nq
        self.joint_names = tuple(names)
        self.T_flange_tcp = self.cfg.tcp_offset.transform(self.FLANGE, self.TCP)
        self.T_flange_cam = (hand_eye or self.cfg.hand_eye.transform(self.FLANGE, self.CAMERA)).renamed(
            self.FLANGE, self.CAMERA)
        flange_id = self.model.getFrameId(self.cfg.flange_frame)
        flange = self.model.frames[flange_id]
        for name, T in ((self.TCP, self.T_flange_tcp), (self.CAMERA, self.T_flange_cam)):
            placement = flange.placement * pin.SE3(T.rotation.copy(), T.translation.copy())
            self.model.addFrame(pin.Frame(name, flange.parentJoint, flange_id, placement, pin.FrameType.OP_FRAME))
        self.data = self.model.createData()
        base_id = self.model.getFrameId(self.cfg.base_frame)
        pin.framesForwardKinematics(self.model, self.data, pin.neutral(self.model))
        # base frame pose in the URDF root (fixed): T_root_base
        self._T_base_root = self.data.oMf[base_id].inverse()
        self.lower = np.maximum(self.model.lowerPositionLimit, np.asarray(self.cfg.joint_lower))
        self.upper = np.minimum(self.model.upperPositionLimit, np.asarray(self.cfg.joint_upper))
        self.home_q = np.asarray(self.cfg.home_q, dtype=np.float64)

    # --- frames --------------------------------------------------------------------------------
    @property
    def frame_names(self) -> list[str]:
        return [f.name for f in self.model.frames]

    def _frame_id(self, frame: str) -> int:
        if not self.model.existFrame(frame):
            raise FrameNotFound(frame, self.frame_names)
        return self.model.getFrameId(frame)

    def _check_q(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=np.float64).reshape(-1)
        if q.shape != (self.nq,):
            raise ValueError(f"expected {self.nq} joint values (rad), got {q.shape[0]}")
        if not np.all(np.isfinite(q)):
            raise ValueError(f"joint values must be finite, got {q.tolist()}")
        return q

    # --- forward kinematics ----------------------------------------------------------------------
    def fk(self, q, frame: str = FLANGE) -> Transform:
        """``T_base_<frame>`` at joint angles ``q`` (rad)."""
        q = self._check_q(q)
        fid = self._frame_id(frame)
        self._pin.forwardKinematics(self.model, self.data, q)
        oMf = self._pin.updateFramePlacement(self.model, self.data, fid)
        M = self._T_base_root * oMf
        return Transform.from_rt(M.rotation, M.translation, self.BASE, frame)

    def fk_tcp(self, q) -> Transform:
        return self.fk(q, self.TCP)

    def fk_camera(self, q) -> Transform:
        return self.fk(q, self.CAMERA)

    def within_limits(self, q, margin_rad: float = 0.0) -> bool:
        q = self._check_q(q)
        return bool(np.all(q >= self.lower + margin_rad) and np.all(q <= self.upper - margin_rad))

    # --- inverse kinematics ----------------------------------------------------------------------
    def _solve_from(self, target_root, fid: int, q0: np.ndarray) -> tuple[np.ndarray, float, float, int]:
        pin = self._pin
        q = q0.copy()
        err_p = err_r = np.inf
        for it in range(1, IK_MAX_ITERATIONS + 1):
            pin.forwardKinematics(self.model, self.data, q)
            oMf = pin.updateFramePlacement(self.model, self.data, fid)
            # error in the local frame: log of oMf^-1 * target
            err6 = pin.log6(oMf.actInv(target_root)).vector
            err_p = float(np.linalg.norm(err6[:3]))
            err_r = float(np.linalg.norm(err6[3:]))
            if err_p < IK_POSITION_TOLERANCE_M and err_r < IK_ROTATION_TOLERANCE_RAD:
                return q, err_p, err_r, it
            J = pin.computeFrameJacobian(self.model, self.data, q, fid, pin.ReferenceFrame.LOCAL)
            dq = J.T @ np.linalg.solve(J @ J.T + IK_DAMPING * np.eye(6), err6)
            step = np.max(np.abs(dq))
            if step > IK_STEP_LIMIT_RAD:
                dq *= IK_STEP_LIMIT_RAD / step
            q = np.clip(q + dq, self.lower, self.upper)
        return q, err_p, err_r, IK_MAX_ITERATIONS

    def ik(self, T_base_target: Transform, frame: str = TCP, *, q_current=None, seeds=None,
           n_random_seeds: int = IK_DEFAULT_RANDOM_SEEDS, rng: np.random.Generator | None = None,
           max_solutions: int = 4, accept=None) -> IKResult:
        """Joint angles (rad) that put ``frame`` at ``T_base_target``, nearest to ``q_current``.

        Seeds: ``q_current``, any given ``seeds``, the home configuration, then ``n_random_seeds`` uniform draws
        within the joint limits (from ``rng``; default a fixed seed so calls are reproducible). Stops after
        ``max_solutions`` converged solutions and returns the one with the smallest joint distance to
        ``q_current`` (home when not given). ``accept(q) -> bool`` can veto solutions (e.g. collisions).
        Raises ``UnreachableError`` with the best residual when no seed converges.
        """
        if T_base_target.parent not in ("?", self.BASE):
            raise ValueError(f"IK targets are expressed in {self.BASE!r}, got {T_base_target.name}")
        t0 = time.perf_counter()
        pin = self._pin
        fid = self._frame_id(frame)
        T_root_target = self._T_base_root.inverse() * pin.SE3(T_base_target.rotation.copy(),
                                                              T_base_target.translation.copy())
        ref = self.home_q if q_current is None else self._check_q(q_current)
        rng = rng or np.random.default_rng(0)
        seed_list = [ref] + [self._check_q(s) for s in (seeds or [])] + [self.home_q]
        seed_list += [rng.uniform(np.maximum(self.lower, -np.pi), np.minimum(self.upper, np.pi))
                      for _ in range(n_random_seeds)]
        solutions: list[np.ndarray] = []
        best = (np.inf, np.inf)
        total_it = 0
        vetoed = 0
        for k, q0 in enumerate(seed_list):
            q, ep, er, it = self._solve_from(T_root_target, fid, np.clip(q0, self.lower, self.upper))
            total_it += it
            if ep < IK_POSITION_TOLERANCE_M and er < IK_ROTATION_TOLERANCE_RAD:
                q = self._unwrap_towards(q, ref)
                if accept is not None and not accept(q):
                    vetoed += 1
                    continue
                solutions.append(q)
                if k == 0 and float(np.linalg.norm(q - ref)) < IK_NEAR_ENOUGH_RAD:
                    break
                if len(solutions) >= max_solutions:
                    break
            elif ep + er < sum(best):
                best = (ep, er)
        if not solutions:
            reason = f"{vetoed} solutions vetoed by the acceptance check" if vetoed else "no seed converged"
            raise UnreachableError(_describe(T_base_target), position_error_m=best[0] if np.isfinite(best[0]) else 0.0,
                                   rotation_error_rad=best[1] if np.isfinite(best[1]) else 0.0,
                                   seeds=len(seed_list), reason=reason)
        q_best = min(solutions, key=lambda s: float(np.linalg.norm(s - ref)))
        T = self.fk(q_best, frame)
        ep, er = T.distance(T_base_target)
        return IKResult(q_best, ep, er, total_it, k + 1, time.perf_counter() - t0)

    def _unwrap_towards(self, q: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """Equivalent joint angles (±2π) nearest to ``ref`` that stay within the limits."""
        out = q.copy()
        for j in range(self.nq):
            for cand in (q[j] - 2 * np.pi, q[j] + 2 * np.pi):
                if self.lower[j] <= cand <= self.upper[j] and abs(cand - ref[j]) < abs(out[j] - ref[j]):
                    out[j] = cand
        return out


def _describe(T: Transform) -> str:
    p = np.round(T.translation, 3).tolist()
    return f"{T.name} at {p} m"
