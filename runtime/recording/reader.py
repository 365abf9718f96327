"""Reading a navrun recording back: its profile, its models, and its ticks with their frames.

The recorder writes each tick's frame just before the tick, from one writer thread, so in file
order a tick that inferred a frame comes right after that frame's message.

A recording cut short (a kill, a power cut) has no index and no summary at its end. It is read
record by record instead, up to the last complete one: its metadata comes first in the file, and
each chunk of messages is either whole, with its CRC, or not read at all (docs/record.md).
"""

import base64
import json
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import zstandard
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Message, Metadata
from mcap.stream_reader import StreamReader

from profiles import Profile, ProfileError
from profiles.validate import build_dataclass
from runtime.recording.schema import CHANNELS, GOAL_ATTACHMENT, META_MODEL, META_RUN

FRAME_TOPICS = [CHANNELS["camera"].topic, CHANNELS["raw_frame"].topic]
# What reading the record a cut runs through raises: the end of the file, a length or CRC that
# does not hold, compressed data that ends early.
UNREADABLE = (McapError, EOFError, ValueError, RuntimeError, struct.error, zstandard.ZstdError)


class RecordingError(ValueError):
    """A file that is not a navrun recording, or one that cannot be read; one line, exit 2."""


@dataclass(frozen=True)
class RecordedModel:
    name: str
    path: Path
    sha256: str


@dataclass(frozen=True)
class Cut:
    """Where a recording cut short stops: the end of its last complete record."""

    readable_bytes: int
    file_bytes: int
    ticks: int  # the ticks before it

    def line(self, path: Path) -> str:
        return (
            f"{path} was cut short: read {self.ticks} ticks, up to its last complete record "
            f"({self.readable_bytes:,} of {self.file_bytes:,} bytes)"
        )


@dataclass(frozen=True)
class RecordedTick:
    fields: dict[str, Any]
    pixels: np.ndarray | None  # the frame this tick inferred, decoded; None if it inferred none
    telemetry: dict[str, Any] | None = None  # the controller's newest telemetry before the tick


class Recording:
    def __init__(self, path: Path) -> None:
        if not path.is_file():
            raise RecordingError(f"{path}: no such recording")
        self.path = path
        self.cut: Cut | None = None  # set for a recording cut short
        try:
            metadata, goals, self.tick_count = self._indexed()
        except UNREADABLE as indexed_error:
            metadata, goals, self.cut = self._scanned(indexed_error)
            self.tick_count = self.cut.ticks
        except OSError as exc:
            raise RecordingError(f"{path}: cannot be read ({exc.strerror or exc})") from exc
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

    def _indexed(self) -> tuple[dict[str, dict[str, str]], list[bytes], int]:
        """A whole file, by its index and summary: the metadata, the goal images, the tick count."""
        with self.path.open("rb") as stream:
            reader = make_reader(stream)
            metadata = {record.name: dict(record.metadata) for record in reader.iter_metadata()}
            goals = [a.data for a in reader.iter_attachments() if a.name == GOAL_ATTACHMENT]
            summary = reader.get_summary()
        counts = {} if summary is None or summary.statistics is None else summary.statistics.channel_message_counts
        topics = {} if summary is None else {cid: ch.topic for cid, ch in summary.channels.items()}
        return metadata, goals, sum(n for cid, n in counts.items() if topics.get(cid) == CHANNELS["tick"].topic)

    def _scanned(self, indexed_error: Exception) -> tuple[dict[str, dict[str, str]], list[bytes], Cut]:
        """A file without a readable end, record by record up to the last complete one."""
        metadata: dict[str, dict[str, str]] = {}
        goals: list[bytes] = []
        ticks = 0
        records = RecordStream(self.path)
        for record in records:
            if isinstance(record, Metadata):
                metadata[record.name] = dict(record.metadata)
            elif isinstance(record, Attachment) and record.name == GOAL_ATTACHMENT:
                goals.append(record.data)
            elif isinstance(record, Message) and records.topics.get(record.channel_id) == CHANNELS["tick"].topic:
                ticks += 1
        if records.readable_bytes == 0:  # not even an MCAP header
            raise RecordingError(f"{self.path}: not a readable MCAP file ({indexed_error})")
        return metadata, goals, Cut(records.readable_bytes, self.path.stat().st_size, ticks)

    def ticks(self) -> Iterator[RecordedTick]:
        """Every recorded tick in order, with the frame it inferred and the telemetry read before it
        (the recorder writes a tick's telemetry after the tick)."""
        frame: np.ndarray | None = None
        telemetry: dict[str, Any] | None = None
        topics = {*FRAME_TOPICS, CHANNELS["tick"].topic, CHANNELS["telemetry"].topic}
        for topic, data in self._messages(topics):
            if topic == CHANNELS["telemetry"].topic:
                telemetry = data
                continue
            if topic in FRAME_TOPICS:
                frame = _decode(topic, data, self.path)
                continue
            inferred = data["frame_seq"] is not None
            if inferred and frame is None:
                raise RecordingError(f"{self.path}: tick {data['tick']} inferred a frame that is not recorded")
            yield RecordedTick(data, frame if inferred else None, telemetry)
            frame = None

    def frames(self) -> Iterator[tuple[int, np.ndarray]]:
        """Every recorded frame in order, with its capture time on the recording's log clock."""
        for topic, data in self._messages(set(FRAME_TOPICS)):
            yield _stamp_ns(data), _decode(topic, data, self.path)

    def _messages(self, topics: set[str]) -> Iterator[tuple[str, dict[str, Any]]]:
        """The messages on these topics in file order (the order they were written), decoded,
        up to the cut if there is one."""
        records = RecordStream(self.path)
        for record in records:
            if isinstance(record, Message) and (topic := records.topics.get(record.channel_id)) in topics:
                yield topic, json.loads(record.data)
        if records.error is not None and self.cut is None:  # a whole file, damaged inside
            raise RecordingError(f"{self.path}: unreadable after byte {records.readable_bytes:,} ({records.error})")


class RecordStream(Iterable[object]):
    """A file's records in order, chunks opened and their CRCs checked, up to the first that does
    not read whole; readable_bytes is then where the last whole one ends."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.topics: dict[int, str] = {}
        self.readable_bytes = 0
        self.error: Exception | None = None  # what the first record not read whole raised

    def __iter__(self) -> Iterator[object]:
        size = self.path.stat().st_size
        with self.path.open("rb") as stream:
            # No record of a cut file is longer than the file: a length read from garbage is refused.
            reader = StreamReader(stream, validate_crcs=True, record_size_limit=size)
            try:
                for record in reader.records:
                    if isinstance(record, Channel):
                        self.topics[record.id] = record.topic
                    # A chunk's records come out once the whole chunk is read, so this is past it.
                    self.readable_bytes = stream.tell()
                    yield record
            except UNREADABLE as exc:
                self.error = exc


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
