"""`navrun dataset from-recording`: drives recorded with `--record` (by hand in `navrun teleop`, or by
a network) as a training folder for `navrun train`: frames, labels.csv and dataset.json.

Each label is what was actually sent: the class of the profile nearest the command that went on the
wire (runtime/actuate.py: nearest_class). A frame is left out, and counted by why, when the robot
was not being driven: the supervisor was not ARMED or held (no DRIVE), the command was a stop
(speed 0), the controller said the robot stood still, or it came within after_stop_s of a safe
stop. Every recording must be of one profile and camera format; one cut short is read up to its
last complete record, and the dataset says how much of it that was. A drive that steered towards a
goal view (the goal profile's) has it in the recording; it is written as goals/<recording>.png,
the goal of that recording's frames, which `navrun train --arch goal` pairs them with.

A frame is named <recording>_<part>_<tick>: a part is a stretch of driving that no left-out frame
breaks (a tick without a new frame does not: the network skipped it too). An event camera's frames,
the voxel grids capture binned, are kept as .npz; `navrun train --arch event-path` trains the
path stage on each part in tick order (export/event_path_train.py).
"""

import hashlib
import math
import sys
import zipfile
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from tqdm import tqdm

from export.data import DatasetError, Sample
from profiles import Profile
from profiles.camera_format import CameraFormat
from runtime.actuate import nearest_class
from runtime.recording.reader import Recording, RecordingError

FRAMES = "frames"
GOALS = "goals"
VOXEL_KEY = "grid"  # the array's name in an event frame's .npz


@dataclass(frozen=True)
class Rules:
    """Which ticks make samples; written into dataset.json, and from there into the model's contract."""

    min_speed_mps: float = 0.05  # the controller's measured speed below this is standing still
    after_stop_s: float = 1.0  # frames this soon after a safe stop are left out: the robot is recovering


@dataclass
class Built:
    samples: list[Sample]
    counts: Counter[str]
    recordings: list[dict[str, Any]]
    profile: Profile
    goals: dict[str, str]  # sequence -> its goal view, relative to the dataset folder


def open_recordings(paths: Sequence[Path]) -> list[Recording]:
    """The recordings, all of one profile and camera format; a cut one says so and is kept."""
    if not paths:
        raise DatasetError("no recordings given")
    recordings = [_open(path) for path in paths]
    for recording in recordings[1:]:
        _check_same(recordings[0], recording)
    return recordings


def samples_from_recordings(recordings: Sequence[Recording], out: Path, rules: Rules) -> Built:
    """Every usable frame of the recordings (open_recordings'), written under out/frames, each with
    the class sent on the tick before (labels.csv's previous, for a network that takes it; -1 after
    a stop)."""
    profile = recordings[0].profile
    (out / FRAMES).mkdir(parents=True, exist_ok=True)
    counts: Counter[str] = Counter()
    samples: list[Sample] = []
    described = []
    goals = {}
    total = sum(r.tick_count for r in recordings)
    with tqdm(total=total, unit="tick", desc="dataset", disable=None) as progress:
        for recording in recordings:
            before, frames_before = len(samples), counts["frames"]
            samples += _samples(recording, out, rules, counts, progress)
            if counts["frames"] == frames_before:
                raise DatasetError(f"{recording.path}: no frames in it (was it recorded with --record?)")
            described.append(_described(recording, len(samples) - before))
            if recording.goal_png is not None:
                goal = Path(GOALS) / f"{recording.path.stem}.png"
                (out / GOALS).mkdir(exist_ok=True)
                (out / goal).write_bytes(recording.goal_png)
                goals[recording.path.stem] = str(goal)
    return Built(samples, counts, described, profile, goals)


def _open(path: Path) -> Recording:
    try:
        recording = Recording(path)
    except RecordingError as exc:
        raise DatasetError(str(exc)) from None
    if recording.cut is not None:
        tqdm.write(f"note: {recording.cut.line(path)}; keeping what it has", file=sys.stderr)
    return recording


def _check_same(reference: Recording, other: Recording) -> None:
    a, b = reference.profile, other.profile
    if a.name != b.name:
        raise DatasetError(f"{other.path}: a recording of profile {b.name!r}, and {reference.path} is of {a.name!r}")
    shape_a = (a.camera.format, a.camera.width, a.camera.height)
    shape_b = (b.camera.format, b.camera.width, b.camera.height)
    if shape_a != shape_b:
        raise DatasetError(
            f"{other.path}: camera {b.camera.format} {b.camera.width}x{b.camera.height}, and {reference.path}'s is "
            f"{a.camera.format} {a.camera.width}x{a.camera.height}"
        )


