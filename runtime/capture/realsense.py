"""realsense://[serial]?width=640&height=480&fps=30: an Intel RealSense depth camera's depth
stream, through pyrealsense2 (the `realsense` extra), in uint16 millimetres.

The camera is read at the sensor level: its depth sensor streams into a frame_queue that the
grabber thread waits on. The SDK's software_device is a sensor of the same kind, which is how the
tests inject frames into a real librealsense without hardware.

A frame's capture time is the device's timestamp, mapped to CLOCK_MONOTONIC. A D400 camera
stamps frames in the SDK's global time domain: the device's clock, which the SDK keeps
synchronised to the host's wall clock. Such a stamp is moved onto the monotonic clock by the
wall clock's offset from it, read as the frame is handed over. A frame in another domain (the
hardware clock alone, or the host's arrival time) keeps its arrival time, and the report says so
(camera.timestamps). docs/deploy.md has the details.
"""

import time
import urllib.parse
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from profiles.camera_format import FORMATS, CameraFormat
from runtime.capture.camera import GrabberCamera
from runtime.errors import CameraError

SCHEME = "realsense://"
WAIT_MS = 1000  # a camera silent this long has failed, and is reopened with backoff
MM = 0.001  # the camera's depth unit that needs no conversion


@dataclass(frozen=True)
class RealSenseMode:
    serial: str  # '' for the only camera there is
    width: int
    height: int
    fps: int


def parse_uri(uri: str, width: int, height: int, fps: float) -> RealSenseMode:
    """The URI's serial and mode; the profile's camera size and rate fill in what it leaves out."""
    parts = urllib.parse.urlsplit(uri)
    query = urllib.parse.parse_qs(parts.query, keep_blank_values=True)
    mode = {"width": width, "height": height, "fps": round(fps)}
    for key, values in query.items():
        if key not in mode:
            raise CameraError(f"{uri!r}: unknown key {key!r}; valid keys: {', '.join(mode)}")
        try:
            mode[key] = int(values[-1])
        except ValueError:
            raise CameraError(f"{uri!r}: {key} must be a whole number, got {values[-1]!r}") from None
    return RealSenseMode(parts.netloc, mode["width"], mode["height"], mode["fps"])


def wall_minus_monotonic_ns(tries: int = 3) -> int:
    """The host's wall clock less its monotonic clock, from the reading least disturbed: a
    preemption between the two reads would shift every mapped stamp by its length."""
    best: tuple[int, int] | None = None
    for _ in range(tries):
        before = time.monotonic_ns()
        wall = time.time_ns()
        after = time.monotonic_ns()
        if best is None or after - before < best[0]:
            best = (after - before, wall - (before + after) // 2)
    assert best is not None
    return best[1]


def _rs() -> Any:
    try:
        import pyrealsense2
    except ImportError as exc:
        raise CameraError(
            f"realsense:// needs pyrealsense2 ({exc}): pip install 'navrun[realsense]', with Debian's libusb-1.0-0"
        ) from exc
    return pyrealsense2


class RealSenseCamera(GrabberCamera):
    live = True

    def __init__(
        self,
        uri: str,
        fmt: CameraFormat,
        mode: RealSenseMode,
        clock: Callable[[], int] = time.monotonic_ns,
        device: Any = None,
        sync_mode: int = 0,
    ) -> None:
        """device: the camera to read; None finds it by the URI's serial when opened.
        sync_mode: the profile's camera.realsense_sync_mode, set before streaming unless 0."""
        super().__init__(uri, clock)
        if not fmt.realsense:
            given = [name for name, f in FORMATS.items() if f.realsense]
            raise CameraError(
                f"{uri!r}: navrun reads a RealSense camera's depth, as {', '.join(given)}, not {fmt.name}"
            )
        self._rs = _rs()
        self.mode = mode
        self._device = device
        self._sync_mode = sync_mode
        self._sensor: Any = None
        self._queue: Any = None
        self._units = MM
        self._capture_ns = 0
        self.timestamps = "sensor"

    def connect(self) -> None:
        rs = self._rs
        device = self._device if self._device is not None else self._find()
        sensor = next((s for s in device.query_sensors() if s.is_depth_sensor()), None)
        if sensor is None:
            raise CameraError(f"{self.name!r}: the camera has no depth sensor")
        m = self.mode
        profile = next(
            (
                p
                for p in sensor.get_stream_profiles()
                if p.stream_type() == rs.stream.depth
                and p.format() == rs.format.z16
                and p.fps() == m.fps
                and (p.as_video_stream_profile().width(), p.as_video_stream_profile().height()) == (m.width, m.height)
            ),
            None,
        )
        if profile is None:
            raise CameraError(f"{self.name!r}: the camera has no {m.width}x{m.height} z16 depth mode at {m.fps} fps")
        if self._sync_mode:
            self._set_sync_mode(sensor)
        self._units = float(sensor.get_option(rs.option.depth_units))
        self._queue = rs.frame_queue(1)  # the newest frame only: an older one is stale
        sensor.open(profile)
        sensor.start(self._queue)
        self._sensor = sensor

    def grab(self) -> np.ndarray | None:
        # try_wait, not wait_for_frame: a timeout is then a return value rather than a C++ exception.
        # An exception unwinding through the SDK crashes a process that has loaded GStreamer, whose
        # libunwind takes over the unwinder's symbols.
        arrived, frame = self._queue.try_wait_for_frame(WAIT_MS)
        if not arrived:
            if not self._running:
                return None  # closing: the wait outlived the stream, and that is no fault
            raise CameraError(f"{self.name!r}: no frame in {WAIT_MS} ms")
        depth = np.asanyarray(frame.get_data())
        if self._units == MM:
            pixels = depth.copy()
        else:  # a camera set to finer units (a D405's 0.1 mm): the profile's frames are millimetres
            pixels = np.clip(np.rint(depth * (self._units / MM)), 0, 65535).astype(np.uint16)
        self._capture_ns = self._stamp(frame)
        return pixels

    def capture_ns(self) -> int:
        return self._capture_ns

    def disconnect(self) -> None:
        if self._sensor is not None:
            self._sensor.stop()
            self._sensor.close()
            self._sensor = None

    def _set_sync_mode(self, sensor: Any) -> None:
        option = self._rs.option.inter_cam_sync_mode
        wanted = self._sync_mode
        if not sensor.supports(option):
            raise CameraError(f"{self.name!r}: camera.realsense_sync_mode {wanted}: the camera has no sync mode")
        allowed = sensor.get_option_range(option)
        if not allowed.min <= wanted <= allowed.max:
            takes = f"{allowed.min:g} to {allowed.max:g}"
            raise CameraError(f"{self.name!r}: camera.realsense_sync_mode {wanted}: this camera takes {takes}")
        sensor.set_option(option, wanted)

    def _find(self) -> Any:
        rs = self._rs
        devices = list(rs.context().query_devices())
        serials = [d.get_info(rs.camera_info.serial_number) for d in devices]
        wanted = self.mode.serial
        for device, serial in zip(devices, serials, strict=True):
            if not wanted or serial == wanted:
                return device
        found = f"found {', '.join(serials)}" if serials else "none is connected"
        raise CameraError(f"{self.name!r}: no RealSense camera{f' with serial {wanted}' if wanted else ''}; {found}")

    def _stamp(self, frame: Any) -> int:
        """The device's stamp on the monotonic clock, where it is on the host's wall clock."""
        if frame.get_frame_timestamp_domain() != self._rs.timestamp_domain.global_time:
            self.timestamps = "arrival"
            return self._clock()
        return round(frame.get_timestamp() * 1e6) - wall_minus_monotonic_ns()
