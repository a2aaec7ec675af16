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


# --- perception (part discovery, segmenter backends, task resolution) --------------------------------------------


class EndpointError(RoboSegError):
    """An OpenAI-compatible chat endpoint that failed: HTTP error, malformed response, retries exhausted."""

    def __init__(self, url: str, reason: str):
        self.url, self.reason = url, reason
        super().__init__(f"chat endpoint {url}: {reason}")


class EndpointUnavailableError(EndpointError):
    """Nothing answers at the endpoint's address (connection refused, unknown host)."""

    def __init__(self, url: str, reason: str = ""):
        self.url, self.reason = url, reason
        RoboSegError.__init__(self, f"endpoint down at {url}" + (f" ({reason})" if reason else "")
                              + "; start the model server or fix the base_url in the perception config")


class EndpointAuthError(EndpointError):
    """The endpoint rejected the API key (HTTP 401/403). Names the env var the key is read from, never the key."""

    def __init__(self, url: str, status: int, api_key_env: str, key_present: bool):
        self.url, self.status, self.api_key_env = url, status, api_key_env
        what = (f"rejected the API key read from ${api_key_env}" if key_present
                else f"needs an API key, but ${api_key_env} is not set")
        self.reason = f"HTTP {status}: {what}"
        RoboSegError.__init__(self, f"chat endpoint {url}: {self.reason}; export a valid key in ${api_key_env} "
                                    "(or set api_key_env in the perception config)")


class EndpointTimeoutError(EndpointError):
    """The endpoint accepted the request but did not answer within the timeout (s)."""


class DiscoveryError(RoboSegError):
    """Part discovery produced no usable part list (hopeless answers and no fallback)."""


class DiscoveryParseError(DiscoveryError):
    """A discovery answer that cannot be repaired into ``{"object": str, "parts": [str, ...]}``."""

    def __init__(self, reason: str, raw: str = ""):
        self.reason, self.raw = reason, raw
        excerpt = raw if len(raw) <= 120 else raw[:117] + "..."
        super().__init__(f"unusable discovery answer: {reason}" + (f" (answer: {excerpt!r})" if raw else ""))


class ImageLoadError(RoboSegError):
    """An image file that is missing or cannot be decoded."""

    def __init__(self, path: str, reason: str):
        self.path, self.reason = path, reason
        super().__init__(f"cannot read image {path!r}: {reason}")


class ModelLoadError(RoboSegError):
    """Model weights that are missing or cannot be loaded; names where it looked."""


class ResolutionError(RoboSegError):
    """A task that cannot be resolved at all (empty part table, malformed LLM answer)."""


# --- motion and hardware (collision-aware grasp motions, execution, drivers, safety) -----------------------
class MotionPlanningError(RoboSegError):
    """A grasp motion that cannot be planned; says at which stage and why.

    reason: 'unreachable', 'collision', 'joint_limit', 'ik_discontinuity' or 'trajectory'; pairs: colliding
    (body, body) names; sample_index: the failing sample along the segment (None when not applicable).
    """

    REASONS = ("unreachable", "collision", "joint_limit", "ik_discontinuity", "trajectory")

    def __init__(self, stage: str, reason: str, detail: str = "", *, pairs=(), sample_index: int | None = None):
        self.stage, self.reason, self.detail = stage, reason, detail
        self.pairs = [tuple(p) for p in pairs]
        self.sample_index = sample_index
        msg = f"grasp motion failed at {stage}: {reason}"
        if self.pairs:
            msg += " (" + ", ".join(f"{a} with {b}" for a, b in self.pairs) + ")"
        if sample_index is not None:
            msg += f" at sample {sample_index}"
        if detail:
            msg += f": {detail}"
        super().__init__(msg)


class SafetyViolation(RoboSegError):
    """A command that would break a safety limit; nothing was sent.

    limit: which limit ('workspace', 'floor', 'joint_velocity', ...); value / bound in SI units;
    sample_index: the trajectory sample that violates it (None for single commands).
    """

    def __init__(self, limit: str, value: float, bound: float, *, sample_index: int | None = None, detail: str = ""):
        self.limit, self.value, self.bound, self.sample_index = limit, float(value), float(bound), sample_index
        where = f" at sample {sample_index}" if sample_index is not None else ""
        msg = f"safety limit {limit!r} violated{where}: {value:.4g} exceeds {bound:.4g}"
        if detail:
            msg += f" ({detail})"
        super().__init__(msg + "; nothing was sent to the robot")


class SafetyStop(DeviceError):
    """The robot controller is in a protective or emergency stop (or the operator interrupted the motion)."""


# --- grasping (grasp proposals, part indexing, selection) ---------------------------------------------------------
class GraspBackendError(RoboSegError):
    """A grasp proposer backend that cannot run: checkpoint missing, SDK failure."""

    def __init__(self, backend: str, reason: str, *, fix: str = ""):
        self.backend, self.reason, self.fix = backend, reason, fix
        super().__init__(f"grasp proposer {backend!r}: {reason}" + (f"; {fix}" if fix else ""))


class LicenseError(GraspBackendError):
    """A licensed SDK (AnyGrasp) whose licence is missing or invalid on this machine."""
