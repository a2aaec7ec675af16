"""The digital twin: the MuJoCo cell with its arm servos, gripper, wrist camera and object.

Frames: every pose is expressed in ``base`` (= MuJoCo world). Time is simulated seconds since the last reset.
The twin owns the physics; the device classes in :mod:`roboseg.sim.devices` expose it through the Arm,
Gripper and Camera interfaces.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from roboseg.camera.intrinsics import CameraIntrinsics
from roboseg.errors import SimulationError
from roboseg.geometry.transforms import Transform
from roboseg.objects.spec import ObjectSpec
from roboseg.robot.config import RobotConfig
from roboseg.sim.config import CameraConfig, SimConfig
from roboseg.sim.scene import GRIPPER_CLOSE_OVERTRAVEL_M, GRIPPER_MAX_OPENING_M, SceneModel, build_scene

log = logging.getLogger(__name__)

# A gripper whose fingers move slower than this (m/s) is considered at rest.
GRIPPER_REST_SPEED_MPS = 2e-3
# The closing force counts as at its limit above this fraction of it.
GRIPPER_FORCE_LIMITED_FRACTION = 0.98
# Velocity (m/s, rad/s) above which the object counts as still moving while settling.
SETTLED_LINEAR_SPEED_MPS = 2e-3
SETTLED_ANGULAR_SPEED_RAD_S = 2e-2
# qpos/qvel beyond these magnitudes mean the integration diverged.
DIVERGED_QVEL = 1e3


def _pose_from_mj(pos, xmat, parent: str, child: str) -> Transform:
    return Transform.from_rt(np.asarray(xmat).reshape(3, 3), np.asarray(pos), parent, child)


class DigitalTwin:
    """MuJoCo cell: UR5 with position servos, parallel gripper, wrist camera and one part-labelled object.

    ``obj`` may be None (an empty table). ``T_base_obj`` places the object frame (footprint centre on the
    table); it defaults to the identity placement at the base origin, so pass one (see
    ``roboseg.objects.random_placement``).
    """

    def __init__(self, sim: SimConfig | None = None, robot: RobotConfig | None = None, obj: ObjectSpec | None = None,
                 T_base_obj: Transform | None = None, *, camera: CameraConfig | None = None,
                 settle: bool = True):
        import mujoco

        self._mj = mujoco
        self.sim_cfg = sim or SimConfig()
        self.robot_cfg = robot or RobotConfig()
        self.camera_cfg = camera or CameraConfig()
        self.object_spec = obj
        self.intrinsics_full: CameraIntrinsics = self.camera_cfg.intrinsics.to_intrinsics()
        _check_renderable(self.intrinsics_full)
        self.intrinsics: CameraIntrinsics = (self.intrinsics_full if self.sim_cfg.render_scale == 1.0
                                             else self.intrinsics_full.scaled(self.sim_cfg.render_scale))
        self._T_base_obj0 = T_base_obj if T_base_obj is not None else Transform.identity("base", "obj")
        if obj is not None and T_base_obj is None:
            log.warning("no placement given for %r: it is put at the base origin", obj.name)
        self.scene: SceneModel = build_scene(self.sim_cfg, self.robot_cfg, self.intrinsics, obj, self._T_base_obj0)
        self.model = self.scene.model
        self.data = mujoco.MjData(self.model)
        self._renderer = None
        self._gripper_target = GRIPPER_MAX_OPENING_M
        self._gripper_ref = GRIPPER_MAX_OPENING_M
        self._gripper_speed = self.sim_cfg.gripper_speed_mps
        self.reset(settle=settle)

    # --- lifecycle --------------------------------------------------------------------------------------
    def reset(self, T_base_obj: Transform | None = None, q=None, *, gripper_width_m: float = GRIPPER_MAX_OPENING_M,
              settle: bool = True) -> None:
        """Back to time 0: arm at ``q`` (default home), gripper at ``gripper_width_m``, object at ``T_base_obj``
        (default: the placement given at construction), then let the object settle for ``sim.settle_time_s``."""
        mj = self._mj
        mj.mj_resetData(self.model, self.data)
        q = np.asarray(self.robot_cfg.home_q if q is None else q, dtype=np.float64)
        self._write_arm(q)
        self.data.qvel[:] = 0.0
        self._arm_target = q.copy()
        self._apply_arm_ctrl(q, np.zeros(6))
        w = float(np.clip(gripper_width_m, 0.0, GRIPPER_MAX_OPENING_M))
        la, ra = self.scene.finger_qpos_adr
        self.data.qpos[la] = self.data.qpos[ra] = w / 2.0
        self._gripper_target = self._gripper_ref = w
        self._gripper_speed = self.sim_cfg.gripper_speed_mps
        self.data.ctrl[self.scene.gripper_actuator] = w
        self.model.actuator_forcerange[self.scene.gripper_actuator] = (-self.sim_cfg.gripper_force_n,
                                                                       self.sim_cfg.gripper_force_n)
        if self.object_spec is not None:
            T = (T_base_obj if T_base_obj is not None else self._T_base_obj0)
            self.set_object_pose(T)
        mj.mj_forward(self.model, self.data)
        if settle and self.object_spec is not None and self.sim_cfg.settle_time_s > 0:
            self.step(self.sim_cfg.settle_time_s)
            self.data.time = 0.0

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # --- time -------------------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Simulated time (s) since the last reset."""
        return float(self.data.time)

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    @property
    def control_period(self) -> float:
        return self.sim_cfg.control_period_s

    def step(self, seconds: float) -> None:
        """Advance physics by ``seconds`` (rounded to whole timesteps, at least one)."""
        n = max(1, int(round(seconds / self.timestep)))
        self.step_n(n)

    def step_n(self, n: int) -> None:
        mj = self._mj
        dt = self.timestep
        for _ in range(n):
            self._advance_gripper_ref(dt)
            mj.mj_step(self.model, self.data)
        if not np.all(np.isfinite(self.data.qacc)) or np.max(np.abs(self.data.qvel)) > DIVERGED_QVEL:
            raise SimulationError(f"physics diverged at t={self.time:.3f} s (max |qvel| "
                                  f"{np.max(np.abs(self.data.qvel)):.3g}); lower sim.timestep_s or the servo gains")

    def step_control(self) -> None:
        """Advance one arm control period (``sim.control_substeps`` physics steps)."""
        self.step_n(self.sim_cfg.control_substeps)

    # --- arm ----------------------------------------------------------------------------------------------
    def _write_arm(self, q: np.ndarray) -> None:
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise ValueError(f"expected 6 finite joint angles (rad), got {q!r}")
        self.data.qpos[self.scene.arm_qpos_adr] = q

    def _apply_arm_ctrl(self, q: np.ndarray, qd: np.ndarray) -> None:
        # Velocity feed-forward through the position servo: kp (q_ref + kv/kp qd_ref - q) - kv qd
        # = kp (q_ref - q) + kv (qd_ref - qd), i.e. PD tracking of the reference velocity.
        kp = np.asarray(self.sim_cfg.arm_kp)
        self.data.ctrl[self.scene.arm_actuators] = q + self.scene.arm_kv / kp * qd

    def set_arm_targets(self, q, qd=None, qdd=None) -> None:
        """Servo set-points: joint angles ``q`` (6,) rad, optional reference velocities ``qd`` (6,) rad/s and
        accelerations ``qdd`` (6,) rad/s^2. The acceleration enters as an inertia feed-forward torque M(q) qdd
        (as a real arm controller's model-based feed-forward), so the servo error does not have to produce it."""
        q = np.asarray(q, dtype=np.float64).reshape(-1)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise ValueError(f"expected 6 finite joint targets (rad), got {q.tolist()}")
        qd = np.zeros(6) if qd is None else np.asarray(qd, dtype=np.float64).reshape(6)
        self._arm_target = q.copy()
        self._apply_arm_ctrl(q, qd)
        ff = np.zeros(self.model.nv)
        if qdd is not None:
            acc = np.zeros(self.model.nv)
            acc[self.scene.arm_dof_adr] = np.asarray(qdd, dtype=np.float64).reshape(6)
            self._mj.mj_mulM(self.model, self.data, ff, acc)
        self.data.qfrc_applied[self.scene.arm_dof_adr] = ff[self.scene.arm_dof_adr]

    def set_arm_state(self, q) -> None:
        """Teleport the arm to ``q`` (rad) at rest and hold it there (tests, resets)."""
        q = np.asarray(q, dtype=np.float64).reshape(-1)
        self._write_arm(q)
        self.data.qvel[self.scene.arm_dof_adr] = 0.0
        self.set_arm_targets(q)
        self._mj.mj_forward(self.model, self.data)

    def joint_positions(self) -> np.ndarray:
        """True joint angles (6,) rad (no encoder noise: see ``SimArm`` for the readings)."""
        return self.data.qpos[self.scene.arm_qpos_adr].copy()

    def joint_velocities(self) -> np.ndarray:
        return self.data.qvel[self.scene.arm_dof_adr].copy()

    @property
    def arm_target(self) -> np.ndarray:
        return self._arm_target.copy()

    # --- gripper ------------------------------------------------------------------------------------------
    def set_gripper(self, width_m: float, *, speed_mps: float | None = None, force_n: float | None = None) -> None:
        """Command the finger opening (m, 0-0.085) at ``speed_mps``; closing force is limited to ``force_n`` (N)."""
        if not math.isfinite(width_m):
            raise ValueError(f"gripper width must be finite, got {width_m}")
        self._gripper_target = float(np.clip(width_m, 0.0, GRIPPER_MAX_OPENING_M))
        speed = self.sim_cfg.gripper_speed_mps if speed_mps is None else float(speed_mps)
        if speed <= 0:
            raise ValueError(f"gripper speed must be positive, got {speed} m/s")
        self._gripper_speed = speed
        force = self.sim_cfg.gripper_force_n if force_n is None else float(force_n)
        if force <= 0:
            raise ValueError(f"gripper force must be positive, got {force} N")
        self.model.actuator_forcerange[self.scene.gripper_actuator] = (-force, force)
        # start the reference ramp from where the fingers are, so a stalled grip releases at once
        self._gripper_ref = self.gripper_width()

    def _gripper_goal(self) -> float:
        # A full close drives the reference past zero so that even a thin object is squeezed with the force
        # limit, as a real gripper's "close" does; the finger joint limits stop the fingers at zero opening.
        return -GRIPPER_CLOSE_OVERTRAVEL_M if self._gripper_target <= 0.0 else self._gripper_target

    def _advance_gripper_ref(self, dt: float) -> None:
        goal = self._gripper_goal()
        err = goal - self._gripper_ref
        stepv = self._gripper_speed * dt
        self._gripper_ref = goal if abs(err) <= stepv else self._gripper_ref + math.copysign(stepv, err)
        self.data.ctrl[self.scene.gripper_actuator] = self._gripper_ref

    def gripper_width(self) -> float:
        """Opening between the pads (m)."""
        la, ra = self.scene.finger_qpos_adr
        return float(self.data.qpos[la] + self.data.qpos[ra])

    def gripper_speed(self) -> float:
        ld, rd = self.scene.finger_dof_adr
        return float(abs(self.data.qvel[ld] + self.data.qvel[rd]))

    @property
    def gripper_target(self) -> float:
        return self._gripper_target

    def gripper_reference_done(self) -> bool:
        return self._gripper_ref == self._gripper_goal()

    def gripper_force(self) -> float:
        """Closing force the width servo applies (N, positive = squeezing)."""
        return float(-self.data.actuator_force[self.scene.gripper_actuator])

    def gripper_force_limited(self) -> bool:
        """True while the fingers squeeze with the commanded force limit (stalled on an object or the end stop)."""
        limit = float(self.model.actuator_forcerange[self.scene.gripper_actuator][1])
        return self.gripper_force() >= GRIPPER_FORCE_LIMITED_FRACTION * limit

    def pad_contacts(self) -> dict[str, list[int]]:
        """Object part indices each finger (pad or finger link) touches now: ``{"left": [...], "right": [...]}``."""
        out = {"left": set(), "right": set()}
        part = self.scene.geom_part
        for c in self.data.contact[: self.data.ncon]:
            g1, g2 = int(c.geom1), int(c.geom2)
            for a, b in ((g1, g2), (g2, g1)):
                if part[b] < 0:
                    continue
                if a in self.scene.left_finger_geoms:
                    out["left"].add(int(part[b]))
                elif a in self.scene.right_finger_geoms:
                    out["right"].add(int(part[b]))
        return {k: sorted(v) for k, v in out.items()}

    # --- object ------------------------------------------------------------------------------------------
    def set_object_pose(self, T_base_obj: Transform) -> None:
        """Teleport the object (at rest) to ``T_base_obj``."""
        if self.object_spec is None:
            raise SimulationError("this twin has no object")
        if T_base_obj.parent not in ("base", "?"):
            raise ValueError(f"object poses are T_base_obj, got {T_base_obj.name}")
        adr, dof = self.scene.object_qpos_adr, self.scene.object_dof_adr
        self.data.qpos[adr:adr + 3] = T_base_obj.translation
        self.data.qpos[adr + 3:adr + 7] = T_base_obj.quat_wxyz()
        self.data.qvel[dof:dof + 6] = 0.0
        self._mj.mj_forward(self.model, self.data)

    def object_pose(self) -> Transform:
        """``T_base_obj``: the object's frame (footprint centre of its description) in the base frame."""
        if self.object_spec is None:
            raise SimulationError("this twin has no object")
        adr = self.scene.object_qpos_adr
        q = self.data.qpos
        return Transform.from_xyz_quat(q[adr:adr + 3], q[adr + 3:adr + 7], "base", "obj")

    def object_speed(self) -> tuple[float, float]:
        """(linear m/s, angular rad/s) speed of the object."""
        dof = self.scene.object_dof_adr
        v = self.data.qvel[dof:dof + 6]
        return float(np.linalg.norm(v[:3])), float(np.linalg.norm(v[3:]))

    # --- poses --------------------------------------------------------------------------------------------
    def flange_pose(self) -> Transform:
        """``T_base_tool0`` from the simulator's own kinematics."""
        b = self.scene.flange_body
        return _pose_from_mj(self.data.xpos[b], self.data.xmat[b], "base", "tool0")

    def tcp_pose(self) -> Transform:
        """``T_base_tcp``: the point between the fingertips (true pose)."""
        s = self.scene.tcp_site
        return _pose_from_mj(self.data.site_xpos[s], self.data.site_xmat[s], "base", "tcp")

    def camera_pose_true(self) -> Transform:
        """``T_base_cam`` of the simulated camera in the optical convention (x right, y down, z forward)."""
        c = self.scene.camera_id
        R_mj = self.data.cam_xmat[c].reshape(3, 3)
        return Transform.from_rt(R_mj @ np.diag([1.0, -1.0, -1.0]), self.data.cam_xpos[c], "base", "cam")

    # --- rendering ------------------------------------------------------------------------------------------
    @property
    def renderer(self):
        """The twin's one offscreen renderer (created on first use)."""
        if self._renderer is None:
            from roboseg.sim.render import TwinRenderer

            self._renderer = TwinRenderer(self)
        return self._renderer

    def render(self):
        """Colour, exact depth and part labels of the wrist camera now (see :class:`~roboseg.sim.render.RenderOutput`)."""
        return self.renderer.render()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown may have torn down GL already
            pass


def _check_renderable(intr: CameraIntrinsics) -> None:
    """MuJoCo renders a centred pinhole with square pixels; refuse intrinsics it cannot reproduce."""
    from roboseg.errors import ConfigError

    if abs(intr.fx - intr.fy) > 1e-6 * intr.fx:
        raise ConfigError(f"the simulated camera needs square pixels (fx == fy), got fx={intr.fx}, fy={intr.fy}",
                          source="camera.intrinsics")
    if abs(intr.cx - (intr.width - 1) / 2.0) > 1e-3 or abs(intr.cy - (intr.height - 1) / 2.0) > 1e-3:
        raise ConfigError(f"the simulated camera needs a centred principal point (cx={(intr.width - 1) / 2}, "
                          f"cy={(intr.height - 1) / 2}), got cx={intr.cx}, cy={intr.cy}", source="camera.intrinsics")
