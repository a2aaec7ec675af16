"""Common lifecycle of every device: connect/disconnect and use as a context manager."""

from __future__ import annotations

import abc


class Device(abc.ABC):
    name: str = "device"

    @abc.abstractmethod
    def connect(self) -> None:
        """Open the connection (idempotent). Raises DeviceError when the device cannot be reached."""

    @abc.abstractmethod
    def disconnect(self) -> None:
        """Close the connection (idempotent, never raises for an already-closed device)."""

    @property
    @abc.abstractmethod
    def is_connected(self) -> bool: ...

    @property
    def is_simulated(self) -> bool:
        return False

    def __enter__(self):
        self.connect()
        return self

    def __exit__(self, *exc):
        self.disconnect()
        return False
