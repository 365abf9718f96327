"""--live: the channels `--record` writes, published as the robot runs over the Foxglove SDK's
WebSocket server, so Foxglove shows a running robot as it shows a recording.

The control thread builds a tick's fields (numbers and references, as the recorder does) only while
a Foxglove client is subscribed, and hands them to a bounded queue without waiting: a full queue
drops the tick, counted. A publisher thread encodes the frames (JPEG for colour, PNG for depth,
raw for the rest), at most web.page_fps a second, and logs every message; the SDK's own threads
send them. The server offers no control (no services, no parameters): Foxglove only watches.
"""

import json
import logging
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import asdict
from typing import Any

from profiles import Profile
from runtime.loop import ControlLoop
from runtime.recording.messages import COUNTED_AS, TickRecord, log_message, tick_fields, tick_messages
from runtime.recording.schema import CHANNELS
from runtime.recording.writer import LogForwarder
from runtime.web import address

log = logging.getLogger("navrun")
QUEUE_ITEMS = 256
DEFAULT_PORT = 8765  # Foxglove's own default


def parse_live(spec: str) -> tuple[str, int]:
    try:
        import foxglove  # noqa: F401  (checked here, before anything starts)
    except ImportError:
        raise ValueError("--live needs the Foxglove SDK: pip install 'navrun[foxglove]'") from None
    return address.parse_address(spec, "--live")


class LiveFeed:
    """A TickObserver (runtime/drive.py)."""

    def __init__(self, profile: Profile, listen: tuple[str, int], clock: Callable[[], int]) -> None:
        self.host, self.port = listen
        self._clock = clock
        self._offset_ns = time.time_ns() - clock()  # Foxglove shows wall-clock time
        frames = profile.camera.frame_format
        self._codec = ("jpeg" if frames.colour else "png") if frames.recorded_as_image else "raw"
        self._frame_period_ns = round(1e9 / profile.web.page_fps)
        self._next_frame_ns = 0
        self._name = f"navrun {profile.name}"
        self._queue: queue.Queue[TickRecord | None] = queue.Queue(maxsize=QUEUE_ITEMS)
        self._server: Any = None
        self._channels: dict[str, Any] = {}
        self._telemetry_seen = 0
        self.published = dict.fromkeys(("ticks", "frames", "telemetry", "log_messages"), 0)
        self.dropped = 0
        self._handler = LogForwarder(self.offer_log)
        self._thread = threading.Thread(target=self._run, name="live", daemon=True)

    def start(self) -> "LiveFeed":
        """Before realtime settings, as the recorder: its threads must not inherit SCHED_FIFO."""
        import foxglove

        foxglove.set_log_level(logging.WARNING)  # its own lines (server started, client joined) only when they matter
        self._channels = {
            name: foxglove.Channel(
                channel.topic,
                schema=foxglove.Schema(
                    name=channel.schema, encoding="jsonschema", data=json.dumps(channel.json_schema).encode()
                ),
                message_encoding="json",
            )
            for name, channel in CHANNELS.items()
        }
        try:
            self._server = foxglove.start_server(name=self._name, host=self.host, port=self.port)
        except RuntimeError as exc:
            raise ValueError(f"--live {self.host}:{self.port}: {exc}") from None
        self.port = self._server.port
        self._thread.start()
        logging.getLogger("navrun").addHandler(self._handler)
        exposed = "" if address.is_loopback(self.host) else " (anyone who reaches this address can watch)"
        log.info("Foxglove live: ws://%s:%d%s", self.host, self.port, exposed)
        return self

    def close(self) -> None:
        logging.getLogger("navrun").removeHandler(self._handler)
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join(timeout=2.0)
        if self._server is not None:
            self._server.stop()
        for channel in self._channels.values():
            channel.close()

    @property
    def watched(self) -> bool:
        return any(channel.has_sinks() for channel in self._channels.values())

    # -- the control thread --------------------------------------------------------------------------
    def after_tick(self, loop: ControlLoop) -> None:
        if not self.watched:
            return
        now = self._clock()
        frame = loop.last_frame
        telemetry = None
        if loop.link.stats.telemetry_received != self._telemetry_seen and loop.link.telemetry is not None:
            self._telemetry_seen = loop.link.stats.telemetry_received
            telemetry = asdict(loop.link.telemetry)
        pixels = None
        if frame is not None and now >= self._next_frame_ns:
            self._next_frame_ns = max(self._next_frame_ns + self._frame_period_ns, now)
            pixels = frame.pixels
        tick = TickRecord(
            now + self._offset_ns,
            tick_fields(loop),
            pixels,
            0 if frame is None else frame.t_capture_ns + self._offset_ns,
            telemetry,
        )
        try:
            self._queue.put_nowait(tick)
        except queue.Full:
            self.dropped += 1

    def offer_log(self, record: logging.LogRecord) -> None:
        """navrun's log lines, as the recording's /navrun/log (the SDK's log call does not block)."""
        if self._channels and self._channels["log"].has_sinks():
            log_ns = time.time_ns()
            message = log_message(log_ns, record.levelno, record.getMessage(), record.pathname, record.lineno)
            self._channels["log"].log(message, log_time=log_ns)
            self.published["log_messages"] += 1

    def report(self, loop: ControlLoop) -> dict[str, Any]:
        return {"live": {"port": self.port, "published": dict(self.published), "dropped_ticks": self.dropped}}

    # -- the publisher thread ----------------------------------------------------------------------
    def _run(self) -> None:
        while True:
            tick = self._queue.get()
            if tick is None:
                return
            for channel, log_ns, message in tick_messages(tick, self._codec):
                self._channels[channel].log(message, log_time=log_ns)
                self.published[COUNTED_AS[channel]] += 1
