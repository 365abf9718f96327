"""replay:FILE.mcap: a navrun recording's frames as a camera, at the rate they were recorded."""

import logging
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from profiles.camera_format import CameraFormat
from runtime.capture.camera import GrabberCamera
from runtime.recording.reader import Recording, RecordingError

SCHEME = "replay:"
log = logging.getLogger("navrun")


class RecordedCamera(GrabberCamera):
    """Each frame is handed out as far after the first as it was captured after the recording's
    first, and stamped with the time it is handed out, as a live camera's would be."""

    def __init__(
        self, path: Path, fmt: CameraFormat, clock: Callable[[], int] = time.monotonic_ns, loop: bool = False
    ) -> None:
        super().__init__(f"{SCHEME}{path}", clock, loop)
        self.recording = Recording(path)
        if self.recording.cut is not None:
            log.warning("%s%s", SCHEME, self.recording.cut.line(path))
        recorded = self.recording.profile.camera.format
        if recorded != fmt.name:
            raise RecordingError(f"{SCHEME}{path}: its frames are {recorded}, and the profile's camera is {fmt.name}")
        self._frames: Iterator[tuple[int, np.ndarray]] = iter(())
        self._start_ns = self._first_ns = 0

    def connect(self) -> None:
        self._frames = self.recording.frames()
        self._first_ns = -1

    def grab(self) -> np.ndarray | None:
        t_ns, pixels = next(self._frames, (0, None))
        if pixels is None:
            return None
        if self._first_ns < 0:
            # From when the first frame is in hand, not from connect(): reading the file's first
            # chunk takes milliseconds, and frames timed from before it would all arrive that much
            # earlier in each period than the first, which the loop aligns its releases to.
            self._first_ns, self._start_ns = t_ns, self._clock()
        delay = self._start_ns + (t_ns - self._first_ns) - self._clock()
        if delay > 0:
            self._sleep(delay / 1e9)
        return pixels

    def disconnect(self) -> None:
        self._frames = iter(())
