"""Where the UR5 description (URDF + meshes) lives: the ``example-robot-data`` package's cmeel prefix."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from roboseg.errors import MissingDependencyError, RoboSegError

UR5_URDF_RELATIVE = "example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
UR5_JOINT_NAMES = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                   "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")


@lru_cache(maxsize=1)
def share_dir() -> Path:
    """The ``share`` folder that holds ``example-robot-data`` (its package:// root)."""
    # example-robot-data ships data only (no Python module): find its files through the installed distribution.
    from importlib import metadata

    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        raise MissingDependencyError("example-robot-data", backend="robot model",
                                     install="pip install example-robot-data") from None
    share = Path(dist.locate_file("cmeel.prefix/share"))
    if not (share / UR5_URDF_RELATIVE).exists():
        raise RoboSegError(f"example-robot-data is installed but {share / UR5_URDF_RELATIVE} is missing; "
                           "reinstall it with: pip install --force-reinstall example-robot-data")
    return share


def ur5_urdf_path() -> Path:
    return share_dir() / UR5_URDF_RELATIVE


def resolve_package_uri(uri: str) -> Path:
    """``package://example-robot-data/...`` -> absolute path under the share folder."""
    prefix = "package://"
    return share_dir() / uri[len(prefix):] if uri.startswith(prefix) else Path(uri)
