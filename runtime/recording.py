"""Reading a navrun recording back: its profile, its models, and its ticks with their frames.

The recorder writes each tick's frame just before the tick, from one writer thread, so in file
order a tick that inferred a frame comes right after that frame's message.
"""

import base64
import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader

from profiles import Profile, ProfileError
from profiles.validate import build_dataclass
from runtime.record_schema import CHANNELS, GOAL_ATTACHMENT, META_MODEL, META_RUN

FRAME_TOPICS = [CHANNELS["camera"].topic, CHANNELS["raw_frame"].topic]


class RecordingError(ValueError):
    """A file that is not a navrun recording, or one that cannot be read; one line, exit 2."""


@dataclass(frozen=True)
class RecordedModel:
    name: str
    path: Path
    sha256: str


@dataclass(frozen=True)
class RecordedTick:
    fields: dict[str, Any]
    pixels: np.ndarray | None  # the frame this tick inferred, decoded; None if it inferred none


class Recording:
    def __init__(self, path: Path) -> None:
        if not path.is_file():
            raise RecordingError(f"{path}: no such recording")
        self.path = path
        metadata: dict[str, dict[str, str]] = {}
        try:
            with path.open("rb") as stream:
                reader = make_reader(stream)
                for record in reader.iter_metadata():
                    metadata[record.name] = dict(record.metadata)
                goals = [a.data for a in reader.iter_attachments() if a.name == GOAL_ATTACHMENT]
                summary = reader.get_summary()
        except (McapError, OSError, ValueError) as exc:
            raise RecordingError(f"{path}: not a readable MCAP file ({exc})") from exc
        if META_RUN not in metadata:
            raise RecordingError(f"{path}: an MCAP file, but not a navrun recording (no {META_RUN!r} metadata)")
        run = metadata[META_RUN]
        try:
            self.profile: Profile = build_dataclass(Profile, json.loads(run["profile_json"]), str(path), ProfileError)
        except (KeyError, json.JSONDecodeError) as exc:
            raise RecordingError(f"{path}: its profile metadata is unreadable ({exc})") from exc
        self.frame_codec = run.get("frame_codec", "")
        self.goal_png: bytes | None = goals[0] if goals else None
        self.models = [
            RecordedModel(name.removeprefix(META_MODEL), Path(fields["path"]), fields["sha256"])
            for name, fields in metadata.items()
            if name.startswith(META_MODEL)
        ]
        counts = {} if summary is None or summary.statistics is None else summary.statistics.channel_message_counts
        topics = {} if summary is None else {cid: ch.topic for cid, ch in summary.channels.items()}
        self.tick_count = sum(n for cid, n in counts.items() if topics.get(cid) == CHANNELS["tick"].topic)

    def ticks(self) -> Iterator[RecordedTick]:
        """Every recorded tick in order, with the frame it inferred."""
        wanted = {*FRAME_TOPICS, CHANNELS["tick"].topic}
        frame: np.ndarray | None = None
        with self.path.open("rb") as stream:
            for _, channel, message in make_reader(stream).iter_messages(topics=wanted, log_time_order=False):
                data = json.loads(message.data)
                if channel.topic in FRAME_TOPICS:
                    frame = _decode(channel.topic, data, self.path)
                    continue
                inferred = data["frame_seq"] is not None
                if inferred and frame is None:
                    raise RecordingError(f"{self.path}: tick {data['tick']} inferred a frame that is not recorded")
                yield RecordedTick(data, frame if inferred else None)
                frame = None

    def frames(self) -> Iterator[tuple[int, np.ndarray]]:
        """Every recorded frame in order, with its capture time on the recording's log clock."""
        with self.path.open("rb") as stream:
            for _, channel, message in make_reader(stream).iter_messages(topics=FRAME_TOPICS):
                data = json.loads(message.data)
                yield _stamp_ns(data), _decode(channel.topic, data, self.path)


def _stamp_ns(message: dict[str, Any]) -> int:
    return int(message["timestamp"]["sec"]) * 1_000_000_000 + int(message["timestamp"]["nsec"])


def _decode(topic: str, message: dict[str, Any], path: Path) -> np.ndarray:
    if topic == CHANNELS["raw_frame"].topic:
        dtype = np.dtype(message["dtype"]).newbyteorder("<")
        return (
            np.frombuffer(base64.b64decode(message["data"]), dtype).reshape(message["shape"]).astype(message["dtype"])
        )
    buffer = np.frombuffer(base64.b64decode(message["data"]), np.uint8)
    pixels = cv2.imdecode(buffer, cv2.IMREAD_UNCHANGED)
    if pixels is None:
        raise RecordingError(f"{path}: a {message.get('format')} frame does not decode")
    return pixels
