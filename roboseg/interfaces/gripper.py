"""Parallel-jaw gripper interface. Widths in metres (0 = closed), speeds m/s, forces N."""

from __future__ import annotations

import abc
from dataclasses import dataclass

from roboseg.interfaces.device import Device


@dataclass
class GripperState:
    width_m: float
    object_detected: bool
    moving: bool


class Gripper(Device):
    name = "gripper"
    max_width_m: float = 0.085

    @abc.abstractmethod
    def move(self, width_m: float, *, speed_mps: float = 0.05, force_n: float = 40.0, wait: bool = True) -> GripperState:
        """Move the fingers to ``width_m``; when closing on an object, stop at ``force_n``."""

    def open(self, **kw) -> GripperState:
        return self.move(self.max_width_m, **kw)

    def close(self, **kw) -> GripperState:
        return self.move(0.0, **kw)

    @abc.abstractmethod
    def state(self) -> GripperState: ...
