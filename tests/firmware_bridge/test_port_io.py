"""A poll of a tty returns everything the far end wrote before it, however the kernel hands it over."""

import os
import pty
import threading

import serial

from firmware_bridge import port_io
from firmware_bridge.port_io import PortIO


class PieceByPiece:
    """os.read as a pty gives it while its kernel worker is still moving the far end's bytes:
    each read finds only the next few, until they are all through."""

    def __init__(self, payload: bytes, piece: int) -> None:
        self.left = payload
        self.piece = piece

    def __call__(self, fd: int, n: int) -> bytes:
        if not self.left:
            raise BlockingIOError
        chunk, self.left = self.left[: self.piece], self.left[self.piece :]
        return chunk


def test_a_poll_reads_until_a_read_finds_nothing_however_many_reads_that_takes(monkeypatch):
    leader, follower = pty.openpty()
    try:
        port = serial.Serial(os.ttyname(follower), timeout=0)
        payload = bytes(range(256)) * 3
        monkeypatch.setattr(port_io.os, "read", PieceByPiece(payload, 16))
        assert PortIO(port, 0.1).read_available() == payload
        port.close()
    finally:
        os.close(leader)
        os.close(follower)


def test_a_device_that_never_stops_sending_cannot_hold_the_poll(monkeypatch):
    leader, follower = pty.openpty()
    try:
        port = serial.Serial(os.ttyname(follower), timeout=0)
        monkeypatch.setattr(port_io.os, "read", lambda fd, n: b"x" * 1000)
        read = len(PortIO(port, 0.1).read_available())
        assert port_io.MAX_POLL_BYTES <= read < port_io.MAX_POLL_BYTES + 1000
        port.close()
    finally:
        os.close(leader)
        os.close(follower)


def test_a_wait_for_arrival_ends_once_bytes_written_late_have_come_through_and_a_read_gets_them_all():
    """Lockstep's pty handshake: the far end says it wrote n bytes; they may still be on their way."""
    leader, follower = pty.openpty()
    try:
        port = serial.Serial(os.ttyname(follower), timeout=0)
        io = PortIO(port, 0.1)
        payload = bytes(range(200))
        writer = threading.Timer(0.05, lambda: [os.write(leader, payload[i : i + 10]) for i in range(0, 200, 10)])
        writer.start()
        assert port_io.await_arrival(io.arrived, len(payload), timeout_s=5.0)
        assert io.read_available() == payload and io.bytes_read == 200
        assert not port_io.await_arrival(io.arrived, 201, timeout_s=0.05)  # nothing more comes
        writer.join()
        port.close()
    finally:
        os.close(leader)
        os.close(follower)


def test_a_pty_is_known_by_its_number_and_any_other_tty_by_none():
    assert port_io.pty_number("/dev/pts/17") == 17
    assert port_io.pty_number("/dev/ttyUSB0") == -1 and port_io.pty_number("") == -1
