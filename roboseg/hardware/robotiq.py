"""Robotiq 2F-85 through the Robotiq Grippers URCap's ASCII socket (port 63352 on the UR controller).

Protocol (one command per line, ASCII):

- ``SET <VAR> <value> [<VAR> <value> ...]`` -> ``ack``; variables ACT (activate), GTO (go to), POS (position
  request 0 = open .. 255 = closed), SPE (speed 0-255), FOR (force 0-255), ATR (auto-release);
- ``GET <VAR>`` -> ``<VAR> <value>``; read-only ones: STA (0 reset, 1 activating, 3 active), PRE (echo of the
  position request), OBJ (0 moving, 1 stopped on an object while opening, 2 while closing, 3 at the requested
  position: no object), FLT (fault code, 0 = none), POS (current position).

Widths map linearly from POS (``open_position`` .. ``closed_position``, by default the nominal 0 .. 255 of an
85 mm stroke; ``calibrate()`` measures the real end stops). Speed 20-150 mm/s and force 20-235 N map linearly
onto 0-255.
"""

from __future__ import annotations

import logging
import socket
import threading
import time

import numpy as np

from roboseg.errors import DeviceError
from roboseg.interfaces.gripper import Gripper, GripperState
from roboseg.motion.safety import SafetyLimits

log = logging.getLogger(__name__)

DEFAULT_PORT = 63352
STROKE_M = 0.085
SPEED_RANGE_MPS = (0.020, 0.150)
FORCE_RANGE_N = (20.0, 235.0)
STA_ACTIVE = 3
OBJ_MOVING, OBJ_STOPPED_OPENING, OBJ_STOPPED_CLOSING, OBJ_AT_POSITION = 0, 1, 2, 3
POLL_PERIOD_S = 0.01
ACTIVATION_TIMEOUT_S = 5.0
# Beyond stroke / speed, how long a blocking move may take (s) before it is a fault.
MOVE_TIMEOUT_MARGIN_S = 2.0


def _scale(value: float, lo: float, hi: float) -> int:
    return int(round(np.clip((value - lo) / (hi - lo), 0.0, 1.0) * 255))


