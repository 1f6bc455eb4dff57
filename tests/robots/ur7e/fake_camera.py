"""Fake cameras at the hardware boundary: they implement LeRobot's
`Camera` interface and count their reads."""

import numpy as np
from lerobot.cameras import Camera


class _FakeCamera(Camera):
    def __init__(self, config):
        super().__init__(config)
        self.config = config
        self._connected = False
        self.reads = 0

    @property
    def is_connected(self) -> bool:
        return self._connected

    @staticmethod
    def find_cameras():
        return []

    def connect(self, warmup: bool = True) -> None:
        self._connected = True

    def _frame(self):
        self.reads += 1
        return np.full((self.height, self.width, 3), self.reads % 255, dtype=np.uint8)

    def read(self):
        return self._frame()

    def async_read(self, timeout_ms: float = 200):
        return self._frame()

    def read_latest(self, max_age_ms: int = 500):
        return self._frame()

    def disconnect(self) -> None:
        self._connected = False


class UR7eTestRGBDCamera(_FakeCamera):
    def read_rgbd(self):
        """(H, W, 3) uint8 colour and (H, W, 1) uint16 depth [mm] of one frame."""
        depth = np.full((self.height, self.width, 1), 1234, dtype=np.uint16)
        return self._frame(), depth


class UR7eTestColorCamera(_FakeCamera):
    pass
