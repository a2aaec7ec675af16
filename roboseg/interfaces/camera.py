"""Camera interface: a stream of aligned RGB-D frames with timestamps and kinematic poses."""

from __future__ import annotations

import abc
from collections.abc import Iterator

from roboseg.camera.frame import RGBDFrame
from roboseg.camera.intrinsics import CameraIntrinsics
from roboseg.interfaces.device import Device


class Camera(Device):
    name = "camera"

    @property
    @abc.abstractmethod
    def intrinsics(self) -> CameraIntrinsics: ...

    @abc.abstractmethod
    def read(self, timeout_s: float = 1.0) -> RGBDFrame | None:
        """The next frame, or None at the end of a finite stream (a recording). Raises DeviceError on timeout."""

    def frames(self) -> Iterator[RGBDFrame]:
        """Iterate until the stream ends."""
        while True:
            frame = self.read()
            if frame is None:
                return
            yield frame