class RobotiqGripper(Gripper):
    """A Robotiq 2F-85 (or 2F-140 with ``stroke_m``) over the URCap socket."""

    backend = "robotiq_urcap"
    name = "gripper"

    def __init__(self, host: str, port: int = DEFAULT_PORT, *, safety: SafetyLimits | None = None,
                 timeout_s: float = 2.0, stroke_m: float = STROKE_M, open_position: int = 0,
                 closed_position: int = 255, activate: bool = True):
        if not 0 <= open_position < closed_position <= 255:
            raise ValueError(f"need 0 <= open_position < closed_position <= 255, got {open_position}, {closed_position}")
        self.host, self.port = host, port
        self.safety = safety
        self.timeout_s = timeout_s
        self.max_width_m = stroke_m
        self.open_position, self.closed_position = open_position, closed_position
        self._activate_on_connect = activate
        self._sock: socket.socket | None = None
        self._buf = b""
        self._lock = threading.Lock()

    # --- connection ---------------------------------------------------------------------------------------
    def connect(self) -> None:
        if self._sock is not None:
            return
        try:
            self._sock = socket.create_connection((self.host, self.port), timeout=self.timeout_s)
        except OSError as exc:
            raise DeviceError(f"cannot reach the Robotiq URCap socket at {self.host}:{self.port}: {exc} (is the "
                              "Robotiq Grippers URCap installed and the gripper powered?)") from None
        self._buf = b""
        log.info("Robotiq gripper at %s:%d connected", self.host, self.port)
        if self._activate_on_connect and self._get("STA") != STA_ACTIVE:
            self.activate()

    def disconnect(self) -> None:
        if self._sock is not None:
            try:
                self._sock.close()
            finally:
                self._sock = None

    @property
    def is_connected(self) -> bool:
        return self._sock is not None

    # --- protocol -------------------------------------------------------------------------------------------
    def _command(self, line: str) -> str:
        if self._sock is None:
            raise DeviceError("Robotiq gripper is not connected; call connect() or use it in a `with` block")
        with self._lock:
            try:
                self._sock.sendall((line + "\n").encode("ascii"))
                while b"\n" not in self._buf:
                    chunk = self._sock.recv(1024)
                    if not chunk:
                        raise DeviceError(f"Robotiq socket {self.host}:{self.port} closed the connection")
                    self._buf += chunk
            except socket.timeout:
                raise DeviceError(f"Robotiq gripper did not answer {line!r} within {self.timeout_s} s") from None
            except OSError as exc:
                raise DeviceError(f"Robotiq socket error on {line!r}: {exc}") from None
            reply, self._buf = self._buf.split(b"\n", 1)
        return reply.decode("ascii", errors="replace").strip()

    def _set(self, **values: int) -> None:
        line = "SET " + " ".join(f"{k} {int(v)}" for k, v in values.items())
        reply = self._command(line)
        if reply != "ack":
            raise DeviceError(f"Robotiq gripper refused {line!r} (answer {reply!r})")

    def _get(self, var: str) -> int:
        reply = self._command(f"GET {var}")
        parts = reply.split()
        if len(parts) != 2 or parts[0] != var:
            raise DeviceError(f"unexpected Robotiq answer to GET {var}: {reply!r}")
        try:
            return int(parts[1])
        except ValueError:
            raise DeviceError(f"unexpected Robotiq answer to GET {var}: {reply!r}") from None

    def _check_fault(self) -> None:
        flt = self._get("FLT")
        if flt:
            raise DeviceError(f"Robotiq gripper fault {flt} (see the gripper manual's fault table; reactivate to "
                              "clear a minor fault)")

    # --- activation ------------------------------------------------------------------------------------------
    def activate(self) -> None:
        """Reset and activate (the fingers open and close once if not yet calibrated)."""
        self._set(ACT=0, ATR=0)
        self._set(ACT=1, GTO=1)
        deadline = time.monotonic() + ACTIVATION_TIMEOUT_S
        while self._get("STA") != STA_ACTIVE:
            if time.monotonic() > deadline:
                raise DeviceError(f"Robotiq gripper did not activate within {ACTIVATION_TIMEOUT_S} s")
            time.sleep(POLL_PERIOD_S)
        log.info("Robotiq gripper activated")

    def calibrate(self) -> tuple[int, int]:
        """Measure the real open / closed end-stop positions (moves the fingers fully open and closed)."""
        for target in (0, 255):
            self._goto(target, 255, 0)
            self._wait_motion(target)
        self.closed_position = self._get("POS")
        self._goto(0, 255, 0)
        self._wait_motion(0)
        self.open_position = self._get("POS")
        if self.closed_position <= self.open_position:
            raise DeviceError(f"calibration found closed {self.closed_position} <= open {self.open_position}")
        log.info("Robotiq calibrated: open %d, closed %d", self.open_position, self.closed_position)
        return self.open_position, self.closed_position

    # --- conversions -------------------------------------------------------------------------------------
    def width_to_position(self, width_m: float) -> int:
        frac = float(np.clip(width_m / self.max_width_m, 0.0, 1.0))
        return int(round(self.closed_position - frac * (self.closed_position - self.open_position)))

    def position_to_width(self, pos: int) -> float:
        frac = (self.closed_position - pos) / (self.closed_position - self.open_position)
        return float(np.clip(frac, 0.0, 1.0) * self.max_width_m)

    # --- motion ---------------------------------------------------------------------------------------------
    def _goto(self, pos: int, spe: int, force: int) -> None:
        self._set(POS=pos, SPE=spe, FOR=force, GTO=1)

    def _wait_motion(self, pos: int, timeout_s: float = STROKE_M / SPEED_RANGE_MPS[0] + MOVE_TIMEOUT_MARGIN_S) -> int:
        deadline = time.monotonic() + timeout_s
        while self._get("PRE") != pos:  # the request has not reached the gripper yet
            if time.monotonic() > deadline:
                raise DeviceError(f"Robotiq gripper did not take the position request {pos}")
            time.sleep(POLL_PERIOD_S)
        while (obj := self._get("OBJ")) == OBJ_MOVING:
            if time.monotonic() > deadline:
                self._check_fault()
                raise DeviceError(f"Robotiq gripper still moving after {timeout_s:.1f} s")
            time.sleep(POLL_PERIOD_S)
        return obj

    def move(self, width_m: float, *, speed_mps: float = 0.05, force_n: float = 40.0, wait: bool = True) -> GripperState:
        if self.safety is not None:
            self.safety.check_gripper(width_m, force_n, self.max_width_m)  # raises before anything is sent
        if not 0.0 <= width_m <= self.max_width_m + 1e-9:
            raise ValueError(f"gripper width must be within 0-{self.max_width_m} m, got {width_m}")
        pos = self.width_to_position(width_m)
        spe = _scale(speed_mps, *SPEED_RANGE_MPS)
        force = _scale(force_n, *FORCE_RANGE_N)
        self._goto(pos, spe, force)
        if wait:
            stroke = abs(self.position_to_width(self._get("POS")) - width_m)
            self._wait_motion(pos, stroke / max(speed_mps, SPEED_RANGE_MPS[0]) + MOVE_TIMEOUT_MARGIN_S)
            self._check_fault()
        return self.state()

    def state(self) -> GripperState:
        obj = self._get("OBJ")
        width = self.position_to_width(self._get("POS"))
        return GripperState(width_m=width, object_detected=obj in (OBJ_STOPPED_OPENING, OBJ_STOPPED_CLOSING),
                            moving=obj == OBJ_MOVING and self._get("GTO") == 1)
