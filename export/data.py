"""Dataset folders and the data preparation of the seed papers.

A dataset folder holds labels.csv with the columns frame,label,sequence: a frame path relative to
the folder, its class index, and the id of the recording it came from (splits never cut a
recording in two). A fourth column, previous, holds the class commanded on the tick before, for
a model with a previous_command input; -1 where there was none. Image frames are any format
OpenCV reads, loaded as BGR. Depth frames are 16-bit PNG in millimetres or .npy float32 in metres.
"""

import csv
import hashlib
import math
import random
from collections import Counter, defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from profiles.camera_format import FORMATS, CameraFormat
from runtime.contract import ImagePreprocess
from runtime.preprocess import ImagePreprocessor, blanked_pixels

LABELS = "labels.csv"
COLUMNS = ("frame", "label", "sequence")
PREVIOUS = "previous"  # the optional fourth column


class DatasetError(ValueError):
    """A dataset folder that cannot be read; the message names the file and line."""


@dataclass(frozen=True)
class Sample:
    frame: Path  # absolute
    label: int
    sequence: str
    previous: int = -1  # the class commanded on the tick before; -1: none


# -- reading and writing ---------------------------------------------------------------------------
def read_dataset(folder: Path) -> list[Sample]:
    path = folder / LABELS
    if not path.is_file():
        raise DatasetError(f"{folder}: no {LABELS} (columns: {','.join(COLUMNS)})")
    samples = []
    with path.open(newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        missing = [c for c in COLUMNS if c not in (reader.fieldnames or [])]
        if missing:
            raise DatasetError(f"{path}: missing column(s) {', '.join(missing)}; need {','.join(COLUMNS)}")
        for line, row in enumerate(reader, start=2):
            try:
                label = int(row["label"])
            except ValueError:
                raise DatasetError(f"{path}:{line}: label {row['label']!r} is not a class index") from None
            frame = folder / row["frame"]
            if not frame.is_file():
                raise DatasetError(f"{path}:{line}: frame {row['frame']!r} does not exist")
            try:
                previous = int(row.get(PREVIOUS) or -1)
            except ValueError:
                raise DatasetError(f"{path}:{line}: previous {row[PREVIOUS]!r} is not a class index or -1") from None
            samples.append(Sample(frame, label, row["sequence"], previous))
    if not samples:
        raise DatasetError(f"{path}: no samples")
    return samples


def write_dataset(folder: Path, samples: Iterable[Sample]) -> int:
    """Write labels.csv with frame paths relative to folder; returns the number of rows."""
    folder.mkdir(parents=True, exist_ok=True)
    samples = list(samples)
    with_previous = any(sample.previous >= 0 for sample in samples)
    with (folder / LABELS).open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow((*COLUMNS, PREVIOUS) if with_previous else COLUMNS)
        for sample in samples:
            row = (_relative(sample.frame, folder), sample.label, sample.sequence)
            writer.writerow((*row, sample.previous) if with_previous else row)
    return len(samples)


def _relative(frame: Path, folder: Path) -> str:
    try:
        return str(frame.resolve().relative_to(folder.resolve()))
    except ValueError:
        return str(frame.resolve())


def dataset_sha256(samples: Sequence[Sample]) -> str:
    """Hash of every (label, sequence, frame bytes), so a model names exactly the data it learned from."""
    digest = hashlib.sha256()
    for sample in sorted(samples, key=lambda s: (s.sequence, str(s.frame))):
        previous = f",{sample.previous}" if sample.previous >= 0 else ""  # so older datasets keep their hash
        digest.update(f"{sample.label},{sample.sequence},{sample.frame.name}{previous}\n".encode())
        digest.update(hashlib.sha256(sample.frame.read_bytes()).digest())
    return digest.hexdigest()


def load_image(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise DatasetError(f"{path}: OpenCV cannot read this image")
    return image


def load_depth(path: Path) -> np.ndarray:
    """uint16 millimetres from a 16-bit PNG, or float32 metres from .npy."""
    if path.suffix == ".npy":
        depth = np.load(path)
        if depth.ndim != 2:
            raise DatasetError(f"{path}: depth must be HxW, got shape {depth.shape}")
        return depth.astype(np.float32)
    depth = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if depth is None or depth.dtype != np.uint16 or depth.ndim != 2:
        raise DatasetError(f"{path}: expected a single-channel 16-bit PNG of millimetres")
    return depth


def frame_format(path: Path) -> CameraFormat:
    """A depth frame's format, by how it is stored: float metres in .npy, 16-bit mm in PNG."""
    return FORMATS["depth32f_m" if path.suffix == ".npy" else "depth16_mm"]


def split_by_sequence(samples: Sequence[Sample], val_fraction: float, seed: int) -> tuple[list[Sample], list[Sample]]:
    """Whole recordings go to one side, so validation never sees frames next to training frames.
    A recording's side is drawn from its name and the seed alone, so data that grows (a DAgger
    round's) leaves every earlier recording where it was, and a model trained on from one before
    is never validated on what it already learnt."""
    sequences = sorted({s.sequence for s in samples})
    if len(sequences) < 2:
        raise DatasetError(f"need at least 2 sequences to split by sequence, got {len(sequences)}")
    draws = {sequence: random.Random(f"{seed}/{sequence}").random() for sequence in sequences}
    val_ids = {sequence for sequence, draw in draws.items() if draw < val_fraction}
    # A few recordings may all fall on one side; both must have one.
    if not val_ids:
        val_ids = {min(sequences, key=draws.__getitem__)}
    elif len(val_ids) == len(sequences):
        val_ids.remove(max(sequences, key=draws.__getitem__))
    return [s for s in samples if s.sequence not in val_ids], [s for s in samples if s.sequence in val_ids]


def by_sequence(samples: Iterable[Sample]) -> dict[str, list[Sample]]:
    groups: dict[str, list[Sample]] = defaultdict(list)
    for sample in samples:
        groups[sample.sequence].append(sample)
    return groups


# -- "Uncalibrated Spherical Images": blur rejection, subsampling, rotation labels, sky mask ------------
def gradient_l1(gray: np.ndarray) -> np.ndarray:
    """|dJ/dx| + |dJ/dy| per pixel (the L1 norm of the gradient)."""
    image = gray.astype(np.float32)
    return np.abs(cv2.Sobel(image, cv2.CV_32F, 1, 0, ksize=3)) + np.abs(cv2.Sobel(image, cv2.CV_32F, 0, 1, ksize=3))


def relative_sharpness(frames: Sequence[np.ndarray], neighbourhood: int = 7, eps: float = 1e-6) -> np.ndarray:
    """Eq. 4-5: V_i = mean over pixels p of S_i,p / (sum_j S_j,p + eps), where S_i,p is the sum of
    gradient magnitudes over the neighbourhood of p. Over M frames the V_i sum to about 1, so a frame
    of average sharpness scores 1/M."""
    local = [
        cv2.boxFilter(gradient_l1(_gray(f)), cv2.CV_32F, (neighbourhood, neighbourhood), normalize=False)
        for f in frames
    ]
    stack = np.stack(local)
    relative = stack / (stack.sum(axis=0, keepdims=True) + eps)
    return relative.reshape(len(frames), -1).mean(axis=1)


def _gray(frame: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY) if frame.ndim == 3 else frame


def reject_blurry(
    samples: Sequence[Sample], group: int, threshold: float, load: Callable[[Path], np.ndarray] = load_image
) -> tuple[list[Sample], list[float]]:
    """Keep frames whose relative sharpness within each run of `group` consecutive frames of a
    sequence is at least threshold / group (threshold 1.0 = average sharpness). Returns the kept
    samples and every frame's score times its group size."""
    kept, scores = [], []
    for frames in by_sequence(samples).values():
        for start in range(0, len(frames), group):
            chunk = frames[start : start + group]
            if len(chunk) == 1:
                kept += chunk
                scores.append(1.0)
                continue
            sharpness = relative_sharpness([load(s.frame) for s in chunk]) * len(chunk)
            scores += sharpness.tolist()
            kept += [s for s, v in zip(chunk, sharpness, strict=True) if v >= threshold]
    return kept, scores


def subsample(samples: Sequence[Sample], fps_in: float, fps_out: float, seed: int) -> list[Sample]:
    """fps_out frames drawn at random without replacement from each second of each sequence."""
    if not 0 < fps_out <= fps_in:
        raise DatasetError(f"need 0 < fps_out <= fps_in, got {fps_out} and {fps_in}")
    rng = random.Random(seed)
    per_second = max(1, round(fps_out))
    kept = []
    for frames in by_sequence(samples).values():
        seconds: dict[int, list[Sample]] = defaultdict(list)
        for index, sample in enumerate(frames):
            seconds[int(index // fps_in)].append(sample)
        for second in sorted(seconds):
            pool = seconds[second]
            chosen = sorted(rng.sample(range(len(pool)), min(per_second, len(pool))))
            kept += [pool[i] for i in chosen]
    return kept


def rotate_about_centre(image: np.ndarray, angle_deg: float) -> np.ndarray:
    """Rotate counter-clockwise as displayed (OpenCV's sign) about the exact centre ((w-1)/2, (h-1)/2)."""
    height, width = image.shape[:2]
    matrix = cv2.getRotationMatrix2D(((width - 1) / 2, (height - 1) / 2), angle_deg, 1.0)
    return cv2.warpAffine(image, matrix, (width, height), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)


def heading_rotation_deg(k: int, step_deg: float) -> float:
    """Image rotation that turns a frame of class c into class c + k.

    The heading (straight ahead) is at the bottom of the upward fisheye image, and a feature at
    azimuth +a (to the left, REP 103) appears rotated clockwise by a. A frame whose best heading is
    k steps to the left is the straight-ahead frame with the world turned by k steps, that is
    rotated clockwise as displayed: a negative OpenCV angle.
    """
    return -k * step_deg


def offset_weights(k: int, spread: float) -> dict[int, float]:
    """P(offset) for synthesised labels, highest next to the true heading (the paper's 'inertia')."""
    return {offset: math.exp(-(offset**2) / (2 * spread**2)) for offset in range(-k, k + 1) if offset}


def synthesize_rotations(
    samples: Sequence[Sample], out: Path, k: int, per_frame: int, spread: float, seed: int
) -> list[Sample]:
    """Each labelled frame, plus per_frame rotated copies labelled label + offset (offsets drawn
    without replacement, weighted toward small turns); copies are written under out/frames."""
    rng = random.Random(seed)
    step = 90.0 / k
    weights = offset_weights(k, spread)
    (out / "frames").mkdir(parents=True, exist_ok=True)
    result = []
    for index, sample in enumerate(samples):
        image = load_image(sample.frame)
        result.append(sample)
        valid = {o: w for o, w in weights.items() if 0 <= sample.label + o <= 2 * k}
        for offset in _weighted_sample(rng, valid, per_frame):
            path = out / "frames" / f"{index:06d}_{offset:+d}.png"
            cv2.imwrite(str(path), rotate_about_centre(image, heading_rotation_deg(offset, step)))
            result.append(replace(sample, frame=path, label=sample.label + offset))
    return result


def _weighted_sample(rng: random.Random, weights: dict[int, float], count: int) -> list[int]:
    pool = dict(weights)
    chosen = []
    while pool and len(chosen) < count:
        pick = rng.choices(list(pool), weights=list(pool.values()))[0]
        chosen.append(pick)
        del pool[pick]
    return chosen


# -- "Self-Balancing Steering": class balancing ------------------------------------------------------
def balance_small_angles(
    samples: Sequence[Sample], steering_deg: Sequence[float], small_deg: float, seed: int
) -> list[Sample]:
    """Discard frames of the small-angle classes (|steer| <= small_deg) at random until none has more
    than the largest of the other classes."""
    counts = Counter(s.label for s in samples)
    small = {c for c, angle in enumerate(steering_deg) if abs(angle) <= small_deg}
    others = [n for c, n in counts.items() if c not in small]
    if not others:
        raise DatasetError(f"no class steers more than {small_deg} degrees: nothing to balance against")
    cap = max(others)
    rng = random.Random(seed)
    keep: set[int] = set()
    for label in counts:
        indices = [i for i, s in enumerate(samples) if s.label == label]
        keep.update(rng.sample(indices, min(cap, len(indices))) if label in small else indices)
    return [s for i, s in enumerate(samples) if i in keep]


def channel_stats(images: Iterable[np.ndarray], spec: ImagePreprocess) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Per-channel mean and std, after resize, colour conversion and /255, over the pixels not blanked."""
    identity = ImagePreprocessor(replace(spec, mean=(0.0, 0.0, 0.0), std=(1.0, 1.0, 1.0)))
    outside = ~blanked_pixels(spec)
    total = np.zeros(3)
    squares = np.zeros(3)
    count = 0
    for image in images:
        pixels = identity(image)[0][:, outside].astype(np.float64)
        total += pixels.sum(axis=1)
        squares += (pixels**2).sum(axis=1)
        count += pixels.shape[1]
    if count == 0:
        raise DatasetError("no frames to measure statistics on")
    mean = total / count
    std = np.sqrt(np.maximum(squares / count - mean**2, 1e-12))
    return tuple(float(v) for v in mean), tuple(float(v) for v in std)
