"""Camera sources: each hands out only its newest frame and counts what it dropped."""

import sys
import time

import cv2
import numpy as np
import pytest

from profiles.camera_format import FORMATS
from profiles.schema import Camera as CameraConfig
from runtime.capture.camera import GrabberCamera
from runtime.capture.factory import open_camera
from runtime.capture.folder import FolderCamera
from runtime.capture.opencv_source import OpenCVCamera, has_gstreamer
from runtime.capture.synthetic import SyntheticCamera
from runtime.errors import CameraError

from .fakes import MS, FakeClock


def _wait_frame(camera, timeout=5.0):
    deadline = time.monotonic() + timeout
    while (frame := camera.read_latest()) is None:
        assert time.monotonic() < deadline, "no frame"
        time.sleep(0.005)
    return frame


def test_synthetic_camera_is_a_virtual_camera_on_the_clock():
    clock = FakeClock()
    camera = SyntheticCamera(FORMATS["bgr8"], 64, 48, fps=100, clock=clock)
    camera.open()
    first = camera.read_latest()
    assert first.pixels.shape == (48, 64, 3) and first.t_capture_ns == clock.now
    assert camera.read_latest() is None  # nothing new within the same frame period
    clock.advance_ms(35)
    frame = camera.read_latest()
    assert frame.seq == 3 and frame.t_capture_ns == first.t_capture_ns + 30 * MS
    assert camera.dropped == 2  # frames 1 and 2 were never handed out


@pytest.mark.parametrize(("fmt", "dtype"), [("depth16_mm", np.uint16), ("depth32f_m", np.float32)])
def test_synthetic_depth_has_the_declared_unit(fmt, dtype):
    camera = SyntheticCamera(FORMATS[fmt], 64, 48, fps=16, clock=FakeClock())
    camera.open()
    pixels = camera.read_latest().pixels
    assert pixels.dtype == dtype and pixels.shape == (48, 64)
    assert 1.5 < float(np.median(pixels)) / (1000 if fmt == "depth16_mm" else 1) < 3.0


def test_an_image_folder_is_replayed_in_order_newest_first(tmp_path):
    for i in range(5):
        cv2.imwrite(str(tmp_path / f"{i:03d}.png"), np.full((20, 30, 3), i * 40, np.uint8))
    camera = FolderCamera(tmp_path, FORMATS["bgr8"], fps=200)
    with camera:
        deadline = time.monotonic() + 5  # the five frames take 25 ms at 200 fps: 200x margin for a loaded CI
        while not camera.ended and time.monotonic() < deadline:
            time.sleep(0.005)
        frame = _wait_frame(camera)  # all five have been read; only the newest is handed out
    assert frame.pixels[0, 0, 0] == 160 and frame.seq == 4
    assert camera.dropped == 4 and camera.ended


def test_a_folder_of_16_bit_depth_pngs_keeps_millimetres(tmp_path):
    cv2.imwrite(str(tmp_path / "a.png"), np.full((10, 10), 4321, np.uint16))
    with FolderCamera(tmp_path, FORMATS["depth16_mm"], fps=50) as camera:
        frame = _wait_frame(camera)
    assert frame.pixels.dtype == np.uint16 and frame.pixels[0, 0] == 4321


def test_an_empty_folder_is_an_error(tmp_path):
    with pytest.raises(CameraError, match="no images"):
        FolderCamera(tmp_path, FORMATS["bgr8"], fps=10)


def test_a_video_file_is_replayed_at_the_profile_fps(tmp_path):
    path = tmp_path / "v.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (64, 48))
    for i in range(10):
        writer.write(np.full((48, 64, 3), i * 20, np.uint8))
    writer.release()
    camera = open_camera(CameraConfig(uri=str(path), format="bgr8", width=64, height=48, fps=100))
    assert isinstance(camera, OpenCVCamera)
    with camera:
        frames = []
        deadline = time.monotonic() + 5
        while not camera.ended and time.monotonic() < deadline:
            if (frame := camera.read_latest()) is not None:
                frames.append(frame)
            time.sleep(0.002)
    assert camera.ended and frames and frames[-1].pixels.shape == (48, 64, 3)
    assert [f.seq for f in frames] == sorted(f.seq for f in frames)


def test_a_missing_device_is_one_clear_error():
    camera = open_camera(CameraConfig(uri="/dev/video-none"))
    with pytest.raises(CameraError, match="could not be opened"):
        camera.open()


