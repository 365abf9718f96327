"""`navrun dataset from-recording`: drives recorded with `--record` (by hand in `navrun teleop`, or by
a network) as a training folder for `navrun train`: frames, labels.csv and dataset.json.

Each label is what was actually sent: the class of the profile nearest the command that went on the
wire (`nearest_class`). A frame is left out, and counted by why, when the robot was not being
driven: the supervisor was not ARMED or held (no DRIVE), the command was a stop (speed 0), the
controller said the robot stood still, or it came within after_stop_s of a safe stop. Every
recording must be of one profile and camera format; one cut short is read up to its last complete
record, and the dataset says how much of it that was. A drive that steered towards a goal view (the
goal profile's) has it in the recording; it is written as goals/<recording>.png, the goal of that
recording's frames, which `navrun train --arch goal` pairs them with.
"""

import hashlib
import math
import sys
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
from tqdm import tqdm

from export.data import DatasetError, Sample
from profiles import Profile
from runtime.recording.reader import Recording, RecordingError

FRAMES = "frames"
GOALS = "goals"


@dataclass(frozen=True)
class Rules:
    """Which ticks make samples; written into dataset.json, and from there into the model's contract."""

    min_speed_mps: float = 0.05  # the controller's measured speed below this is standing still
    after_stop_s: float = 1.0  # frames this soon after a safe stop are left out: the robot is recovering


def nearest_class(profile: Profile, steer_deg: float, speed_mps: float, lateral_mps: float) -> int:
    """The class whose steering (as a share of the profile's hardest turn) and speeds (as shares of
    its speed_mps) lie nearest the command's; of two equally near, the one that turns less."""
    hardest = max(abs(v) for v in profile.steering.classes_deg) or 1.0
    speed = profile.actuation.speed_mps or 1.0
    forward, lateral = profile.steering.speed_shares
    command = (steer_deg / hardest, speed_mps / speed, lateral_mps / speed)

    def distance(index: int) -> tuple[float, float]:
        point = (profile.steering.classes_deg[index] / hardest, forward[index], lateral[index])
        return math.dist(point, command), abs(profile.steering.classes_deg[index])

    return min(range(len(profile.steering.classes_deg)), key=distance)


@dataclass
class Built:
    samples: list[Sample]
    counts: Counter[str]
    recordings: list[dict[str, Any]]
    profile: Profile
    goals: dict[str, str]  # sequence -> its goal view, relative to the dataset folder


def samples_from_recordings(paths: Sequence[Path], out: Path, rules: Rules) -> Built:
    """Every usable frame of the recordings, written under out/frames, each with the class sent on
    the tick before (labels.csv's previous, for a network that takes it; -1 after a stop)."""
    if not paths:
        raise DatasetError("no recordings given")
    recordings = [_open(path) for path in paths]
    reference = recordings[0]
    for recording in recordings[1:]:
        _check_same(reference, recording)
    profile = reference.profile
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
    if recording.profile.camera.frame_format.events or recording.profile.camera.format == "depth32f_m":
        raise DatasetError(
            f"{path}: camera.format {recording.profile.camera.format}: datasets from recordings are of "
            "colour and 16-bit depth frames"
        )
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
    samples = []
    for tick in recording.ticks():
        progress.update()
        fields = tick.fields
        sent = fields.get("sent")
        since_stop_s = 0.0 if fields["action"] == "SAFE_STOP" else since_stop_s + period_s
        label = -1 if sent is None else nearest_class(profile, **_command(sent))
        why = _left_out(fields, tick.telemetry, sent, since_stop_s, rules, _turning_in_place(profile, sent))
        if tick.pixels is not None:
            counts["frames"] += 1
            if why:
                counts[why] += 1
            else:
                frame = out / FRAMES / f"{sequence}_{fields['tick']:07d}.png"
                if not cv2.imwrite(str(frame), tick.pixels):
                    raise DatasetError(f"{frame}: could not be written")
                samples.append(Sample(frame, label, sequence, previous))
        previous = label if sent is not None and sent["speed_mps"] > 0 else -1
    return samples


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
