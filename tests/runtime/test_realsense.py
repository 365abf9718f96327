"""realsense:// without hardware: depth frames injected through the SDK's own software_device into
a real librealsense sensor and frame_queue, read back by the camera as the loop would."""

import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from profiles.camera_format import FORMATS
from profiles.schema import Camera as CameraConfig
from runtime.capture.factory import open_camera
from runtime.capture.realsense import RealSenseCamera, RealSenseMode, parse_uri, wall_minus_monotonic_ns
from runtime.errors import CameraError

rs = pytest.importorskip("pyrealsense2", reason="pyrealsense2 is not installed: pip install 'navrun[realsense]'")
W, H, FPS = 64, 48, 30
URI = "realsense://"


def software_camera(units: float, sync: bool = False) -> tuple[object, object, object]:
    """A software device with one depth sensor of W x H z16 at FPS, in `units` metres; with
    sync, it has a D4xx's inter_cam_sync_mode (0 to 260)."""
    device = rs.software_device()
    sensor = device.add_sensor("Stereo Module")
    sensor.add_read_only_option(rs.option.depth_units, units)
    if sync:
        sensor.add_option(rs.option.inter_cam_sync_mode, rs.option_range(0, 260, 1, 0), True)
    stream = rs.video_stream()
    stream.type, stream.index, stream.uid = rs.stream.depth, 0, 0
    stream.width, stream.height, stream.fps, stream.bpp, stream.fmt = W, H, FPS, 2, rs.format.z16
    intrinsics = rs.intrinsics()
    intrinsics.width, intrinsics.height, intrinsics.fx, intrinsics.fy = W, H, 50.0, 50.0
    intrinsics.ppx, intrinsics.ppy, intrinsics.model, intrinsics.coeffs = W / 2, H / 2, rs.distortion.none, [0.0] * 5
    stream.intrinsics = intrinsics
    profile = sensor.add_video_stream(stream)
    return device, sensor, profile


def inject(sensor, profile, pixels: np.ndarray, number: int, stamp_ms: float, domain) -> None:
    frame = rs.software_video_frame()
    frame.pixels, frame.stride, frame.bpp = pixels, pixels.strides[0], 2
    frame.timestamp, frame.domain, frame.frame_number = stamp_ms, domain, number
    frame.profile = profile.as_video_stream_profile()
    sensor.on_video_frame(frame)


