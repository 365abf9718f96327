"""Camera URI -> source. The profile's camera section, with an optional --camera override."""

import time
from collections.abc import Callable
from pathlib import Path

from profiles.schema import Camera as CameraConfig
from runtime.capture.camera import Camera
from runtime.capture.folder import FolderCamera
from runtime.capture.opencv_source import OpenCVCamera
from runtime.capture.synthetic import SyntheticCamera


def open_camera(config: CameraConfig, clock: Callable[[], int] = time.monotonic_ns, replay: bool = False) -> Camera:
    """Build (not open) the source for config.uri; replay starts a file or folder again at its end."""
    uri = config.uri
    if uri.startswith("synthetic://"):
        return SyntheticCamera(config.format, config.width, config.height, config.fps, clock)
    if Path(uri).is_dir():
        return FolderCamera(Path(uri), config.format, config.fps, clock, replay)
    return OpenCVCamera(uri, config.format, config.width, config.height, config.fps, clock, replay)
