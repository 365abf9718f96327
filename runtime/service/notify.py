"""The systemd notify protocol (sd_notify(3)), spoken directly: one datagram per message.

Without $NOTIFY_SOCKET every call is a no-op, so the same code runs by hand and under systemd.
A message that cannot be sent is never an exception (the robot must keep driving), but it is
counted, and its cause is logged once and kept for the report.
"""

import logging
import os
import socket
import time
from collections.abc import Callable, MutableMapping
from typing import Any

log = logging.getLogger("navrun")


class Notifier:
    def __init__(self, address: str | None) -> None:
        """address: $NOTIFY_SOCKET, a socket path or an abstract name starting with '@'."""
        self.address = address
        self.sent = 0
        self.errors = 0
        self.last_error = ""
        self._socket: socket.socket | None = None
        if address:
            self._socket = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            # Never wait for a busy service manager: a full queue would otherwise block sendto,
            # and with it the control loop. Such a message is dropped and counted instead.
            self._socket.setblocking(False)
            self._target = "\0" + address[1:] if address.startswith("@") else address

    @classmethod
    def from_environment(cls, environ: MutableMapping[str, str] = os.environ) -> "Notifier":
        """Takes $NOTIFY_SOCKET out of the environment, so the world and controller processes
        navrun starts never speak for it."""
        return cls(environ.pop("NOTIFY_SOCKET", None))

    @property
    def enabled(self) -> bool:
        return self._socket is not None

    def send(self, *fields: str) -> bool:
        """Send `KEY=value` fields as one message; True if it went out (False when off)."""
        if self._socket is None:
            return False
        try:
            self._socket.sendto("\n".join(fields).encode(), self._target)
        except OSError as exc:
            self.errors += 1
            if not self.last_error:
                log.warning("cannot notify systemd at %s: %s (counted in the report)", self.address, exc)
            self.last_error = f"{type(exc).__name__}: {exc}"
            return False
        self.sent += 1
        return True

    def ready(self, status: str) -> bool:
        return self.send("READY=1", f"STATUS={status}")

    def status(self, text: str) -> bool:
        return self.send(f"STATUS={text}")

    def stopping(self) -> bool:
        return self.send("STOPPING=1", "STATUS=stopping: safe stop, then the report")

    def close(self) -> None:
        if self._socket is not None:
            self._socket.close()
            self._socket = None

    def report(self) -> dict[str, Any]:
        return {"socket": self.address, "sent": self.sent, "errors": self.errors, "last_error": self.last_error}


def watchdog_interval_ns(environ: MutableMapping[str, str] = os.environ, pid: int | None = None) -> int | None:
    """Half of $WATCHDOG_USEC, the ping interval sd_watchdog_enabled(3) recommends; None when
    systemd expects no pings from this process. Takes both variables out of the environment."""
    usec = environ.pop("WATCHDOG_USEC", None)
    owner = environ.pop("WATCHDOG_PID", None)
    if not usec or (owner and owner != str(os.getpid() if pid is None else pid)):
        return None
    try:
        interval = int(usec) * 1000 // 2
    except ValueError:
        log.warning("ignoring WATCHDOG_USEC=%r: not a number of microseconds", usec)
        return None
    return interval if interval > 0 else None


class Watchdog:
    """WATCHDOG=1 after a completed tick, at most once per interval.

    Only the control loop calls tick_completed(), after a whole tick: a loop that hangs anywhere
    inside a tick stops the pings, whatever other threads still run, and systemd restarts navrun.
    """

    def __init__(
        self, notifier: Notifier, interval_ns: int | None, clock: Callable[[], int] = time.monotonic_ns
    ) -> None:
        self.notifier = notifier
        self.interval_ns = interval_ns if notifier.enabled else None
        self.pings = 0
        self._clock = clock
        self._last_ns: int | None = None

    def tick_completed(self) -> None:
        if self.interval_ns is None:
            return
        now = self._clock()
        if self._last_ns is not None and now - self._last_ns < self.interval_ns:
            return
        self._last_ns = now
        if self.notifier.send("WATCHDOG=1"):
            self.pings += 1
