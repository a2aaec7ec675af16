"""UR5 (CB3 / e-Series) over ur_rtde: joint state, streamed servoJ execution, stops, reconnect.

The trajectory is resampled at the controller period (``getStepTime()``: 0.008 s on a CB3, 0.002 s on an
e-Series) and streamed with ``servoJ`` inside ``initPeriod`` / ``waitPeriod``. Every cycle the loop checks

- the stop flag (``stop()``, a Ctrl-C through :class:`roboseg.motion.safety.InterruptGuard`): ``stopJ`` and return
  False, within one cycle;
- the controller's safety state (protective stop, emergency stop): ``servoStop`` and raise SafetyStop;
- the connection: a lost RTDE connection is reconnected (``reconnect()``) before the next set-point, else the
  motion ends with DeviceError.

Before the first set-point the whole resampled trajectory goes through :class:`SafetyLimits` (when given): a
violation raises SafetyViolation and nothing is sent. ``rtde_control`` / ``rtde_receive`` are imported only in
``connect()``; tests inject interface objects through ``control_factory`` / ``receive_factory``.
"""

from __future__ import annotations

import logging

import numpy as np

from roboseg.errors import DeviceError, MissingDependencyError, SafetyStop, SafetyViolation
from roboseg.interfaces.arm import Arm, JointTrajectory
from roboseg.motion.safety import SafetyLimits, StopFlag

log = logging.getLogger(__name__)

CB3_PERIOD_S = 0.008
E_SERIES_PERIOD_S = 0.002
# servoJ smoothing: lookahead in [0.03, 0.2] s, proportional gain in [100, 2000].
DEFAULT_LOOKAHEAD_S = 0.1
DEFAULT_GAIN = 300.0
# Deceleration (rad/s^2) of stopJ / servoStop.
STOP_DECELERATION_RAD_S2 = 2.0
RECONNECT_ATTEMPTS = 3
# UR safety modes (RTDE safety_mode): anything but NORMAL / REDUCED stops motion.
SAFETY_MODE_NAMES = {1: "normal", 2: "reduced", 3: "protective stop", 4: "recovery", 5: "safeguard stop",
                     6: "system emergency stop", 7: "robot emergency stop", 8: "violation", 9: "fault",
                     10: "validate joint id", 11: "undefined", 12: "automatic mode safeguard stop",
                     13: "system three-position enabling stop"}
SAFETY_MODES_OK = (1, 2)


def resample(traj: JointTrajectory, period_s: float) -> JointTrajectory:
    """The trajectory at the controller period (linear interpolation), ending exactly at its last sample."""
    t_end = float(traj.times[-1] - traj.times[0])
    n = max(1, int(np.ceil(t_end / period_s - 1e-9)))
    t = np.minimum(np.arange(n + 1) * period_s, t_end)
    pos = np.column_stack([np.interp(t + traj.times[0], traj.times, traj.positions[:, j]) for j in range(6)])
    vel = None
    if traj.velocities is not None:
        vel = np.column_stack([np.interp(t + traj.times[0], traj.times, traj.velocities[:, j]) for j in range(6)])
    return JointTrajectory(t, pos, vel)


