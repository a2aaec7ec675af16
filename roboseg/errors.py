"""One exception root for RoboSeg, with context-rich subclasses.

Every error says what was wrong and, where it can, what to do about it. Bugs are not wrapped: they raise
as ordinary Python exceptions.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence


class RoboSegError(Exception):
    """Root of every error RoboSeg raises on purpose (bad input, world failures, missing SDKs)."""


class ConfigError(RoboSegError):
    """An invalid configuration value or file."""

    def __init__(self, message: str, *, source: str | None = None):
        self.source = source
        super().__init__(f"{source}: {message}" if source else message)


class UnknownNameError(RoboSegError, KeyError):
    """A name that is not among the valid ones (object, part, frame, backend ...)."""

    kind = "name"

    def __init__(self, name: str, valid_names: Iterable[str]):
        self.name = name
        self.valid_names = sorted(valid_names)
        super().__init__(name)

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return f"unknown {self.kind} {self.name!r}; valid: {', '.join(self.valid_names) or '(none)'}"


class UnknownObjectError(UnknownNameError):
    kind = "object"

    def __str__(self) -> str:
        return super().__str__() + " (see `roboseg sim objects`, or load your own with --object-file PATH)"


class UnknownBackendError(UnknownNameError):
    kind = "backend"


class FrameNotFound(UnknownNameError):
    kind = "frame"


class FrameMismatchError(RoboSegError):
    """Composing transforms whose frames do not chain (T_a_b @ T_c_d with b != c)."""

    def __init__(self, left: str, right: str):
        self.left, self.right = left, right
        super().__init__(f"cannot compose {left} with {right}: inner frames differ")


class MeshLoadError(RoboSegError):
    """A mesh file that cannot be read or has no usable parts."""

    def __init__(self, path: str, reason: str):
        self.path, self.reason = path, reason
        super().__init__(f"cannot load mesh {path!r}: {reason}")


class MissingDependencyError(RoboSegError, ImportError):
    """An optional SDK or package that a chosen backend needs is not installed."""

    def __init__(self, package: str, *, backend: str, install: str):
        self.package, self.backend, self.install = package, backend, install
        super().__init__(f"backend {backend!r} needs {package!r}, which is not installed; install it with: {install}")


class UnreachableError(RoboSegError):
    """IK found no joint configuration reaching a pose."""

    def __init__(self, target: str, *, position_error_m: float, rotation_error_rad: float, seeds: int,
                 reason: str = ""):
        self.target = target
        self.position_error_m = position_error_m
        self.rotation_error_rad = rotation_error_rad
        self.seeds = seeds
        self.reason = reason
        msg = (f"pose {target} unreachable: best of {seeds} IK seeds left "
               f"{position_error_m * 1e3:.1f} mm / {rotation_error_rad:.3f} rad error")
        if reason:
            msg += f" ({reason})"
        super().__init__(msg)


class ViewpointPlanningError(RoboSegError):
    """No usable scan trajectory could be built from the requested viewpoints."""


class TrajectoryError(RoboSegError):
    """Ruckig could not compute a trajectory, or a trajectory violates its limits."""


class SimulationError(RoboSegError):
    """The digital twin could not be built or stepped (MuJoCo compile error, unstable scene, no GL)."""


class RecordingError(RoboSegError):
    """A recorded scan folder that is missing files or is inconsistent."""

    def __init__(self, path: str, reason: str):
        self.path, self.reason = path, reason
        super().__init__(f"recording {path!r}: {reason}")


class DeviceError(RoboSegError):
    """A device (arm, gripper, camera) that is unreachable, disconnected or in a fault state."""


# --- mapping (online part-level mapper, metrics) ---------------------------------------------------------------


class MapLoadError(RoboSegError):
    """A map folder (cloud.ply + instances.json) that is missing files or is inconsistent."""

    def __init__(self, path: str, reason: str):
        self.path, self.reason = path, reason
        super().__init__(f"map {path!r}: {reason}")


class MapperError(RoboSegError):
    """The mapper service failed: a stream crashed (the message carries its traceback) or it was misused."""
