"""OpenCV sources: a V4L2 device or index, a video file, or a GStreamer pipeline.

pip's opencv-python-headless is built without GStreamer, so "gst:" pipelines come here only from
an OpenCV built with it, such as JetPack's, where GStreamer's own bindings are not installed
(gstreamer.py is the other way).
"""

import re
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from profiles.camera_format import CameraFormat
from runtime.capture.camera import GrabberCamera
from runtime.errors import CameraError

# A V4L2 buffer stamp older than this at arrival is not on CLOCK_MONOTONIC (a driver that stamps
# with the wall clock, or not at all): the frame keeps its arrival time.
MAX_STAMP_AGE_NS = 1_000_000_000


def has_gstreamer() -> bool:
    return re.search(r"GStreamer:\s+YES", cv2.getBuildInformation()) is not None


class OpenCVCamera(GrabberCamera):
    def __init__(
        self,
        uri: str,
        fmt: CameraFormat,
        width: int,
        height: int,
        fps: float,
        clock: Callable[[], int] = time.monotonic_ns,
        loop: bool = False,
    ) -> None:
        super().__init__(uri, clock, loop)
        self.uri = uri
        self.fmt = fmt
        self.size = (width, height)
        self.fps = fps
        self.is_file = Path(uri).is_file()
        self.live = not self.is_file
        self._capture: cv2.VideoCapture | None = None
        self._pace = self._pacer(fps) if self.is_file else None
        self._v4l2 = False

    def connect(self) -> None:
        if self.uri.startswith("gst:"):  # only with an OpenCV built with GStreamer, such as JetPack's
            capture = cv2.VideoCapture(self.uri[4:], cv2.CAP_GSTREAMER)
        elif self.uri.isdigit():
            capture = cv2.VideoCapture(int(self.uri), cv2.CAP_V4L2)
        else:
            capture = cv2.VideoCapture(self.uri, cv2.CAP_V4L2 if self.uri.startswith("/dev/") else cv2.CAP_ANY)
        self._v4l2 = self.uri.isdigit() or self.uri.startswith("/dev/")
        if not capture.isOpened():
            raise CameraError(f"camera {self.uri!r} could not be opened")
        if not self.is_file:
            # The driver's queue is what makes frames stale: keep one buffer, ask for the profile's mode.
            capture.set(cv2.CAP_PROP_BUFFERSIZE, 1)
            capture.set(cv2.CAP_PROP_FRAME_WIDTH, self.size[0])
            capture.set(cv2.CAP_PROP_FRAME_HEIGHT, self.size[1])
            capture.set(cv2.CAP_PROP_FPS, self.fps)
            if not self.fmt.colour:
                capture.set(cv2.CAP_PROP_CONVERT_RGB, 0)  # depth nodes deliver 16-bit values, not colour
        self._capture = capture
        if self._pace is not None:
            self._pace = self._pacer(self.fps)

    def grab(self) -> np.ndarray | None:
        assert self._capture is not None
        if self._pace is not None:  # a file: its frames at the profile's fps
            self._pace.wait()
        ok, pixels = self._capture.read()
        if not ok:
            return None
        if not self.fmt.colour and pixels.dtype != self.fmt.dtype:
            raise CameraError(f"{self.uri!r} delivered {pixels.dtype} frames, not {self.fmt.name}'s {self.fmt.dtype}")
        return pixels

    def capture_ns(self) -> int:
        """A V4L2 device's buffer time, where the driver stamps it on CLOCK_MONOTONIC (UVC does):
        OpenCV's CAP_PROP_POS_MSEC is that stamp, in ms. Else the arrival time."""
        now = self._clock()
        if not self._v4l2 or self._capture is None:
            return now
        stamp = round(self._capture.get(cv2.CAP_PROP_POS_MSEC) * 1e6)
        if 0 <= now - stamp <= MAX_STAMP_AGE_NS:
            self.timestamps = "sensor"
            return stamp
        self.timestamps = "arrival"
        return now

    def disconnect(self) -> None:
        if self._capture is not None:
            self._capture.release()
            self._capture = None
