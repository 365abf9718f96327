"""The Camera interface, and the grabber thread that real sources share."""

import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType

import numpy as np

from firmware_bridge.ratekeeper import Overrun, Ratekeeper
from profiles.schema import Camera as CameraConfig
from runtime.errors import CameraError

REOPEN_MIN_S = 0.05
REOPEN_MAX_S = 1.0


@dataclass(frozen=True, slots=True)
class Frame:
    pixels: np.ndarray  # HxWx3 uint8 BGR, HxW uint16 mm, HxW float32 m, or a BxHxW float32 voxel grid
    t_capture_ns: int  # CLOCK_MONOTONIC when the frame was captured
    seq: int  # the source's frame counter, gaps included
    source: str


@dataclass(frozen=True)
class FrameSpec:
    """The frames a profile's camera section promises: anything else is never acted on."""

    shape: tuple[int, ...]
    dtype: np.dtype
    layout: str = "height x width x channels"

    @classmethod
    def of(cls, camera: CameraConfig) -> "FrameSpec":
        """What the profile's camera section says its frames are."""
        fmt = camera.frame_format
        return cls(fmt.frame_shape(camera.width, camera.height, camera.event_bins), np.dtype(fmt.dtype), fmt.layout)

    def mismatch(self, pixels: np.ndarray) -> str:
        """'' if pixels fit, else one line on how they differ."""
        if pixels.shape == self.shape and pixels.dtype == self.dtype:
            return ""
        return (
            f"the camera delivers {'x'.join(map(str, pixels.shape))} {pixels.dtype} frames, and the profile's "
            f"camera section says {'x'.join(map(str, self.shape))} {self.dtype} ({self.layout}): set "
            "camera.width, .height and .format to the camera's mode"
        )


class Camera(ABC):
    """open(); read_latest() -> the newest frame not yet handed out, or None; close()."""

    dropped = 0  # frames captured but never handed out, because a newer one replaced them
    ended = False  # the source has no more frames (end of a file, or a failed device)
    end_reason = "the camera source ended"  # the supervisor's words for why it stopped for good
    error: str | None = None  # why a device failed, for the report
    reopens = 0  # times a failed device was opened again
    # What t_capture_ns is, for the report: "arrival" (the host's clock when the frame reached
    # navrun), "sensor" (the source's own capture stamp, on CLOCK_MONOTONIC), "render" (a
    # simulated world's render time) or "schedule" (a synthetic frame's due time).
    timestamps = "arrival"
    delivery_ns = 0  # how long after its capture time a frame can first be read
    # How much later than that a frame may still arrive: the loop's releases wait this long after
    # the frame times, so that a frame that is a little late is read on its own tick, not the next.
    arrival_margin_ns = 300_000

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

    Subclasses connect() to the device, grab() from it, and disconnect(). grab() blocks in the driver
    (which releases the GIL) and returns the pixels, or None when the stream ends; the control thread
    never waits on the device. A live source (a camera) that fails is reopened with backoff, like the
    serial link; a finite one (a file, a folder) ends, or starts again from the top when `loop`.
    """

    live = False  # a device that may come back, rather than a recording that has an end

    def __init__(
        self,
        name: str,
        clock: Callable[[], int] = time.monotonic_ns,
        loop: bool = False,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        self.name = name
        self.loop = loop
        self._clock = clock
        self._sleep = sleep
        self._lock = threading.Lock()
        self._latest: Frame | None = None
        self._seq = 0
        self._running = False
        self._thread: threading.Thread | None = None
        self._first_delivery_ns: int | None = None

    def _pacer(self, fps: float) -> Ratekeeper:
        """For a file, which has no clock of its own: its frames released at fps on this camera's
        clock and sleep, the next a period after a slow read rather than in a burst to catch up."""
        return Ratekeeper(round(1e9 / fps), clock=self._clock, sleep=self._sleep, overrun=Overrun.REBASE)

    @abstractmethod
    def connect(self) -> None:
        """Open the device or file; raises CameraError."""

    @abstractmethod
    def grab(self) -> np.ndarray | None: ...

    @abstractmethod
    def disconnect(self) -> None: ...

    def capture_ns(self) -> int:
        """When the frame grab() just returned was captured: by default, now (its arrival)."""
        return self._clock()

    @property
    def delivery_ns(self) -> int:
        """How long after its capture time the first frame arrived. A source stamped by the
        sensor delivers a frame after its exposure and transfer, and the loop's releases are
        aligned to when frames arrive, not to when they were captured; 0 for arrival stamps."""
        return self._first_delivery_ns or 0

    def open(self) -> None:
        self.connect()
        self._running = True
        self._thread = threading.Thread(target=self._grab_loop, name=f"grab-{self.name}", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=REOPEN_MAX_S + 1.0)
        self.disconnect()

    def _grab_loop(self) -> None:
        while self._running:
            try:
                pixels = self.grab()
                if pixels is None and self.loop and not self.live:
                    self.disconnect()
                    self.connect()
                    continue
            except Exception as exc:  # reported through error; a dead grabber would mean stale frames
                self.error = f"{type(exc).__name__}: {exc}"
                pixels = None
            if pixels is None:
                if not self.live:
                    self.ended = True
                    return
                self._reopen()
                continue
            captured = self.capture_ns()
            if self._first_delivery_ns is None:
                self._first_delivery_ns = max(0, self._clock() - captured)
            frame = Frame(pixels, captured, self._seq, self.name)
            self._seq += 1
            with self._lock:
                if self._latest is not None:
                    self.dropped += 1
                self._latest = frame

    def _reopen(self) -> None:
        """Close and reopen a failed device, waiting 50 ms, then twice as long each time up to 1 s."""
        backoff_s = REOPEN_MIN_S
        while self._running:
            self.disconnect()
            self._sleep(backoff_s)
            try:
                self.connect()
            except Exception as exc:  # OpenCV raises its own errors too; keep trying either way
                self.error = str(exc)
                backoff_s = min(2 * backoff_s, REOPEN_MAX_S)
                continue
            self.reopens += 1
            return

    def read_latest(self) -> Frame | None:
        with self._lock:
            frame, self._latest = self._latest, None
        return frame
