"""A poll of a tty returns everything the far end wrote before it, however the kernel hands it over."""

import os
import pty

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
