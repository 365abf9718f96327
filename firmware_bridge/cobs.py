"""Consistent Overhead Byte Stuffing: removes every 0x00 from a frame so that 0x00 can delimit frames."""

from firmware_bridge.errors import FramingError

_MAX_BLOCK = 254


def cobs_encode(data: bytes | bytearray) -> bytes:
    out = bytearray()
    # Each zero-free run becomes (length + 1, run); a code of 255 marks a full run with no zero after it.
    for run in bytes(data).split(b"\x00"):
        while len(run) >= _MAX_BLOCK:
            out.append(255)
            out += run[:_MAX_BLOCK]
            run = run[_MAX_BLOCK:]
        out.append(len(run) + 1)
        out += run
    return bytes(out)


def cobs_decode(data: bytes | bytearray) -> bytes:
    """Raises FramingError on a 0x00 inside the frame or a code byte that points past its end."""
    out = bytearray()
    i = 0
    n = len(data)
    while i < n:
        code = data[i]
        if code == 0:
            raise FramingError("0x00 inside a COBS frame")
        end = i + code
        if end > n:
            raise FramingError("COBS code byte points past the end of the frame")
        block = data[i + 1 : end]
        if 0 in block:
            raise FramingError("0x00 inside a COBS frame")
        out += block
        i = end
        if code != 255 and i < n:
            out.append(0)
    return bytes(out)
