"""gst:PIPELINE through GStreamer's own bindings: real pipelines (videotestsrc ! appsink), their
padded rows, their buffer timestamps as capture times, and the errors a user gets."""

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from profiles.camera_format import FORMATS
from runtime.capture.camera import Camera, Frame
from runtime.capture.gstreamer import GstCamera, has_bindings
from runtime.errors import CameraError

pytestmark = pytest.mark.skipif(
    not has_bindings(), reason="GStreamer's Python bindings are not installed: pip install 'navrun[gstreamer]'"
)
NAVRUN = str(Path(sys.executable).with_name("navrun"))
# 202 pixels of BGR is 606 bytes: GStreamer pads each row to 608.
COLOUR = "videotestsrc is-live=true pattern=solid-color foreground-color=0xff102030 ! video/x-raw,format=BGR,width=202,height=202,framerate=100/1 ! appsink"  # noqa: E501


def frames(camera: Camera, count: int, timeout_s: float = 10.0) -> list[Frame]:
    seen: list[Frame] = []
    deadline = time.monotonic() + timeout_s
    while len(seen) < count and time.monotonic() < deadline and not camera.ended:
        frame = camera.read_latest()
        if frame is not None:
            seen.append(frame)
        time.sleep(0.001)
    return seen


def test_colour_frames_come_out_whole_from_padded_rows_with_their_buffer_times():
    with GstCamera(f"gst:{COLOUR}", FORMATS["bgr8"]) as camera:
        got = frames(camera, 5)
    assert len(got) == 5 and camera.error is None
    for frame in got:
        assert frame.pixels.shape == (202, 202, 3) and frame.pixels.dtype == np.uint8
        assert (frame.pixels == [0x30, 0x20, 0x10]).all()  # the ARGB colour 0x102030, as BGR
    # Capture times are the buffers' PTS on the monotonic pipeline clock: whole frame periods
    # apart (a frame the loop did not read in time is skipped, not re-stamped), and in the past.
    gaps = np.diff([frame.t_capture_ns for frame in got])
    assert (gaps > 0).all() and (gaps % 10_000_000 == 0).all()
    assert got[-1].t_capture_ns <= time.monotonic_ns() and camera.timestamps == "sensor"


def test_depth_frames_are_16_bit_and_a_stream_that_ends_ends_the_camera():
    caps = "video/x-raw,format=GRAY16_LE,width=64,height=48,framerate=100/1"
    with GstCamera(f"gst:videotestsrc is-live=true num-buffers=20 ! {caps} ! appsink", FORMATS["depth16_mm"]) as camera:
        got = frames(camera, 20)
        deadline = time.monotonic() + 10
        while not camera.ended and time.monotonic() < deadline:
            time.sleep(0.01)
    assert got and all(f.pixels.shape == (48, 64) and f.pixels.dtype == np.uint16 for f in got)
    assert camera.ended and camera.error is None and camera.reopens == 0


@pytest.mark.parametrize(
    ("pipeline", "fmt", "expected"),
    [
        ("nosuchsrc ! appsink", "bgr8", "no element"),
        ("videotestsrc ! fakesink", "bgr8", "the pipeline must end in one appsink"),
        ("videotestsrc ! appsink", "events", "a GStreamer camera gives bgr8, depth16_mm frames, not events"),
    ],
)
def test_a_pipeline_that_cannot_work_says_why_in_one_line(pipeline, fmt, expected):
    with pytest.raises(CameraError, match=expected) as raised:
        GstCamera(f"gst:{pipeline}", FORMATS[fmt]).open()
    assert "\n" not in str(raised.value)


def test_frames_in_another_format_are_a_camera_fault_that_names_the_caps_to_ask_for():
    pipeline = "videotestsrc is-live=true ! video/x-raw,format=GRAY8,width=64,height=48,framerate=100/1 ! appsink"
    camera = GstCamera(f"gst:{pipeline}", FORMATS["bgr8"])
    camera.open()
    try:
        deadline = time.monotonic() + 10
        while camera.error is None and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        camera.close()
    assert "delivers GRAY8; end the pipeline in video/x-raw,format=BGR" in (camera.error or "")


def test_the_loop_drives_from_a_gstreamer_pipeline_and_reports_its_clock(tmp_path):
    report = tmp_path / "r.json"
    result = subprocess.run(
        [NAVRUN, "--profile", "spherical", "--camera", f"gst:{COLOUR}", "--port", "sim://", "--frames", "150",
         "--quiet", "--report", str(report)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    driven = json.loads(report.read_text())
    assert driven["camera"]["timestamps"] == "sensor" and driven["camera"]["error"] is None
    assert driven["actions"]["DRIVE"] > 0
