"""A link's port over its life: opened on demand, and after a loss reopened no sooner than a backoff
that doubles from reconnect_min_ms to reconnect_max_ms, so that a vanished device costs the loop a
failed open now and then, never a tick's worth of retries. Both links (MotorLink, MavlinkLink) keep
their port with it, and reset what they know of the device when it says a port opened."""

import contextlib
from collections.abc import Callable
from typing import Protocol

import serial

from firmware_bridge.errors import LinkClosed
from firmware_bridge.port_io import PortIO

MS = 1_000_000


class PortKeeper:
    def __init__(
        self,
        opener: Callable[[], PortIO],
        on_open: Callable[[], None],
        counts: "OpenCounts",
        url: str,
        reconnect_min_ms: int,
        reconnect_max_ms: int,
    ) -> None:
        """opener: opens the port, or raises SerialException, OSError or ValueError. on_open: called
        after each open, the first included: the device behind the port may be another one now."""
        self._opener = opener
        self._on_open = on_open
        self._counts = counts
        self._url = url
        self._min_ns = reconnect_min_ms * MS
        self._max_ns = reconnect_max_ms * MS
        self._backoff_ns = self._min_ns
        self._next_attempt_ns = 0
        self._ever_open = False
        self._closed = False
        self.port: PortIO | None = None
        self.last_error = ""

    def ensure(self, now_ns: int) -> bool:
        """Whether a port is open now, opening one if a retry is due."""
        if self.port is not None:
            return True
        self.check_not_closed()
        return now_ns >= self._next_attempt_ns and self.open(now_ns)

    def check_not_closed(self) -> None:
        if self._closed:
            raise LinkClosed(f"link to {self._url!r} used after close()")

    def open(self, now_ns: int) -> bool:
        try:
            port = self._opener()
        except (serial.SerialException, OSError, ValueError) as exc:
            self._counts.open_failures += 1
            self.last_error = str(exc) or type(exc).__name__
            self._schedule_retry(now_ns)
            return False
        self.port = port
        self._backoff_ns = self._min_ns
        if self._ever_open:
            self._counts.reconnects += 1
        self._ever_open = True
        self._on_open()
        return True

    def lose(self, now_ns: int) -> None:
        """The device went away: the port is closed, and reopened once the backoff allows."""
        self._counts.disconnects += 1
        self.release()
        self._schedule_retry(now_ns)

    def release(self) -> None:
        if self.port is not None:
            with contextlib.suppress(serial.SerialException, OSError):
                self.port.close()
        self.port = None

    def close(self) -> None:
        self._closed = True
        self.release()

    def _schedule_retry(self, now_ns: int) -> None:
        self._next_attempt_ns = now_ns + self._backoff_ns
        self._backoff_ns = min(self._backoff_ns * 2, self._max_ns)


class OpenCounts(Protocol):
    """What PortKeeper counts: the fields of the links' LinkStats it writes."""

    open_failures: int
    disconnects: int
    reconnects: int
