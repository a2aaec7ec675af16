"""Arm interface: joint state and execution of time-parametrised joint trajectories."""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np

from roboseg.interfaces.device import Device


@dataclass
class JointTrajectory:
    """Joint positions sampled at a fixed period.

    times: (T,) s from the start; positions: (T, 6) rad; velocities: (T, 6) rad/s (optional).
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray | None = None

    @property
    def duration(self) -> float:
        return float(self.times[-1]) if len(self.times) else 0.0

    def sample(self, t: float) -> np.ndarray:
        """Joint positions (rad) at time ``t`` (s), linearly interpolated and clamped to the ends."""
        t = float(np.clip(t, self.times[0], self.times[-1]))
        return np.array([np.interp(t, self.times, self.positions[:, j]) for j in range(self.positions.shape[1])])


class Arm(Device):
    """A 6-DoF arm. Joint angles in rad, velocities in rad/s, times in s."""

    name = "arm"

    @abc.abstractmethod
    def joint_positions(self) -> np.ndarray:
        """Current measured joint angles (6,) rad."""

    @abc.abstractmethod
    def time(self) -> float:
        """The arm's clock (s): simulated time in the twin, the controller's timestamp on hardware."""

    @abc.abstractmethod
    def execute(self, trajectory: JointTrajectory, *, on_step=None) -> bool:
        """Follow a trajectory to its end (blocking). ``on_step(t)`` is called every control cycle.

        Returns False when stopped early (``stop()`` was called or a safety stop happened).
        """

    @abc.abstractmethod
    def stop(self) -> None:
        """Decelerate and stop as fast as allowed (safe to call from another thread or a signal handler)."""
