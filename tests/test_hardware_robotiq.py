"""Robotiq 2F-85 driver against an in-process TCP stand-in that speaks the URCap ASCII protocol (port 63352)."""

from __future__ import annotations

import socket
import socketserver
import threading
import time

import pytest

from roboseg.errors import DeviceError, SafetyViolation
from roboseg.hardware.robotiq import RobotiqGripper
from roboseg.motion.safety import SafetyConfig, SafetyLimits

# The stand-in's finger motion: position units (0-255) per second at full speed (SPE 255).
FULL_SPEED_POS_PER_S = 2000.0


class GripperStandIn:
    """State machine of a 2F-85 as the URCap socket exposes it. An object blocks the fingers at ``object_pos``."""

    def __init__(self, object_pos: int | None = None):
        self.vars = {"ACT": 0, "GTO": 0, "POS": 0, "PRE": 0, "SPE": 0, "FOR": 0, "ATR": 0, "STA": 0, "OBJ": 3,
                     "FLT": 0}
        self.object_pos = object_pos
        self.commands: list[str] = []
        self._pos = 0.0
        self._t = time.monotonic()
        self._act_at = None
        self.lock = threading.Lock()

    def _advance(self):
        now = time.monotonic()
        dt, self._t = now - self._t, now
        v = self.vars
        if v["ACT"] == 1 and v["STA"] != 3:
            if self._act_at is None:
                self._act_at = now
            v["STA"] = 3 if now - self._act_at > 0.05 else 1
        if v["STA"] != 3 or v["GTO"] != 1:
            return
        target = v["PRE"]
        step = FULL_SPEED_POS_PER_S * max(v["SPE"], 10) / 255.0 * dt
        blocked = (self.object_pos is not None and target > self.object_pos and self._pos >= self.object_pos)
        if blocked:
            v["OBJ"] = 2
        elif abs(target - self._pos) <= step:
            self._pos = float(target)
            v["OBJ"] = 3
        else:
            self._pos += step if target > self._pos else -step
            if self.object_pos is not None and target > self.object_pos:
                self._pos = min(self._pos, self.object_pos)
            v["OBJ"] = 0
        v["POS"] = int(round(self._pos))

    def handle(self, line: str) -> str:
        with self.lock:
            self.commands.append(line)
            self._advance()
            parts = line.split()
            if len(parts) >= 3 and parts[0] == "SET" and len(parts) % 2 == 1:
                pairs = dict(zip(parts[1::2], parts[2::2]))
                for k, val in pairs.items():
                    if k not in ("ACT", "GTO", "POS", "SPE", "FOR", "ATR"):
                        return "?"
                    n = int(val)
                    if k == "POS":
                        self.vars["PRE"] = n
                        self.vars["OBJ"] = 0
                    else:
                        self.vars[k] = n
                    if k == "ACT" and n == 0:
                        self.vars["STA"], self._act_at = 0, None
                return "ack"
            if len(parts) == 2 and parts[0] == "GET" and parts[1] in self.vars:
                return f"{parts[1]} {self.vars[parts[1]]}"
            return "?"


@pytest.fixture
def standin():
    def make(object_pos=None):
        state = GripperStandIn(object_pos)

        class Handler(socketserver.StreamRequestHandler):
            def handle(self):
                for raw in self.rfile:
                    self.wfile.write((state.handle(raw.decode("ascii").strip()) + "\n").encode("ascii"))

        server = socketserver.ThreadingTCPServer(("127.0.0.1", 0), Handler)
        server.daemon_threads = True
        threading.Thread(target=server.serve_forever, daemon=True).start()
        servers.append(server)
        return state, server.server_address[1]

    servers = []
    yield make
    for s in servers:
        s.shutdown()
        s.server_close()


def test_activate_open_close_without_object(standin):
    state, port = standin()
    with RobotiqGripper("127.0.0.1", port) as g:
        assert state.vars["STA"] == 3 and "SET ACT 1 GTO 1" in state.commands
        st = g.move(0.085, speed_mps=0.15, force_n=20)
        assert st.width_m == pytest.approx(0.085, abs=1e-3) and not st.object_detected
        st = g.move(0.0, speed_mps=0.15, force_n=235)
        assert st.width_m == pytest.approx(0.0, abs=1e-3) and not st.object_detected
        # speed / force mapped onto 0-255 over 20-150 mm/s and 20-235 N
        assert "SET POS 255 SPE 255 FOR 255 GTO 1" in state.commands


def test_close_on_object_reports_detection_and_width(standin):
    state, port = standin(object_pos=150)
    with RobotiqGripper("127.0.0.1", port) as g:
        g.move(0.085)
        st = g.move(0.0, speed_mps=0.1, force_n=60)
    assert st.object_detected
    assert st.width_m == pytest.approx(0.085 * (255 - 150) / 255, abs=1e-3)
    set_cmd = [c for c in state.commands if c.startswith("SET POS 255")][-1]
    assert set_cmd == f"SET POS 255 SPE {round((0.1 - 0.02) / 0.13 * 255)} FOR {round((60 - 20) / 215 * 255)} GTO 1"


def test_width_position_mapping_with_calibrated_end_stops(standin):
    _state, port = standin()
    g = RobotiqGripper("127.0.0.1", port, open_position=3, closed_position=230, activate=False)
    assert g.width_to_position(0.085) == 3 and g.width_to_position(0.0) == 230
    assert g.position_to_width(g.width_to_position(0.04)) == pytest.approx(0.04, abs=0.085 / 227)


def test_force_limit_is_enforced_before_sending(standin):
    state, port = standin()
    limits = SafetyLimits(SafetyConfig(max_gripper_force_n=80.0))
    with RobotiqGripper("127.0.0.1", port, safety=limits) as g:
        n = len(state.commands)
        with pytest.raises(SafetyViolation, match="gripper_force") as exc:
            g.move(0.0, force_n=120.0)
        assert exc.value.value == 120.0 and exc.value.bound == 80.0
        assert len(state.commands) == n  # nothing sent


def test_unreachable_socket_and_fault_are_clear_errors(standin):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        free_port = s.getsockname()[1]
    with pytest.raises(DeviceError, match="URCap socket"):
        RobotiqGripper("127.0.0.1", free_port, timeout_s=0.5).connect()
    state, port = standin()
    with RobotiqGripper("127.0.0.1", port) as g:
        state.vars["FLT"] = 7
        with pytest.raises(DeviceError, match="fault 7"):
            g.move(0.04)
