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
from collections.abc import Callable
from typing import Any

import serial

_FIONREAD_ARG = struct.pack("I", 0)
READ_CHUNK = 4096
MAX_POLL_BYTES = 65536  # at most this much per poll: 0.7 s of a 921600-baud line
ARRIVAL_POLL_S = 0.0001


class PortIO:
    def __init__(self, port: Any, write_timeout_s: float) -> None:
        self.port = port
        self.write_timeout_s = write_timeout_s
        fd = getattr(port, "fd", None)
        self._fd: int | None = fd if isinstance(fd, int) else None
        self.bytes_read = 0  # on this port, since it was opened
        self.bytes_written = 0
        self._tty_name: str | None = None

    @property
    def tty_name(self) -> str:
        """The tty's path (/dev/pts/N for a pty), or '' for a port that is no tty."""
        if self._tty_name is None:
            try:
                self._tty_name = "" if self._fd is None else os.ttyname(self._fd)
            except OSError:
                self._tty_name = ""
        return self._tty_name

    def arrived(self) -> int:
        """Bytes read so far, and those waiting to be read in the tty's queue."""
        return self.bytes_read + (0 if self._fd is None else bytes_waiting(self._fd))

    def read_available(self) -> bytes:
        """What has arrived, without waiting. Raises SerialException or OSError if the device is gone."""
        if self._fd is None:
            data: bytes = self.port.read(READ_CHUNK)
            self.bytes_read += len(data)
            return data
        waiting = bytes_waiting(self._fd)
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
        self.bytes_read += total
        return b"".join(chunks)

    def write(self, frame: bytes) -> None:
        """Write all of frame within write_timeout_s, or raise SerialTimeoutException."""
        if self._fd is None:
            self.port.write(frame)
            self.bytes_written += len(frame)
            return
        view = memoryview(frame)
        deadline: float | None = None
        while view:
            with contextlib.suppress(BlockingIOError):
                written = os.write(self._fd, view)
                self.bytes_written += written
                view = view[written:]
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


def bytes_waiting(fd: int) -> int:
    """What a tty's read queue holds (FIONREAD); raises OSError if the tty is gone."""
    return int(struct.unpack("I", fcntl.ioctl(fd, termios.FIONREAD, _FIONREAD_ARG))[0])


def pty_number(tty_name: str) -> int:
    """N of /dev/pts/N, or -1 for any other tty."""
    head, _, number = tty_name.rpartition("/")
    return int(number) if head == "/dev/pts" and number.isdigit() else -1


def await_arrival(arrived: Callable[[], int], expected: int, timeout_s: float) -> bool:
    """Until the bytes read and waiting on a tty reach expected: what the far end wrote has then
    all come through the kernel's worker, and one read gets it. False if timeout_s passed first."""
    deadline = time.monotonic() + timeout_s
    while arrived() < expected:
        if time.monotonic() > deadline:
            return False
        time.sleep(ARRIVAL_POLL_S)
    return True
