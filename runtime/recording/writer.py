"""`--record FILE.mcap`: every tick of a run in an MCAP log that Foxglove opens and `navrun replay` reruns.

The control thread only hands references to a bounded queue, after the tick: it never encodes,
never waits on the disk, and never blocks. When the queue is full the tick's record is dropped,
and counted. A writer thread encodes and writes. Its work is in C calls of a millisecond or less
each (OpenCV's encoders, which let go of the GIL; json, base64 and zstd), so it never holds the
control thread off the GIL for long.

Frames are lossless by default (PNG), so that a replay with the same model makes bit-identical
commands; JPEG makes logs about a third the size, and a replay of them is no longer exact.
Frames that are no image (an event camera's voxel grids, float32 depth) are recorded raw.
Channels and fields: docs/record.md.

A run may end by a kill or a power cut, not only by a stop. The metadata (profile, models,
contracts) is on disk before the first tick, and the writer closes its chunk and syncs the file
every SYNC_EVERY_S, so a cut loses at most that much of the end, and a reader takes the rest.
"""

import json
import logging
import os
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from mcap.writer import CompressionType, Writer

from profiles import Profile
from runtime.capture.camera import FrameSpec
from runtime.loop import ControlLoop
from runtime.pipeline import Pipeline
from runtime.recording.messages import COUNTED_AS, TickRecord, log_message, tick_fields, tick_messages
from runtime.recording.schema import (
    CHANNELS,
    FRAME_CODECS,
    GOAL_ATTACHMENT,
    META_MODEL,
    META_RUN,
    Channel,
)
from runtime.report import sha256_of

QUEUE_BYTES = 64 * 1024 * 1024  # frames waiting to be written: 5.5 s of 202x202 colour at 100 fps
CLOSE_TIMEOUT_S = 10.0  # to write out a full queue: about 1.2 s of PNG encoding here
SYNC_EVERY_S = 1.0  # the most of a recording a kill or a power cut can lose
CHUNK_BYTES = 1024 * 1024  # a chunk is written out sooner once it holds this much


@dataclass(frozen=True)
class LogRecord:
    log_ns: int
    level: int
    message: str
    file: str
    line: int