class URRtdeArm(Arm):
    """A UR arm through ``RTDEControlInterface`` / ``RTDEReceiveInterface``."""

    backend = "ur_rtde"
    name = "arm"

    def __init__(self, host: str, *, safety: SafetyLimits | None = None, frequency_hz: float = -1.0,
                 lookahead_time_s: float = DEFAULT_LOOKAHEAD_S, gain: float = DEFAULT_GAIN,
                 stop_deceleration_rad_s2: float = STOP_DECELERATION_RAD_S2, stop_flag: StopFlag | None = None,
                 control_factory=None, receive_factory=None, reconnect_attempts: int = RECONNECT_ATTEMPTS):
        if not 0.03 <= lookahead_time_s <= 0.2:
            raise ValueError(f"servoJ lookahead must be within [0.03, 0.2] s, got {lookahead_time_s}")
        if not 100 <= gain <= 2000:
            raise ValueError(f"servoJ gain must be within [100, 2000], got {gain}")
        self.host = host
        self.safety = safety
        self.frequency_hz = frequency_hz
        self.lookahead_time_s = lookahead_time_s
        self.gain = gain
        self.stop_deceleration = stop_deceleration_rad_s2
        self.stop_flag = stop_flag or StopFlag()
        self._control_factory = control_factory
        self._receive_factory = receive_factory
        self.reconnect_attempts = reconnect_attempts
        self.control = None
        self.receive = None
        self.period_s: float | None = None
        self.last_stop_reason = ""

    # --- connection ---------------------------------------------------------------------------------------
    def connect(self) -> None:
        if self.control is not None:
            return
        control_factory, receive_factory = self._control_factory, self._receive_factory
        if control_factory is None or receive_factory is None:
            try:
                import rtde_control
                import rtde_receive
            except ImportError:
                raise MissingDependencyError("ur_rtde", backend="ur_rtde arm", install="pip install ur-rtde") from None
            control_factory = control_factory or rtde_control.RTDEControlInterface
            receive_factory = receive_factory or rtde_receive.RTDEReceiveInterface
        try:
            self.receive = receive_factory(self.host, self.frequency_hz)
            self.control = control_factory(self.host, self.frequency_hz)
        except RuntimeError as exc:
            self.control = self.receive = None
            raise DeviceError(f"cannot connect to the UR controller at {self.host}: {exc} (is the robot on, in "
                              "remote control, and reachable on the network?)") from None
        step = float(self.control.getStepTime()) if hasattr(self.control, "getStepTime") else 0.0
        self.period_s = step if step > 0 else (1.0 / self.frequency_hz if self.frequency_hz > 0 else CB3_PERIOD_S)
        kind = "e-Series" if self.period_s <= E_SERIES_PERIOD_S + 1e-6 else "CB3"
        log.info("UR arm at %s connected (%s, control period %.1f ms)", self.host, kind, self.period_s * 1e3)
        self._check_safety()

    def disconnect(self) -> None:
        for iface in (self.control, self.receive):
            if iface is not None:
                try:
                    iface.disconnect()
                except RuntimeError as exc:  # already gone: nothing to close
                    log.debug("disconnect: %s", exc)
        self.control = self.receive = None

    @property
    def is_connected(self) -> bool:
        return self.control is not None and bool(self.control.isConnected()) and bool(self.receive.isConnected())

    def reconnect(self) -> None:
        """Re-open a lost RTDE connection (both interfaces), a few attempts; DeviceError if it stays down."""
        self._require()
        for attempt in range(1, self.reconnect_attempts + 1):
            try:
                if not self.receive.isConnected():
                    self.receive.reconnect()
                if not self.control.isConnected():
                    self.control.reconnect()
            except RuntimeError as exc:
                log.warning("reconnect attempt %d to %s failed: %s", attempt, self.host, exc)
            if self.control.isConnected() and self.receive.isConnected():
                log.info("reconnected to the UR controller at %s", self.host)
                return
        raise DeviceError(f"lost the RTDE connection to {self.host} and {self.reconnect_attempts} reconnect "
                          "attempts failed")

    def _require(self) -> None:
        if self.control is None:
            raise DeviceError("UR arm is not connected; call connect() or use it in a `with` block")

    # --- state ----------------------------------------------------------------------------------------------
    def joint_positions(self) -> np.ndarray:
        self._require()
        return np.asarray(self.receive.getActualQ(), dtype=np.float64)

    def time(self) -> float:
        self._require()
        return float(self.receive.getTimestamp())

    def safety_mode(self) -> int:
        self._require()
        return int(self.receive.getSafetyMode())

    def _check_safety(self) -> None:
        """Raise SafetyStop when the controller is in a protective or emergency stop (or another stop mode)."""
        if self.receive.isEmergencyStopped():
            raise SafetyStop(f"UR at {self.host} is emergency-stopped: release the e-stop and restart the arm")
        if self.receive.isProtectiveStopped():
            raise SafetyStop(f"UR at {self.host} is in a protective stop: clear the cause, then unlock it on the "
                             "teach pendant")
        mode = int(self.receive.getSafetyMode())
        if mode not in SAFETY_MODES_OK:
            raise SafetyStop(f"UR at {self.host} is in safety mode {mode} "
                             f"({SAFETY_MODE_NAMES.get(mode, 'unknown')}); motion is not possible")

    # --- motion -------------------------------------------------------------------------------------------
    def stop(self) -> None:
        """Request a stop: the control loop calls stopJ at its next cycle. Safe from a signal handler. The stop
        latches until ``clear_stop()``: one that arrives between trajectories holds the next one back."""
        self.stop_flag.set()

    def clear_stop(self) -> None:
        """Re-arm after a stop (an operator decision, never automatic)."""
        self.stop_flag.clear()

    def execute(self, trajectory: JointTrajectory, *, on_step=None) -> bool:
        self._require()
        if self.stop_flag.is_set():
            self.last_stop_reason = self.stop_flag.reason
            log.warning("UR motion refused: a stop is latched (%s); clear_stop() re-arms", self.stop_flag.reason)
            return False
        self._check_safety()
        traj = resample(trajectory, self.period_s)
        if self.safety is not None:
            self.safety.check_trajectory(traj, q_measured=self.joint_positions())  # raises before anything is sent
        ctl = self.control
        q_prev = traj.positions[0]
        for k, q in enumerate(traj.positions):
            t_cycle = ctl.initPeriod()
            if self.stop_flag.is_set():
                ctl.stopJ(self.stop_deceleration)
                self.last_stop_reason = self.stop_flag.reason
                log.warning("UR motion stopped at sample %d of %d (%s)", k, len(traj.positions), self.stop_flag.reason)
                return False
            try:
                self._check_safety()
            except SafetyStop as exc:
                ctl.servoStop(self.stop_deceleration)
                self.last_stop_reason = str(exc)
                raise
            if not (ctl.isConnected() and self.receive.isConnected()):
                self.reconnect()
            if self.safety is not None and k:
                try:
                    self.safety.check_step(q_prev, q, self.period_s, k)
                except SafetyViolation:
                    ctl.servoStop(self.stop_deceleration)
                    raise
            ctl.servoJ(q.tolist(), 0.0, 0.0, self.period_s, self.lookahead_time_s, self.gain)
            q_prev = q
            if on_step is not None:
                on_step(float(traj.times[k]))
            ctl.waitPeriod(t_cycle)
        ctl.servoStop(self.stop_deceleration)
        return True
