"""Camera URI -> source. The profile's camera section, with an optional --camera override."""

import time
from collections.abc import Callable
from pathlib import Path

from profiles.schema import Camera as CameraConfig
from runtime.capture.camera import Camera
from runtime.capture.event_file import SUFFIX as EVENT_FILE_SUFFIX
from runtime.capture.event_file import EventFileCamera
from runtime.capture.folder import FolderCamera
from runtime.capture.gstreamer import SCHEME as GST_SCHEME
from runtime.capture.gstreamer import GstCamera, has_bindings
from runtime.capture.opencv_source import OpenCVCamera, has_gstreamer
from runtime.capture.realsense import SCHEME as REALSENSE_SCHEME
from runtime.capture.realsense import RealSenseCamera, parse_uri
from runtime.capture.synthetic import SyntheticCamera
from runtime.errors import CameraError
from runtime.recording.camera import SCHEME as RECORDING_SCHEME
from runtime.recording.camera import RecordedCamera


def open_camera(config: CameraConfig, clock: Callable[[], int] = time.monotonic_ns, loop: bool = False) -> Camera:
    """Build (not open) the source for config.uri; loop: a file or folder starts again at its end."""
    uri, fmt = config.uri, config.frame_format
    if uri.startswith("synthetic://"):
        return SyntheticCamera(
            fmt, config.width, config.height, config.fps, clock, config.event_bins, config.event_window_ms
        )
    if uri.startswith(GST_SCHEME) and (has_bindings() or not has_gstreamer()):
        return GstCamera(uri, fmt, clock, loop)  # without either, it says how to install them
    if uri.startswith(REALSENSE_SCHEME):
        mode = parse_uri(uri, config.width, config.height, config.fps)
        return RealSenseCamera(uri, fmt, mode, clock, sync_mode=config.realsense_sync_mode)
    if uri.startswith(RECORDING_SCHEME):
        return RecordedCamera(Path(uri.removeprefix(RECORDING_SCHEME)), fmt, clock, loop)
    if fmt.events:
        if not uri.endswith(EVENT_FILE_SUFFIX):
            raise CameraError(
                f"camera {uri!r}: an event camera reads an event file ({EVENT_FILE_SUFFIX}, docs/events.md)"
            )
        return EventFileCamera(
            Path(uri), config.width, config.height, config.event_bins, config.event_window_ms, config.fps, clock, loop
        )
    if Path(uri).is_dir():
        return FolderCamera(Path(uri), fmt, config.fps, clock, loop)
    return OpenCVCamera(uri, fmt, config.width, config.height, config.fps, clock, loop)
