"""The C library's COBS and CRC (firmware_bridge/firmware/nav_frame.c), built with the strict
flags a firmware project would use, agree byte for byte with the Python implementation: on the
spec's vectors, on random bodies, and on random and mutated wire bytes."""

import ctypes

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_bridge.cobs import cobs_decode, cobs_encode
from firmware_bridge.crc import crc16_ccitt_false
from firmware_bridge.errors import FramingError

from .test_protocol_vectors import VECTORS

NO_ROOM = -3


def _buffer(data: bytes, size: int | None = None) -> ctypes.Array:
    buffer = (ctypes.c_uint8 * max(1, size if size is not None else len(data)))()
    ctypes.memmove(buffer, data, len(data))
    return buffer


def c_encode(c_lib, body: bytes, capacity: int | None = None) -> bytes | None:
    capacity = len(body) + len(body) // 254 + 1 if capacity is None else capacity
    out = _buffer(b"", capacity)
    written = c_lib.nav_cobs_encode(_buffer(body), len(body), out, capacity)
    return None if written == 0 else bytes(out[:written])


def c_decode(c_lib, frame: bytes, capacity: int = 512) -> bytes | int:
    out, length = _buffer(b"", capacity), ctypes.c_size_t(0)
    result = c_lib.nav_cobs_decode(_buffer(frame), len(frame), out, capacity, ctypes.byref(length))
    return bytes(out[: length.value]) if result == 0 else result


def py_decode(frame: bytes) -> bytes | None:
    try:
        return cobs_decode(frame)
    except FramingError:
        return None


def test_the_crc_check_value_and_every_vector(c_lib):
    assert c_lib.nav_crc16(_buffer(b"123456789"), 9, 0xFFFF) == 0x29B1
    for _, _, frame in VECTORS:
        body = cobs_decode(frame[:-1])
        assert c_encode(c_lib, body) == frame[:-1]
        assert c_decode(c_lib, frame[:-1]) == body


@settings(max_examples=300, deadline=None)
@given(body=st.binary(max_size=600))
def test_random_bodies_encode_decode_and_check_the_same_in_c_and_python(c_lib, body):
    assert c_encode(c_lib, body) == cobs_encode(body)
    assert c_decode(c_lib, cobs_encode(body), 1024) == body
    assert c_lib.nav_crc16(_buffer(body), len(body), 0xFFFF) == crc16_ccitt_false(body)


@pytest.mark.parametrize("runs", [[253], [254], [255], [254, 0], [508], [254, 254], [1, 254, 3], [300, 0, 254]])
def test_zero_free_runs_at_and_past_a_full_block(c_lib, runs):
    """COBS's edge: a block of 254 bytes has code 255 and no zero after it."""
    body = b"\x00".join(bytes((i % 255) + 1 for i in range(n)) for n in runs)
    assert c_encode(c_lib, body) == cobs_encode(body)
    assert c_decode(c_lib, cobs_encode(body), 1024) == body


@settings(max_examples=500, deadline=None)
@given(data=st.data())
def test_random_and_mutated_wire_bytes_are_accepted_or_refused_alike(c_lib, data):
    """A frame is either decoded to the same bytes by both, or refused by both."""
    _, _, frame = data.draw(st.sampled_from(VECTORS))
    wire = bytearray(frame[:-1])
    for _ in range(data.draw(st.integers(0, 3))):
        wire[data.draw(st.integers(0, len(wire) - 1))] ^= 1 << data.draw(st.integers(0, 7))
    for candidate in (bytes(wire), data.draw(st.binary(max_size=64))):
        expected, got = py_decode(candidate), c_decode(c_lib, candidate)
        assert got == expected if expected is not None else isinstance(got, int) and got < 0


def test_it_never_writes_past_the_capacity_it_is_given(c_lib):
    """Every capacity from none to enough, with guard bytes after it that must stay untouched."""
    body = bytes(range(1, 200))  # no zero: it encodes to one code byte and itself
    frame, guard = cobs_encode(body), b"\xaa" * 16
    length = ctypes.c_size_t(0)
    for capacity in range(len(frame) + 2):
        out = _buffer(guard * (capacity // 16 + 2))
        written = c_lib.nav_cobs_encode(_buffer(body), len(body), out, capacity)
        assert written == (len(frame) if capacity >= len(frame) else 0)
        assert bytes(out[capacity : capacity + 16]) == guard
        out = _buffer(guard * (capacity // 16 + 2))
        result = c_lib.nav_cobs_decode(_buffer(frame), len(frame), out, capacity, ctypes.byref(length))
        assert result == (0 if capacity >= len(body) else NO_ROOM)
        assert bytes(out[capacity : capacity + 16]) == guard
