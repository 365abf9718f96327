"""The controller's end of a real pseudo-terminal, behind a stable symlink that survives 'unplugging'.

The host opens the symlink like /dev/serial/by-id/...: a disconnect closes the pty (the host's reads
fail with EIO, as on a USB unplug) and removes the link; a reconnect makes a new pty and re-points it.
"""

import contextlib
import errno
import os
import tty
from pathlib import Path

from firmware_bridge.port_io import bytes_waiting, pty_number


class PtyPort:
    def __init__(self, link_path: Path) -> None:
        self.link_path = link_path
        self._master: int | None = None
        self._slave: int | None = None
        self.tx_overflow_bytes = 0
        self.pty = -1  # N of the slave's /dev/pts/N while open
        self.bytes_read = 0  # on this pty, since it was opened
        self.bytes_written = 0

    @property
    def is_open(self) -> bool:
        return self._master is not None

    def open(self) -> None:
        master, slave = os.openpty()
        # Raw at once: the default line discipline would echo our telemetry back and translate CR.
        tty.setraw(slave)
        os.set_blocking(master, False)
        # Holding the slave open keeps master reads from failing with EIO while no host is attached.
        self._master, self._slave = master, slave
        self.pty, self.bytes_read, self.bytes_written = pty_number(os.ttyname(slave)), 0, 0
        tmp = self.link_path.with_name(self.link_path.name + ".new")
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        tmp.symlink_to(os.ttyname(slave))
        tmp.replace(self.link_path)

    def close(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            self.link_path.unlink()
        for fd in (self._master, self._slave):
            if fd is not None:
                os.close(fd)
        self._master = self._slave = None
        self.pty = -1

    def read_available(self) -> bytes:
        if self._master is None:
            return b""
        chunks = []
        while True:
            try:
                chunk = os.read(self._master, 4096)
            except BlockingIOError:
                break
            except OSError as exc:
                if exc.errno == errno.EIO:  # no host attached
                    break
                raise
            if not chunk:
                break
            chunks.append(chunk)
            self.bytes_read += len(chunk)
        return b"".join(chunks)

    def arrived(self) -> int:
        """Bytes read so far, and those waiting to be read in the master's queue."""
        if self._master is None:
            return self.bytes_read
        return self.bytes_read + bytes_waiting(self._master)

    def write(self, data: bytes) -> None:
        """Best effort, like a UART TX FIFO: what does not fit is lost and counted."""
        if self._master is None or not data:
            return
        try:
            written = os.write(self._master, data)
        except BlockingIOError:
            written = 0
        except OSError as exc:
            if exc.errno != errno.EIO:
                raise
            written = 0
        self.bytes_written += written
        self.tx_overflow_bytes += len(data) - written