def read(camera, timeout_s: float = 10.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        frame = camera.read_latest()
        if frame is not None:
            return frame
        time.sleep(0.001)
    raise AssertionError(f"no frame; camera error: {camera.error}")


def test_a_depth_frame_comes_back_in_mm_with_the_device_time_on_the_monotonic_clock():
    device, sensor, profile = software_camera(0.001)
    camera = RealSenseCamera(URI, FORMATS["depth16_mm"], RealSenseMode("", W, H, FPS), device=device)
    pixels = np.arange(W * H, dtype=np.uint16).reshape(H, W)
    with camera:
        # A stamp 5 ms in the past on the host's wall clock, as the SDK's global time gives it.
        captured_monotonic_ns = time.monotonic_ns() - 5_000_000
        captured_wall_ns = captured_monotonic_ns + wall_minus_monotonic_ns()
        inject(sensor, profile, pixels, 1, captured_wall_ns / 1e6, rs.timestamp_domain.global_time)
        frame = read(camera)
    assert frame.pixels.dtype == np.uint16 and np.array_equal(frame.pixels, pixels)
    # Mapped back, not replaced by the arrival time (at least 5 ms later): the wall clock's offset
    # from the monotonic one is the same at both readings, give or take a preemption.
    assert abs(frame.t_capture_ns - captured_monotonic_ns) < 1_000_000
    assert camera.timestamps == "sensor"


def test_finer_depth_units_are_converted_to_mm_and_a_hardware_clock_stamp_keeps_the_arrival_time():
    device, sensor, profile = software_camera(0.0001)  # a D405's 0.1 mm
    camera = RealSenseCamera(URI, FORMATS["depth16_mm"], RealSenseMode("", W, H, FPS), device=device)
    with camera:
        before = time.monotonic_ns()
        inject(sensor, profile, np.full((H, W), 12345, np.uint16), 1, 17.0, rs.timestamp_domain.hardware_clock)
        frame = read(camera)
    assert (frame.pixels == 1234).all()  # 1234.5 mm, to the even millimetre
    assert frame.t_capture_ns >= before and camera.timestamps == "arrival"


def test_a_mode_the_camera_lacks_and_a_colour_profile_are_refused_in_one_line():
    device, _, _ = software_camera(0.001)
    with pytest.raises(CameraError, match="no 640x480 z16 depth mode at 30 fps"):
        RealSenseCamera(URI, FORMATS["depth16_mm"], RealSenseMode("", 640, 480, 30), device=device).open()
    with pytest.raises(CameraError, match="reads a RealSense camera's depth, as depth16_mm, not bgr8"):
        RealSenseCamera(URI, FORMATS["bgr8"], RealSenseMode("", W, H, FPS), device=device)


def test_the_uri_gives_the_serial_and_mode_and_the_profile_the_rest():
    assert parse_uri("realsense://012345?fps=15", 640, 480, 16.0) == RealSenseMode("012345", 640, 480, 15)
    assert parse_uri("realsense://", 640, 480, 30.0) == RealSenseMode("", 640, 480, 30)
    with pytest.raises(CameraError, match="width must be a whole number, got 'wide'"):
        parse_uri("realsense://?width=wide", 640, 480, 30.0)
    with pytest.raises(CameraError, match="unknown key 'exposure'; valid keys: width, height, fps"):
        parse_uri("realsense://?exposure=3", 640, 480, 30.0)


def test_no_camera_connected_is_a_camera_fault_that_says_so():
    if len(rs.context().query_devices()):
        pytest.skip("a RealSense camera is connected here")
    camera = open_camera(CameraConfig(uri="realsense://", format="depth16_mm", width=640, height=480, fps=30))
    with pytest.raises(CameraError, match="no RealSense camera; none is connected"):
        camera.open()


def test_the_grabber_keeps_reading_while_frames_stream():
    device, sensor, profile = software_camera(0.001)
    camera = RealSenseCamera(URI, FORMATS["depth16_mm"], RealSenseMode("", W, H, FPS), device=device)
    stop = threading.Event()

    def stream() -> None:
        number = 0
        while not stop.is_set():
            number += 1
            inject(sensor, profile, np.full((H, W), number, np.uint16), number, time.time() * 1e3,
                   rs.timestamp_domain.global_time)  # fmt: skip
            time.sleep(1 / FPS)

    with camera:
        thread = threading.Thread(target=stream, daemon=True)
        thread.start()
        try:
            values = [int(read(camera).pixels[0, 0]) for _ in range(5)]
        finally:
            stop.set()
            thread.join()
    assert values == sorted(values) and len(set(values)) == 5 and camera.error is None


def test_the_profile_s_sync_mode_is_set_before_streaming_and_a_camera_without_one_is_refused():
    device, sensor, _ = software_camera(0.001, sync=True)
    camera = RealSenseCamera(URI, FORMATS["depth16_mm"], RealSenseMode("", W, H, FPS), device=device, sync_mode=4)
    with camera:
        assert sensor.get_option(rs.option.inter_cam_sync_mode) == 4
    too_far = RealSenseCamera(URI, FORMATS["depth16_mm"], RealSenseMode("", W, H, FPS), device=device, sync_mode=300)
    with pytest.raises(CameraError, match=r"camera\.realsense_sync_mode 300: this camera takes 0 to 260"):
        too_far.open()
    plain, _, _ = software_camera(0.001)
    without = RealSenseCamera(URI, FORMATS["depth16_mm"], RealSenseMode("", W, H, FPS), device=plain, sync_mode=4)
    with pytest.raises(CameraError, match=r"camera\.realsense_sync_mode 4: the camera has no sync mode"):
        without.open()


GSTREAMER_FIRST = """
import sys, time
from runtime.capture.gstreamer import GstCamera, has_bindings
if not has_bindings():
    sys.exit(3)
from profiles.camera_format import FORMATS
def first(camera):
    while (frame := camera.read_latest()) is None:
        time.sleep(0.001)
    return frame
colour = "videotestsrc is-live=true ! video/x-raw,format=BGR,width=64,height=48 ! appsink"
with GstCamera(f"gst:{colour}", FORMATS["bgr8"]) as camera:
    first(camera)
import numpy as np
from tests.runtime.test_realsense import FPS, H, URI, W, RealSenseCamera, RealSenseMode, inject, rs, software_camera
device, sensor, profile = software_camera(0.001)
with RealSenseCamera(URI, FORMATS["depth16_mm"], RealSenseMode("", W, H, FPS), device=device) as depth:
    inject(sensor, profile, np.full((H, W), 1000, np.uint16), 1, 17.0, rs.timestamp_domain.hardware_clock)
    assert first(depth).pixels[0, 0] == 1000
"""


def test_a_camera_reads_and_closes_in_a_process_that_loaded_gstreamer_first():
    # GStreamer brings libunwind, and a library loaded after it unwinds C++ exceptions through
    # libunwind's symbols: the SDK's wait_for_frame timeout, as the camera closed, crashed the process.
    # Its own process, since what counts is the order in which the two libraries load.
    result = subprocess.run([sys.executable, "-c", GSTREAMER_FIRST], capture_output=True, text=True, timeout=60)
    if result.returncode == 3:
        pytest.skip("GStreamer's Python bindings are not installed: pip install 'navrun[gstreamer]'")
    assert result.returncode == 0, f"exit {result.returncode}: {result.stderr[-2000:]}"