class Recorder:
    """A TickObserver (runtime/drive.py) that writes each tick to FILE.mcap."""

    def __init__(
        self,
        path: Path,
        profile: Profile,
        pipeline: Pipeline | None,
        codec: str,
        clock: Callable[[], int],
        goal_image: Path | None = None,
        queue_bytes: int = QUEUE_BYTES,
    ) -> None:
        """clock: the loop's. Log times are on it, from the wall-clock time the recording began, so
        Foxglove shows the drive at the time it happened, and a lockstep run at its world's pace.
        pipeline: None for a drive by hand with no model yet (runtime/teleop/decider.py).
        goal_image: the target view a goal model steers towards, attached so a replay has it.
        queue_bytes: how many frames' worth may wait for the writer."""
        if codec not in FRAME_CODECS:
            raise ValueError(f"--record-codec {codec}: choose one of {', '.join(FRAME_CODECS)}")
        frames = profile.camera.frame_format
        if codec == "jpeg" and not frames.colour:
            raise ValueError("--record-codec jpeg: only colour frames can be JPEG; depth is kept as 16-bit PNG")
        goal_png = None if goal_image is None else _as_png(goal_image)
        self.path = path
        self._codec = codec if frames.recorded_as_image else "raw"
        self._clock = clock
        self._offset_ns = time.time_ns() - clock()
        self._stream = path.open("wb")
        self._writer = Writer(self._stream, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="navrun")
        self._channels = {name: self._register(channel) for name, channel in CHANNELS.items()}
        self._writer.add_metadata(META_RUN, _run_metadata(profile, self._codec))
        for name, runner in [] if pipeline is None else pipeline.models:
            self._writer.add_metadata(
                f"{META_MODEL}{name}",
                {"path": str(runner.path), "sha256": sha256_of(runner.path), "contract": runner.contract.to_json()},
            )
        if goal_png is not None:
            now = time.time_ns()
            self._writer.add_attachment(now, now, GOAL_ATTACHMENT, "image/png", goal_png)
        self._sync()  # what a replay needs is on disk before the first tick
        self._synced_at = time.monotonic()
        spec = FrameSpec.of(profile.camera)
        frame_bytes = int(np.prod(spec.shape)) * spec.dtype.itemsize
        capacity = max(8, queue_bytes // frame_bytes)
        self._queue: queue.Queue[TickRecord | LogRecord | None] = queue.Queue(maxsize=capacity)
        self.dropped = {"ticks": 0, "log_messages": 0}
        self.written = {"ticks": 0, "frames": 0, "telemetry": 0, "log_messages": 0}
        self._telemetry_seen = 0
        self.paused = False  # the page's record switch: no ticks are written while it is off
        self._error: str | None = None
        self._log_handler = LogForwarder(self.offer_log)
        self._thread = threading.Thread(target=self._run, name="navrun-record", daemon=True)

    def start(self) -> None:
        """Before realtime settings: a thread started after them would inherit SCHED_FIFO."""
        logging.getLogger("navrun").addHandler(self._log_handler)
        self._thread.start()

    def close(self) -> None:
        """After the run: everything queued is written, then the file's index and summary. A
        writer stuck on a hung disk is left behind after CLOSE_TIMEOUT_S, so that navrun still
        exits; the file then has no index (the mcap tools can recover its messages)."""
        logging.getLogger("navrun").removeHandler(self._log_handler)
        deadline = time.monotonic() + CLOSE_TIMEOUT_S
        try:
            self._queue.put(None, timeout=CLOSE_TIMEOUT_S)
            self._thread.join(max(0.0, deadline - time.monotonic()))
        except queue.Full:
            pass
        if self._thread.is_alive():
            self._error = f"the writer did not finish within {CLOSE_TIMEOUT_S:g} s"
            logging.getLogger("navrun").error("recording to %s: %s; the file has no index", self.path, self._error)
            return
        try:
            self._writer.finish()
        finally:
            self._stream.close()

    # -- the control thread ------------------------------------------------------------------------
    def after_tick(self, loop: ControlLoop) -> None:
        if self.paused:
            return
        frame = loop.last_frame
        telemetry = None
        if loop.link.stats.telemetry_received != self._telemetry_seen and loop.link.telemetry is not None:
            self._telemetry_seen = loop.link.stats.telemetry_received
            telemetry = asdict(loop.link.telemetry)
        record = TickRecord(
            self._clock() + self._offset_ns,
            tick_fields(loop),
            None if frame is None else frame.pixels,
            0 if frame is None else frame.t_capture_ns + self._offset_ns,
            telemetry,
        )
        try:
            self._queue.put_nowait(record)
        except queue.Full:
            self.dropped["ticks"] += 1

    def offer_log(self, record: logging.LogRecord) -> None:
        entry = LogRecord(
            self._clock() + self._offset_ns, record.levelno, record.getMessage(), record.pathname, record.lineno
        )
        try:
            self._queue.put_nowait(entry)
        except queue.Full:
            self.dropped["log_messages"] += 1

    def report(self, loop: ControlLoop) -> dict[str, Any]:
        return {
            "record": {
                "path": str(self.path),
                "codec": self._codec,
                "queue_capacity": self._queue.maxsize,
                "written": dict(self.written),
                "dropped": dict(self.dropped),
                "error": self._error,
            }
        }

    # -- the writer thread -------------------------------------------------------------------------
    def _run(self) -> None:
        while True:
            try:
                item = self._queue.get(timeout=SYNC_EVERY_S)
            except queue.Empty:
                item = False  # nothing new: only the sync may be due
            if item is None:
                return
            if self._error is not None:
                continue  # the disk failed: the run goes on, and the report says why the log stops
            try:
                if item is not False:
                    self._write(item)
                if time.monotonic() - self._synced_at >= SYNC_EVERY_S:
                    self._sync()
                    self._synced_at = time.monotonic()
            except (OSError, cv2.error) as exc:
                self._error = str(exc)
                logging.getLogger("navrun").error("recording to %s stopped: %s", self.path, exc)

    def _sync(self) -> None:
        """The chunk in progress closed and written, and the file on the disk, not only in its cache."""
        self._writer.flush()
        os.fdatasync(self._stream.fileno())

    def _write(self, item: TickRecord | LogRecord) -> None:
        if isinstance(item, LogRecord):
            self._add("log", item.log_ns, log_message(item.log_ns, item.level, item.message, item.file, item.line))
            self.written["log_messages"] += 1
            return
        for channel, log_ns, message in tick_messages(item, self._codec):
            self._add(channel, log_ns, message)
            self.written[COUNTED_AS[channel]] += 1

    def _register(self, channel: Channel) -> int:
        schema = self._writer.register_schema(channel.schema, "jsonschema", json.dumps(channel.json_schema).encode())
        return self._writer.register_channel(channel.topic, "json", schema)

    def _add(self, channel: str, log_ns: int, message: dict[str, Any]) -> None:
        self._writer.add_message(self._channels[channel], log_ns, json.dumps(message).encode(), log_ns)


class LogForwarder(logging.Handler):
    """navrun's log lines (supervisor transitions, faults) at INFO and above, handed to offer,
    which must not wait: the recording's queue, Foxglove live's channel."""

    def __init__(self, offer: Callable[[logging.LogRecord], None]) -> None:
        super().__init__(logging.INFO)
        self._offer = offer

    def emit(self, record: logging.LogRecord) -> None:
        self._offer(record)


def _as_png(path: Path) -> bytes:
    pixels = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    ok, data = (False, None) if pixels is None else cv2.imencode(".png", pixels)
    if not ok or data is None:
        raise ValueError(f"--record: the goal image {path} does not read as an image")
    return data.tobytes()


def _run_metadata(profile: Profile, codec: str) -> dict[str, str]:
    return {"profile": profile.name, "profile_json": json.dumps(asdict(profile), default=str), "frame_codec": codec}
