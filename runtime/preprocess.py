"""Pixels to the network's input tensor, exactly as the model contract says, into preallocated buffers.

Export uses these same functions for training, so training and driving cannot preprocess differently.
"""

import cv2
import numpy as np

from profiles.camera_format import CameraFormat
from profiles.schema import CHROMA_STANDARDISE
from runtime.contract import DepthPreprocess, ImagePreprocess, VoxelPreprocess

INTERPOLATION = {
    "nearest": cv2.INTER_NEAREST,
    "linear": cv2.INTER_LINEAR,
    "area": cv2.INTER_AREA,
    "cubic": cv2.INTER_CUBIC,
}
MIN_FRAME_STD = 1.0  # grey levels: the least spread a frame's channel is divided by
_COLOR_CONVERSION = {"yuv": cv2.COLOR_BGR2YUV, "rgb": cv2.COLOR_BGR2RGB, "gray": cv2.COLOR_BGR2GRAY, "bgr": None}


def disc_mask(width: int, height: int, radius_px: int) -> np.ndarray:
    """True inside the centred disc of radius_px (the sky of an upward fisheye)."""
    ys, xs = np.ogrid[:height, :width]
    cy, cx = (height - 1) / 2, (width - 1) / 2
    return (xs - cx) ** 2 + (ys - cy) ** 2 <= radius_px**2


def blanked_pixels(spec: ImagePreprocess) -> np.ndarray:
    """True where the input is set to 0 and left out of a frame's statistics: the mask disc, and
    beyond the lens circle where the spec has one."""
    blank = np.zeros((spec.height, spec.width), bool)
    if spec.mask_radius_px:
        blank |= disc_mask(spec.width, spec.height, spec.mask_radius_px)
    if spec.lens_radius_px:
        blank |= ~disc_mask(spec.width, spec.height, spec.lens_radius_px)
    return blank


