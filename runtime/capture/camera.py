"""The Camera interface, and the grabber thread that real sources share."""

import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType

import numpy as np

from runtime.errors import CameraError


@dataclass(frozen=True, slots=True)
class Frame:
    pixels: np.ndarray  # HxWx3 uint8 BGR, HxW uint16 mm, or HxW float32 m
    t_capture_ns: int  # CLOCK_MONOTONIC when the frame was captured
    seq: int  # the source's frame counter, gaps included
    source: str


class Camera(ABC):
    """open(); read_latest() -> the newest frame not yet handed out, or None; close()."""

    dropped = 0  # frames captured but never handed out, because a newer one replaced them
    ended = False  # the source has no more frames (end of a file, or a failed device)
    error: str | None = None  # why a device failed, for the report

    @abstractmethod
    def open(self) -> None: ...

    @abstractmethod
    def read_latest(self) -> Frame | None: ...

    @abstractmethod
    def close(self) -> None: ...

    def __enter__(self) -> "Camera":
        self.open()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def first_frame(camera: Camera, timeout_s: float) -> Frame:
    """Wait for an opened camera's first frame; raises CameraError after timeout_s."""
    deadline = time.monotonic() + timeout_s
    while (frame := camera.read_latest()) is None:
        if time.monotonic() > deadline:
            raise CameraError(f"no frame from the camera within {timeout_s:g} s")
        time.sleep(0.0005)
    return frame


class GrabberCamera(Camera):
    """A thread reads frames as fast as the source gives them and keeps only the newest.

    grab() blocks in the driver (which releases the GIL) and returns the pixels, or None at the end
    of the stream; the control thread never waits on the device.
    """

    def __init__(self, name: str, clock: Callable[[], int] = time.monotonic_ns) -> None:
        self.name = name
        self._clock = clock
        self._lock = threading.Lock()
        self._latest: Frame | None = None
        self._seq = 0
        self._running = False
        self._thread: threading.Thread | None = None

    @abstractmethod
    def grab(self) -> np.ndarray | None: ...

    def start_grabbing(self) -> None:
        self._running = True
        self._thread = threading.Thread(target=self._grab_loop, name=f"grab-{self.name}", daemon=True)
        self._thread.start()

    def _grab_loop(self) -> None:
        try:
            while self._running:
                pixels = self.grab()
                if pixels is None:
                    self.ended = True
                    return
                frame = Frame(pixels, self._clock(), self._seq, self.name)
                self._seq += 1
                with self._lock:
                    if self._latest is not None:
                        self.dropped += 1
                    self._latest = frame
        except Exception as exc:  # the control thread reports it; a dead grabber means stale frames
            self.error = f"{type(exc).__name__}: {exc}"
            self.ended = True

    def read_latest(self) -> Frame | None:
        with self._lock:
            frame, self._latest = self._latest, None
        return frame

    def stop_grabbing(self) -> None:
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=2.0)
