"""synthetic://: generated frames of the profile's camera format, for profiling without a camera.

A virtual camera running at `fps`, phase-locked to the clock: frame n exists from t0 + n / fps on.
It needs no thread, so it adds no scheduling noise of its own to what it profiles.
"""

import time
from collections.abc import Callable

import cv2
import numpy as np

from profiles.camera_format import CameraFormat
from runtime.capture.camera import Camera, Frame
from runtime.capture.event_format import EVENT_DTYPE
from runtime.capture.voxel import voxel_grid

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


def _edge_events(rng: np.random.Generator, width: int, height: int, offset: float, window_ns: int) -> np.ndarray:
    """The events of a bright vertical edge sweeping across a window: mostly brighter, a tenth darker."""
    n = width * height // 10
    events = np.zeros(n, EVENT_DTYPE)
    events["t"] = np.sort(rng.integers(0, window_ns, n))
    sweep = (0.5 + 0.3 * offset) * width + (events["t"] / window_ns - 0.5) * width / 4
    events["x"] = np.clip(sweep + rng.normal(0, 2, n), 0, width - 1)
    events["y"] = rng.integers(0, height, n)
    events["p"] = np.where(rng.random(n) < 0.9, 1, -1)
    return events


class SyntheticCamera(Camera):
    """Frames of a profile's camera format; for `events`, voxel grids binned afresh on every read
    from generated events, so that a profile's capture stage pays the binning a real one does."""

    timestamps = "schedule"

    arrival_margin_ns = 0  # frame n exists at its time exactly: computed from the clock, never late

    def __init__(
        self,
        fmt: CameraFormat,
        width: int,
        height: int,
        fps: float,
        clock: Callable[[], int] = time.monotonic_ns,
        event_bins: int = 0,
        event_window_ms: float = 0.0,
    ) -> None:
        self._clock = clock
        self._period_ns = round(1e9 / fps)
        self._t0 = 0
        self._last_index = -1
        rng = np.random.default_rng(0)
        sweep = np.linspace(-1, 1, VARIANTS)
        if fmt.events:
            if event_bins < 2 or event_window_ms <= 0:
                raise ValueError("synthetic events need event_bins >= 2 and a positive event_window_ms")
            window_ns = round(event_window_ms * 1e6)
            events = [_edge_events(rng, width, height, s, window_ns) for s in sweep]
            self._frame = lambda i: voxel_grid(events[i], event_bins, width, height, 0, window_ns)
            return
        if fmt.depth_unit is None:
            frames = [_fisheye(rng, width, height, 60 * s) for s in sweep]
        else:
            frames = [_corridor(rng, width, height, s, fmt.depth_unit) for s in sweep]
        self._frame = frames.__getitem__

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
        pixels = self._frame(index % VARIANTS)
        return Frame(pixels, self._t0 + index * self._period_ns, index, "synthetic://")

    def close(self) -> None:
        pass
