"""Non-blocking reads and bounded writes on an open pyserial port.

On POSIX ports both go to the raw file descriptor, which halves their cost: pyserial's write() waits
in select() after every write, even a complete one, and its read() selects before reading. A read
asks FIONREAD first: with VMIN=0 a tty read returns nothing both when the port is empty and when the
device is gone, but FIONREAD on a hung-up tty (USB unplug, pty closed) fails with EIO. It then reads
whatever is there, not only what FIONREAD counted: FIONREAD counts the tty's read queue, and bytes
the driver has handed to the tty but the kernel's worker has not yet moved there are not in it.
Right after the other end of a pty wrote, that was about half the time here; a read that finds the
queue empty waits for that worker, so reading until a read finds nothing returns them all.
Other URL handlers (loop://, socket://) go through pyserial.
"""

import contextlib
import fcntl
import os
import select
import struct
import termios
import time
from typing import Any

import serial

_FIONREAD_ARG = struct.pack("I", 0)
READ_CHUNK = 4096
MAX_POLL_BYTES = 65536  # at most this much per poll: 0.7 s of a 921600-baud line


class PortIO:
    def __init__(self, port: Any, write_timeout_s: float) -> None:
        self.port = port
        self.write_timeout_s = write_timeout_s
        fd = getattr(port, "fd", None)
        self._fd: int | None = fd if isinstance(fd, int) else None

    def read_available(self) -> bytes:
        """What has arrived, without waiting. Raises SerialException or OSError if the device is gone."""
        if self._fd is None:
            return self.port.read(READ_CHUNK)
        waiting = struct.unpack("I", fcntl.ioctl(self._fd, termios.FIONREAD, _FIONREAD_ARG))[0]
        chunks = []
        total = 0
        # Until a read finds nothing: only a read that finds the queue empty waits for the kernel's
        # worker, and a read that finds part of what had arrived (the worker moving the rest as it
        # reads) would leave the rest for the next poll. Bounded in bytes, not reads, so that a
        # device streaming without pause cannot hold the poll.
        while total < MAX_POLL_BYTES:
            try:
                chunk = os.read(self._fd, max(waiting, READ_CHUNK))
            except BlockingIOError:
                break
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            waiting = 0
        return b"".join(chunks)

    def write(self, frame: bytes) -> None:
        """Write all of frame within write_timeout_s, or raise SerialTimeoutException."""
        if self._fd is None:
            self.port.write(frame)
            return
        view = memoryview(frame)
        deadline: float | None = None
        while view:
            with contextlib.suppress(BlockingIOError):
                view = view[os.write(self._fd, view) :]
            if not view:
                return
            deadline = deadline or time.monotonic() + self.write_timeout_s
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([], [self._fd], [], left)[1]:
                raise serial.SerialTimeoutException(f"write timeout after {self.write_timeout_s * 1e3:.1f} ms")

    def discard_output(self) -> None:
        """Raises OSError if the device is gone: tcflush on a hung-up tty raises termios.error, which
        is not an OSError, and would otherwise escape every handler of a lost port."""
        try:
            self.port.reset_output_buffer()
        except termios.error as exc:
            raise OSError(*exc.args) from exc

    def close(self) -> None:
        self.port.close()
