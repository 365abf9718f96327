"""synthetic://: generated frames of the profile's camera format, for profiling without a camera.

A virtual camera running at `fps`, phase-locked to the clock: frame n exists from t0 + n / fps on.
It needs no thread, so it adds no scheduling noise of its own to what it profiles.
"""

import time
from collections.abc import Callable

import cv2
import numpy as np

from runtime.capture.camera import Camera, Frame

VARIANTS = 8  # distinct frames, cycled


def _fisheye(rng: np.random.Generator, width: int, height: int, heading_deg: float) -> np.ndarray:
    image = rng.integers(0, 40, (height, width, 3), dtype=np.uint8)
    centre = (width // 2, height // 2)
    radius = min(width, height) // 2 - 2
    cv2.circle(image, centre, radius, (60, 70, 80), -1)
    cv2.ellipse(image, centre, (radius - 4, radius - 4), 90 + heading_deg, -12, 12, (0, 230, 255), -1)
    return image


def _corridor(rng: np.random.Generator, width: int, height: int, offset: float, unit: str) -> np.ndarray:
    depth_mm = np.full((height, width), 2000.0)
    x = int(width * (0.5 + 0.3 * offset))
    depth_mm[:, max(0, x - width // 10) : x + width // 10] = 12000.0
    depth_mm += rng.normal(0, 30, depth_mm.shape)
    depth_mm[rng.random(depth_mm.shape) < 0.02] = 0  # holes: no return
    return depth_mm.astype(np.uint16) if unit == "mm" else (depth_mm / 1000).astype(np.float32)


class SyntheticCamera(Camera):
    arrival_margin_ns = 0  # frame n exists at its time exactly: computed from the clock, never late

    def __init__(
        self, fmt: str, width: int, height: int, fps: float, clock: Callable[[], int] = time.monotonic_ns
    ) -> None:
        self._clock = clock
        self._period_ns = round(1e9 / fps)
        rng = np.random.default_rng(0)
        sweep = np.linspace(-1, 1, VARIANTS)
        if fmt == "bgr8":
            self._frames = [_fisheye(rng, width, height, 60 * s) for s in sweep]
        else:
            unit = "mm" if fmt == "depth16_mm" else "m"
            self._frames = [_corridor(rng, width, height, s, unit) for s in sweep]
        self._t0 = 0
        self._last_index = -1

    def open(self) -> None:
        self._t0 = self._clock()
        self._last_index = -1

    def read_latest(self) -> Frame | None:
        index = (self._clock() - self._t0) // self._period_ns
        if index == self._last_index:
            return None
        if self._last_index >= 0:
            self.dropped += index - self._last_index - 1
        self._last_index = index
        pixels = self._frames[index % VARIANTS]
        return Frame(pixels, self._t0 + index * self._period_ns, index, "synthetic://")

    def close(self) -> None:
        pass
