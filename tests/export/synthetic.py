"""Generated datasets for the export tests: upward 'fisheye' frames whose heading is visible."""

from pathlib import Path

import cv2
import numpy as np

from export.data import Sample, write_dataset


def fisheye_frame(rng: np.random.Generator, size: int = 161) -> np.ndarray:
    """A textured disc with a bright wedge at the bottom: the straight-ahead heading (class K)."""
    image = np.zeros((size, size, 3), np.uint8)
    centre = (size // 2, size // 2)
    cv2.circle(image, centre, size // 2 - 2, (60, 70, 80), -1)
    noise = rng.integers(0, 40, (size, size, 3), dtype=np.uint8)
    image = cv2.add(image, noise)
    for _ in range(5):
        point = tuple(int(v) for v in rng.integers(20, size - 20, 2))
        cv2.circle(image, point, int(rng.integers(3, 8)), tuple(int(v) for v in rng.integers(0, 255, 3)), -1)
    cv2.ellipse(image, centre, (size // 2 - 4, size // 2 - 4), 90, -12, 12, (0, 230, 255), -1)
    return image


def write_fisheye_dataset(folder: Path, sequences: int, frames: int, k: int, seed: int = 0) -> list[Sample]:
    rng = np.random.default_rng(seed)
    (folder / "frames").mkdir(parents=True, exist_ok=True)
    samples = []
    for s in range(sequences):
        for f in range(frames):
            path = folder / "frames" / f"s{s}_f{f:03d}.png"
            cv2.imwrite(str(path), fisheye_frame(rng))
            samples.append(Sample(path, k, f"seq{s}"))
    write_dataset(folder, samples)
    return samples


def write_depth_dataset(folder: Path, sequences: int, frames: int, classes: int, seed: int = 0) -> list[Sample]:
    """Depth frames (16-bit mm) of a corridor whose far end shifts left or right with the class."""
    rng = np.random.default_rng(seed)
    (folder / "frames").mkdir(parents=True, exist_ok=True)
    samples = []
    for s in range(sequences):
        for f in range(frames):
            label = int(rng.integers(0, classes))
            depth = np.full((480, 640), 2000, np.uint16)
            x = 40 + label * (560 // max(1, classes - 1))
            depth[:, max(0, x - 60) : x + 60] = 12000
            depth += rng.integers(0, 200, depth.shape, dtype=np.uint16)
            path = folder / "frames" / f"s{s}_f{f:03d}.png"
            cv2.imwrite(str(path), depth)
            samples.append(Sample(path, label, f"seq{s}"))
    write_dataset(folder, samples)
    return samples


def write_command_dataset(folder: Path, sequences: int, frames: int, seed: int = 0) -> list[Sample]:
    """First-person BGR frames (128 x 96) whose label is the previous command, which each sample carries."""
    rng = np.random.default_rng(seed)
    (folder / "frames").mkdir(parents=True, exist_ok=True)
    samples = []
    for s in range(sequences):
        previous = -1
        for f in range(frames):
            label = int(rng.integers(0, 3)) if previous < 0 else previous
            path = folder / "frames" / f"s{s}_f{f:03d}.png"
            cv2.imwrite(str(path), rng.integers(0, 255, (96, 128, 3), dtype=np.uint8))
            samples.append(Sample(path, label, f"seq{s}", previous))
            previous = label if rng.random() < 0.8 else int(rng.integers(0, 3))
    write_dataset(folder, samples)
    return samples