class ImagePreprocessor:
    """BGR uint8 frame of any size -> float32 (1, C, H, W), C = 3, or 1 in gray. The returned
    array is reused on every call."""

    def __init__(self, spec: ImagePreprocess) -> None:
        self.spec = spec
        channels = spec.channels
        self._size = (spec.width, spec.height)
        self._interpolation = INTERPOLATION[spec.interpolation]
        self._conversion = _COLOR_CONVERSION[spec.color]
        self._resized = np.empty((spec.height, spec.width, 3), np.uint8)
        # OpenCV writes one channel as a 2-D array
        self._converted = np.empty((spec.height, spec.width, channels)[: 2 if channels == 1 else 3], np.uint8)
        self._crop: tuple[slice, slice] | None = None  # of the frame size it was computed for
        self._crop_for: tuple[int, int] = (0, 0)
        # Fold /255, -mean, /std and the blanking into one multiply-add per pixel: where a pixel is
        # blanked both factors are 0, so it costs nothing (a masked write took 43 us a frame).
        std = np.asarray(spec.std, np.float32)
        keep = (~blanked_pixels(spec)).astype(np.float32)
        self._scale = (1.0 / (255.0 * std)).reshape(channels, 1, 1) * keep
        self._offset = (-np.asarray(spec.mean, np.float32) / std).reshape(channels, 1, 1) * keep
        self._out = np.empty((1, channels, spec.height, spec.width), np.float32)
        self._keep = keep
        self._keep_u8 = keep.astype(np.uint8)
        self._mean = np.asarray(spec.mean, np.float64)
        self._std = std.astype(np.float64)
        if spec.standardise in CHROMA_STANDARDISE:
            if spec.color != "yuv":
                raise ValueError(f"standardise {spec.standardise!r} needs color 'yuv', got {spec.color!r}")
            self._yuv = np.empty((3, spec.height, spec.width), np.float32)
            self._product = np.empty((spec.height, spec.width), np.float32)

    def __call__(self, pixels: np.ndarray) -> np.ndarray:
        if pixels.ndim != 3 or pixels.shape[2] != 3 or pixels.dtype != np.uint8:
            raise ValueError(f"expected an HxWx3 uint8 BGR frame, got {pixels.shape} {pixels.dtype}")
        if self.spec.crop == "centre":
            pixels = pixels[self._centre(pixels.shape[0], pixels.shape[1])]
        cv2.resize(pixels, self._size, dst=self._resized, interpolation=self._interpolation)
        source = self._resized
        if self._conversion is not None:
            cv2.cvtColor(self._resized, self._conversion, dst=self._converted)
            source = self._converted
        out = self._out[0]
        planes = source.transpose(2, 0, 1) if source.ndim == 3 else source[None]
        if self.spec.standardise == "frame":
            self._standardise(source, planes, out)
            return self._out
        if self.spec.standardise == "contrast":
            self._contrast(source, planes, out)
            return self._out
        if self.spec.standardise == "chroma_axes":
            self._chroma_axes(source, planes, out)
            return self._out
        np.multiply(planes, self._scale, out=out)
        out += self._offset
        return self._out

    def _standardise(self, source: np.ndarray, planes: np.ndarray, out: np.ndarray) -> None:
        """((x - frame mean) / frame std - mean) / std, each channel over the pixels not blanked."""
        frame_mean, frame_std = cv2.meanStdDev(source, mask=self._keep_u8)
        frame_std = np.maximum(frame_std[:, 0], MIN_FRAME_STD)  # a flat frame stays flat, not noise
        gain = 1.0 / (frame_std * self._std)
        bias = (-frame_mean[:, 0] / frame_std - self._mean) / self._std
        np.multiply(planes, gain.astype(np.float32).reshape(-1, 1, 1), out=out)
        out += bias.astype(np.float32).reshape(-1, 1, 1)
        out *= self._keep

    def _contrast(self, source: np.ndarray, planes: np.ndarray, out: np.ndarray) -> None:
        """Luma less the ground's mean, chroma distance from its mean, luma distance; each channel
        then standardised over the pixels not blanked, as _standardise does."""
        keep = self._keep_u8
        var_y, var_u, var_v = self._centre_on_ground(source, planes)
        luma, u, v = self._yuv
        np.copyto(out[0], luma)
        cv2.magnitude(u, v, magnitude=out[1])
        np.abs(luma, out=out[2])
        # The variances follow from the ground's, so only the two distances need another pass:
        # var(luma) is the ground's, var(|luma|) = var(luma) - mean(|luma|)^2, and the chroma
        # distance's mean square is the sum of the ground's chroma variances.
        mean_chroma, mean_luma = cv2.mean(out[1], mask=keep)[0], cv2.mean(out[2], mask=keep)[0]
        means = np.array([0.0, mean_chroma, mean_luma])
        variances = np.array([var_y, var_u + var_v - mean_chroma**2, var_y - mean_luma**2])
        self._standardise_channels(out, means, variances, np.ones(3))

    def _chroma_axes(self, source: np.ndarray, planes: np.ndarray, out: np.ndarray) -> None:
        """Luma less the ground's mean, and the chroma less its mean turned onto the principal axes
        of its spread over the kept pixels, each axis pointed so the cube of its values sums
        positive; each channel then standardised by its own spread, as _standardise does."""
        keep = self._keep_u8
        var_y, var_u, var_v = self._centre_on_ground(source, planes)
        luma, u, v = self._yuv
        np.multiply(u, v, out=self._product)
        cov_uv = cv2.mean(self._product, mask=keep)[0]
        angle = 0.5 * np.arctan2(2.0 * cov_uv, var_u - var_v)  # of the major axis
        cos, sin = float(np.cos(angle)), float(np.sin(angle))
        np.copyto(out[0], luma)
        cv2.addWeighted(u, cos, v, sin, 0.0, dst=out[1])
        cv2.addWeighted(u, -sin, v, cos, 0.0, dst=out[2])
        half_gap = np.hypot((var_u - var_v) / 2, cov_uv)
        variances = np.array([var_y, (var_u + var_v) / 2 + half_gap, (var_u + var_v) / 2 - half_gap])
        # An eigenvector's sign is arbitrary; the skew's is not: a trail, the minority of the
        # ground, sits in the long tail, so it comes out positive in every look.
        signs = np.ones(3)
        for axis in (1, 2):
            np.multiply(out[axis], out[axis], out=self._product)
            self._product *= out[axis]
            signs[axis] = 1.0 if cv2.mean(self._product, mask=keep)[0] >= 0 else -1.0
        self._standardise_channels(out, np.zeros(3), variances, signs)

    def _centre_on_ground(self, source: np.ndarray, planes: np.ndarray) -> np.ndarray:
        """Each YUV plane less its mean over the pixels not blanked, into self._yuv; returns the
        planes' variances there."""
        ground_mean, ground_std = cv2.meanStdDev(source, mask=self._keep_u8)
        for plane, value, mean in zip(planes, self._yuv, ground_mean[:, 0], strict=True):
            np.subtract(plane, np.float32(mean), out=value)
        return ground_std[:, 0] ** 2

    def _standardise_channels(
        self, out: np.ndarray, means: np.ndarray, variances: np.ndarray, signs: np.ndarray
    ) -> None:
        """out's channels, of these means and variances over the pixels not blanked, to unit
        spread (at least MIN_FRAME_STD) times their signs; then the dataset's mean and std; then
        the blanked pixels to 0."""
        frame_std = np.maximum(np.sqrt(np.maximum(variances, 0.0)), MIN_FRAME_STD)
        gain = signs / (frame_std * self._std)
        bias = (-signs * means / frame_std - self._mean) / self._std
        out *= gain.astype(np.float32).reshape(-1, 1, 1)
        out += bias.astype(np.float32).reshape(-1, 1, 1)
        out *= self._keep

    def _centre(self, height: int, width: int) -> tuple[slice, slice]:
        """The middle of a height x width frame with the output's aspect, the widest there is."""
        if self._crop is None or self._crop_for != (height, width):
            w = min(width, round(height * self.spec.width / self.spec.height))
            h = min(height, round(w * self.spec.height / self.spec.width))
            top, left = (height - h) // 2, (width - w) // 2
            self._crop, self._crop_for = (slice(top, top + h), slice(left, left + w)), (height, width)
        return self._crop