def _samples(recording: Recording, out: Path, rules: Rules, counts: Counter[str], progress: tqdm) -> list[Sample]:
    profile = recording.profile
    sequence = recording.path.stem
    period_s = 1.0 / profile.rate_hz
    since_stop_s = math.inf
    previous = -1
    frames = profile.camera.frame_format
    part, part_begun = 0, False  # a left-out frame ends a stretch of driving that has begun
    samples = []
    for tick in recording.ticks():
        progress.update()
        fields = tick.fields
        sent = fields.get("sent")
        since_stop_s = 0.0 if fields["action"] == "SAFE_STOP" else since_stop_s + period_s
        label = -1 if sent is None else nearest_class(profile.steering, profile.actuation, **_command(sent))
        why = _left_out(fields, tick.telemetry, sent, since_stop_s, rules, _turning_in_place(profile, sent))
        if tick.pixels is not None:
            counts["frames"] += 1
            if why:
                counts[why] += 1
                part, part_begun = part + part_begun, False
            else:
                frame = out / FRAMES / f"{sequence}_{part:03d}_{fields['tick']:07d}"
                samples.append(Sample(write_frame(frame, tick.pixels, frames), label, sequence, previous))
                part_begun = True
        previous = label if sent is not None and sent["speed_mps"] > 0 else -1
    return samples


def write_frame(stem: Path, pixels: np.ndarray, frames: CameraFormat) -> Path:
    """An image as PNG; float32 depth in metres as .npy; an event camera's voxel grid, as capture
    binned it, as compressed .npz (read_voxel_grid): its voxels are mostly empty, and a quarter of
    an hour of drives is 4 GB of them uncompressed, 150 MB compressed."""
    if frames.events:
        path = stem.with_suffix(".npz")
        # np.savez_compressed stamps the time into the archive; a fixed stamp keeps the dataset's
        # sha256 the same for the same recordings.
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
            member = zipfile.ZipInfo(f"{VOXEL_KEY}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            member.compress_type = zipfile.ZIP_DEFLATED
            with archive.open(member, "w") as stream:
                np.lib.format.write_array(stream, pixels, allow_pickle=False)
    elif not frames.recorded_as_image:
        path = stem.with_suffix(".npy")
        np.save(path, pixels)
    else:
        path = stem.with_suffix(".png")
        if not cv2.imwrite(str(path), pixels):
            raise DatasetError(f"{path}: could not be written")
    return path


def read_voxel_grid(path: Path) -> np.ndarray:
    """A voxel grid that write_frame wrote; DatasetError naming the file if it is none."""
    try:
        with np.load(path) as archive:
            return archive[VOXEL_KEY]
    except (OSError, ValueError, KeyError) as exc:
        raise DatasetError(f"{path}: not a voxel grid written by `navrun dataset from-recording` ({exc})") from None


def _command(sent: dict[str, Any]) -> dict[str, float]:
    return {"steer_deg": sent["steer_deg"], "speed_mps": sent["speed_mps"], "lateral_mps": sent["lateral_mps"]}


def _turning_in_place(profile: Profile, sent: dict[str, Any] | None) -> bool:
    """The command turns the robot on the spot, as a class of a base that can (goal's) does: no
    speed either way, and a steering at least half the smallest such class's."""
    if sent is None or sent["speed_mps"] or sent["lateral_mps"]:
        return False
    forward, lateral = profile.steering.speed_shares
    turns = [abs(deg) for deg, f, s in zip(profile.steering.classes_deg, forward, lateral, strict=True)
             if deg and not f and not s]  # fmt: skip
    return bool(turns) and abs(sent["steer_deg"]) >= min(turns) / 2


def _left_out(
    fields: dict[str, Any],
    telemetry: dict[str, Any] | None,
    sent: dict[str, Any] | None,
    since_stop_s: float,
    rules: Rules,
    turning_in_place: bool,
) -> str:
    """Why this tick's frame makes no sample ('' if it makes one). A turn on the spot moves the robot
    without speed, so neither it nor the controller's speed then says it stands still."""
    if fields["state"] != "ARMED":
        return "not armed"
    if fields["action"] != "DRIVE" or sent is None:
        return "held"
    if since_stop_s < rules.after_stop_s:
        return "after a safe stop"
    if turning_in_place:
        return ""
    if sent["speed_mps"] <= 0 and not sent["lateral_mps"]:
        return "held"  # the operator let go: the command was a stop
    moving_mm_s = 0 if telemetry is None else math.hypot(telemetry["speed_mm_s"], telemetry.get("lateral_mm_s", 0))
    if telemetry is not None and moving_mm_s / 1000 < rules.min_speed_mps:
        return "standing still"
    return ""


def _described(recording: Recording, samples: int) -> dict[str, Any]:
    digest = hashlib.sha256(recording.path.read_bytes()).hexdigest()
    return {
        "path": str(recording.path),
        "sha256": digest,
        "ticks": recording.tick_count,
        "samples": samples,
        "cut": None if recording.cut is None else recording.cut.line(recording.path),
        "models": [model.name for model in recording.models],
    }


def provenance(built: Built, rules: Rules, steps: dict[str, Any]) -> dict[str, Any]:
    """dataset.json: where the data came from and the rules it was chosen by."""
    return {
        "source": "recordings",
        "profile": built.profile.name,
        "camera_format": built.profile.camera.format,
        "recordings": built.recordings,
        "rules": {**asdict(rules), "label": "the class nearest the command sent (export/recording_dataset.py)"},
        "steps": steps,
        "left_out": {k: v for k, v in sorted(built.counts.items()) if k != "frames"},
        "frames_seen": built.counts["frames"],
        "samples": len(built.samples),
        "classes": dict(sorted(Counter(s.label for s in built.samples).items())),
        "steering_deg": list(built.profile.steering.classes_deg),
        "goals": built.goals,
    }
