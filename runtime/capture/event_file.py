"""An event file (docs/events.md) replayed as voxel grids: one window of its events per frame, at camera.fps.

The windows follow each other from the first event on, whatever the rate: at an fps of
1000 / event_window_ms the file plays at the speed it was recorded.
"""

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from runtime.capture.camera import GrabberCamera
from runtime.capture.event_format import EventFormatError, read_event_file
from runtime.capture.voxel import voxel_grid
from runtime.errors import CameraError

SUFFIX = ".npy"


class EventFileCamera(GrabberCamera):
    def __init__(
        self,
        path: Path,
        width: int,
        height: int,
        bins: int,
        window_ms: float,
        fps: float,
        clock: Callable[[], int] = time.monotonic_ns,
        loop: bool = False,
    ) -> None:
        super().__init__(str(path), clock, loop)
        try:
            self.events = read_event_file(path, width, height)
        except EventFormatError as exc:
            raise CameraError(str(exc)) from None
        if not len(self.events):
            raise CameraError(f"{path}: the event file holds no events")
        self._size = (width, height)
        self._bins = bins
        self._window_ns = round(window_ms * 1e6)
        self.fps = fps
        self._start_ns = 0
        self._pace = self._pacer(fps)

    def connect(self) -> None:
        self._start_ns = int(self.events["t"][0])
        self._pace = self._pacer(self.fps)

    def grab(self) -> np.ndarray | None:
        t = self.events["t"]
        if self._start_ns > t[-1]:
            return None
        self._pace.wait()
        first, end = np.searchsorted(t, [self._start_ns, self._start_ns + self._window_ns])
        window = self.events[first:end]
        grid = voxel_grid(window, self._bins, *self._size, self._start_ns, self._window_ns)
        self._start_ns += self._window_ns
        return grid

    def disconnect(self) -> None:
        pass