class DepthPreprocessor:
    """Depth frame of any size (uint16 mm or float metres) -> float32 (1, 1, H, W) in [0, 1]."""

    def __init__(self, spec: DepthPreprocess, unit: str) -> None:
        if unit not in ("mm", "m"):
            raise ValueError(f"depth unit must be 'mm' or 'm', got {unit!r}")
        self.spec = spec
        self._size = (spec.width, spec.height)
        self._interpolation = INTERPOLATION[spec.interpolation]
        self._to_unit_range = (0.001 if unit == "mm" else 1.0) / spec.clip_m
        self._dtype = np.dtype(np.uint16 if unit == "mm" else np.float32)
        self._resized = np.empty((spec.height, spec.width), self._dtype)
        self._out = np.empty((1, 1, spec.height, spec.width), np.float32)

    def __call__(self, depth: np.ndarray) -> np.ndarray:
        if depth.ndim != 2 or depth.dtype != self._dtype:
            raise ValueError(f"expected an HxW {self._dtype} depth frame, got {depth.shape} {depth.dtype}")
        cv2.resize(depth, self._size, dst=self._resized, interpolation=self._interpolation)
        out = self._out[0, 0]
        np.multiply(self._resized, self._to_unit_range, out=out, casting="unsafe")
        # Non-finite readings carry no depth: treat them like the camera's 0 (no return).
        np.nan_to_num(out, copy=False, nan=0.0, posinf=0.0, neginf=0.0)
        np.clip(out, 0.0, 1.0, out=out)
        return self._out


class VoxelPreprocessor:
    """An event camera's voxel grid (bins, H, W) float32 of any size -> float32 (1, bins, H, W).
    Capture has normalised it already (runtime/capture/voxel.py); each bin is only resized."""

    def __init__(self, spec: VoxelPreprocess) -> None:
        self.spec = spec
        self._size = (spec.width, spec.height)
        self._interpolation = INTERPOLATION[spec.interpolation]
        self._out = np.empty((1, spec.bins, spec.height, spec.width), np.float32)

    def __call__(self, grid: np.ndarray) -> np.ndarray:
        if grid.ndim != 3 or grid.shape[0] != self.spec.bins or grid.dtype != np.float32:
            raise ValueError(f"expected a {self.spec.bins}xHxW float32 voxel grid, got {grid.shape} {grid.dtype}")
        for plane, out in zip(grid, self._out[0], strict=True):
            cv2.resize(plane, self._size, dst=out, interpolation=self._interpolation)
        return self._out


FramePreprocessor = ImagePreprocessor | DepthPreprocessor | VoxelPreprocessor


def preprocessor_for(
    spec: ImagePreprocess | DepthPreprocess | VoxelPreprocess, frames: CameraFormat | None = None
) -> FramePreprocessor:
    """frames: the camera format of the frames it is given; depth needs it, for the depth unit."""
    if isinstance(spec, ImagePreprocess):
        return ImagePreprocessor(spec)
    if isinstance(spec, VoxelPreprocess):
        return VoxelPreprocessor(spec)
    if frames is None or frames.depth_unit is None:
        raise ValueError(f"depth preprocessing needs depth frames, not {'none' if frames is None else frames.name}")
    return DepthPreprocessor(spec, frames.depth_unit)