@pytest.mark.skipif(has_gstreamer(), reason="this OpenCV has GStreamer")
def test_gstreamer_without_its_bindings_says_how_to_install_them(monkeypatch):
    monkeypatch.setitem(sys.modules, "gi", None)  # as where PyGObject is not installed
    with pytest.raises(CameraError, match=r"pip install 'navrun\[gstreamer\]'"):
        open_camera(CameraConfig(uri="gst:videotestsrc ! appsink"))


class _FlakyDevice(GrabberCamera):
    """A live device that fails after two frames and then refuses to open twice before it comes back."""

    live = True

    def __init__(self) -> None:
        self.sleeps: list[float] = []
        super().__init__("flaky", sleep=self.sleeps.append)
        self.frames_left = 2
        self.refusals = 2
        self.connects = 0

    def connect(self) -> None:
        if self.connects and self.refusals:
            self.refusals -= 1
            raise CameraError("no such device")
        self.connects += 1
        self.frames_left = 2 if self.connects == 1 else 10**9

    def grab(self):
        time.sleep(0.001)
        if self.frames_left == 0:
            return None  # the read failed, as when a USB camera drops off the bus
        self.frames_left -= 1
        return np.zeros((2, 2, 3), np.uint8)

    def disconnect(self) -> None:
        pass


def test_a_failed_live_camera_is_reopened_with_backoff():
    camera = _FlakyDevice()
    with camera:
        # Frames 0 and 1 come before the failure; the first after the reopen is frame 2. One of the
        # first two may still be waiting unread, so read until a later one comes (5 s: the fake
        # device delivers one every millisecond).
        deadline = time.monotonic() + 5
        seq = -1
        while seq < 2 and time.monotonic() < deadline:
            seq = _wait_frame(camera).seq
    assert seq >= 2  # frames flow again after the reopen
    assert camera.sleeps == [0.05, 0.1, 0.2]  # two refusals, then it opened: doubling from 50 ms
    assert camera.reopens == 1 and not camera.ended
    assert camera.error == "no such device"


def test_a_folder_replays_from_the_top_when_asked(tmp_path):
    for i in range(3):
        cv2.imwrite(str(tmp_path / f"{i:03d}.png"), np.full((4, 4, 3), i * 40, np.uint8))
    seen = []
    with FolderCamera(tmp_path, FORMATS["bgr8"], fps=200, loop=True) as camera:
        deadline = time.monotonic() + 5
        while len(seen) < 8 and time.monotonic() < deadline:
            if (frame := camera.read_latest()) is not None:
                seen.append(frame.seq)
            time.sleep(0.001)
    assert len(seen) == 8 and not camera.ended  # more frames than the folder holds


class _StampingV4L2:
    """cv2.VideoCapture as a V4L2 device gives it: frames, and CAP_PROP_POS_MSEC the buffer's
    driver stamp in ms (here set by the test)."""

    stamp_ms = 0.0

    def __init__(self, source: object, api: int) -> None:
        assert api == cv2.CAP_V4L2

    def isOpened(self) -> bool:
        return True

    def set(self, prop: int, value: float) -> bool:
        return True

    def get(self, prop: int) -> float:
        return self.stamp_ms if prop == cv2.CAP_PROP_POS_MSEC else 0.0

    def read(self) -> tuple[bool, np.ndarray]:
        return True, np.zeros((4, 4, 3), np.uint8)

    def release(self) -> None:
        pass


@pytest.mark.parametrize(
    ("age_ms", "expected"),
    [(3.0, "sensor"), (None, "arrival"), (-5.0, "arrival"), (1e9, "arrival")],
    ids=["monotonic", "no stamp", "in the future", "wall clock"],
)
def test_a_v4l2_frame_is_stamped_with_its_buffer_time_where_that_is_monotonic(monkeypatch, age_ms, expected):
    clock = FakeClock()
    clock.now = 50 * 1_000_000_000
    stamp_ms = 0.0 if age_ms is None else clock.now / 1e6 - age_ms
    if age_ms == 1e9:
        stamp_ms = 1.8e12  # an epoch time in ms: a driver on the wall clock
    monkeypatch.setattr(cv2, "VideoCapture", _StampingV4L2)
    monkeypatch.setattr(_StampingV4L2, "stamp_ms", stamp_ms)
    camera = OpenCVCamera("/dev/video9", FORMATS["bgr8"], 4, 4, 30, clock=lambda: clock.now)
    camera.connect()
    camera.grab()
    captured = camera.capture_ns()
    assert camera.timestamps == expected
    assert captured == (round(stamp_ms * 1e6) if expected == "sensor" else clock.now)
