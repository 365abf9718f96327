"""`navrun bench-preprocess`: what each resize interpolation costs, at several camera sizes, and
what each colour standardisation costs at the profile's own.

A benchmark, not a test: it prints medians and 99th percentiles side by side, and asserts nothing.
INTER_AREA on a large frame can cost as much as the network; this says how much on this machine.
"""

import argparse
import time
from dataclasses import replace

import numpy as np

from profiles import load_profile
from profiles.camera_format import CameraFormat
from profiles.schema import CHROMA_STANDARDISE, ImagePreprocess, Standardise
from runtime.preprocess import INTERPOLATION, FramePreprocessor, ImagePreprocessor, preprocessor_for

HELP = "benchmark preprocessing per interpolation and camera size, and per standardisation (prints p50/p99 in ms)"
SIZES = ((480, 480), (640, 480), (1280, 720), (1920, 1080))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--profile", default="spherical")
    parser.add_argument("--iterations", type=int, default=500, help="timed calls per cell (default 500)")


def run(args: argparse.Namespace) -> int:
    if args.iterations < 1:
        raise ValueError("--iterations must be at least 1")
    profile = load_profile(args.profile)
    rng = np.random.default_rng(0)
    print(f"{args.profile}: preprocessing to {profile.preprocess.width}x{profile.preprocess.height}, ms (p50 / p99)")
    print(f"{'camera':>10s} " + " ".join(f"{name:>15s}" for name in INTERPOLATION))
    for width, height in SIZES:
        frame = _frame(rng, profile.camera.frame_format, width, height)
        cells = []
        for name in INTERPOLATION:
            spec = replace(profile.preprocess, interpolation=name)
            cells.append(_time(preprocessor_for(spec, profile.camera.frame_format), frame, args.iterations))
        print(f"{width:>5d}x{height:<4d} " + " ".join(f"{cell:>15s}" for cell in cells))
    if isinstance(profile.preprocess, ImagePreprocess):
        _standardisations(profile.preprocess, profile.camera.width, profile.camera.height, rng, args.iterations)
    return 0


def _frame(rng: np.random.Generator, fmt: CameraFormat, width: int, height: int) -> np.ndarray:
    """Random pixels of the camera's format: colour, or depth up to 20 m in the format's unit."""
    if fmt.colour:
        return rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    depth_m = rng.uniform(0.0, 20.0, (height, width))
    return (depth_m * 1000).astype(fmt.dtype) if fmt.depth_unit == "mm" else depth_m.astype(fmt.dtype)


def _standardisations(
    spec: ImagePreprocess, width: int, height: int, rng: np.random.Generator, iterations: int
) -> None:
    """Each standardisation the spec's colour allows, at the profile's camera size and filter."""
    frame = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    modes: tuple[Standardise, ...] = ("dataset", "frame")
    if spec.color == "yuv":
        modes += CHROMA_STANDARDISE
    print(f"standardise, from the profile's {width}x{height} with {spec.interpolation}, ms (p50 / p99)")
    for mode in modes:
        cell = _time(ImagePreprocessor(replace(spec, standardise=mode)), frame, iterations)
        print(f"{mode:>12s} {cell:>15s}")


def _time(preprocess: FramePreprocessor, frame: np.ndarray, iterations: int) -> str:
    for _ in range(20):
        preprocess(frame)
    samples = np.empty(iterations)
    for i in range(iterations):
        start = time.perf_counter_ns()
        preprocess(frame)
        samples[i] = time.perf_counter_ns() - start
    p50, p99 = np.percentile(samples / 1e6, (50, 99))
    return f"{p50:6.3f} / {p99:6.3f}"
