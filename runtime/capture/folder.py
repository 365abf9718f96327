"""An image folder replayed at the profile's rate, in name order (PNG, JPEG, or .npy depth)."""

import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from profiles.camera_format import CameraFormat
from runtime.capture.camera import GrabberCamera
from runtime.errors import CameraError

SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".npy")


class FolderCamera(GrabberCamera):
    def __init__(
        self,
        folder: Path,
        fmt: CameraFormat,
        fps: float,
        clock: Callable[[], int] = time.monotonic_ns,
        loop: bool = False,
    ) -> None:
        super().__init__(str(folder), clock, loop)
        self.files = sorted(p for p in folder.iterdir() if p.suffix.lower() in SUFFIXES)
        if not self.files:
            raise CameraError(f"{folder}: no images ({', '.join(SUFFIXES)})")
        self.fmt = fmt
        self.fps = fps
        self._index = 0
        self._pace = self._pacer(fps)

    def connect(self) -> None:
        self._index = 0
        self._pace = self._pacer(self.fps)

    def grab(self) -> np.ndarray | None:
        if self._index >= len(self.files):
            return None
        self._pace.wait()
        path = self.files[self._index]
        self._index += 1
        return read_image(path, self.fmt)

    def disconnect(self) -> None:
        pass


def read_image(path: Path, fmt: CameraFormat) -> np.ndarray:
    """One image file as a camera of format fmt would give it: BGR for colour, as stored for depth."""
    if path.suffix == ".npy":
        return np.load(path)
    flag = cv2.IMREAD_COLOR if fmt.colour else cv2.IMREAD_UNCHANGED
    pixels = cv2.imread(str(path), flag)
    if pixels is None:
        raise CameraError(f"{path}: OpenCV cannot read this image")
    return pixels
