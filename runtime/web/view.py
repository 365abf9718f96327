"""A frame as a person looks at it: colour as it is; depth and event frames in false colour."""

import cv2
import numpy as np

from profiles.camera_format import CameraFormat

DEPTH_RANGE_M = 5.0  # depth from 0 to this spans the colour map; nearer is warmer
JPEG_QUALITY = 70


def viewable(pixels: np.ndarray, frame_format: CameraFormat) -> np.ndarray:
    """BGR uint8 of the frame's own size: events summed over their bins (brighter where more
    happened, red for brightening, blue for darkening), depth through the TURBO map, no reading black."""
    if frame_format.colour:
        return pixels
    if frame_format.events:
        summed = pixels.sum(axis=0)
        scale = float(np.max(np.abs(summed))) or 1.0
        signed = np.clip(summed / scale, -1.0, 1.0)
        bgr = np.zeros((*summed.shape, 3), np.uint8)
        bgr[..., 2] = (np.clip(signed, 0, 1) * 255).astype(np.uint8)
        bgr[..., 0] = (np.clip(-signed, 0, 1) * 255).astype(np.uint8)
        return bgr
    metres = pixels.astype(np.float32) * (0.001 if frame_format.depth_unit == "mm" else 1.0)
    valid = np.isfinite(metres) & (metres > 0)
    nearness = np.where(valid, 1.0 - np.clip(metres / DEPTH_RANGE_M, 0.0, 1.0), 0.0)
    bgr = cv2.applyColorMap((nearness * 255).astype(np.uint8), cv2.COLORMAP_TURBO)
    bgr[~valid] = 0
    return bgr


def jpeg(bgr: np.ndarray, quality: int = JPEG_QUALITY) -> bytes:
    ok, data = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ValueError(f"OpenCV could not encode a {bgr.dtype} {bgr.shape} view as JPEG")
    return data.tobytes()
