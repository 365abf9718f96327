"""Byte-exact vectors: the table in docs/protocol.md is the source of truth."""

from dataclasses import fields
from pathlib import Path

import pytest

from firmware_bridge.cobs import cobs_decode, cobs_encode
from firmware_bridge.crc import crc16_ccitt_false
from firmware_bridge.errors import FramingError
from firmware_bridge.protocol import (
    MESSAGE_TYPES,
    Drive,
    StreamDecoder,
    decode_frame,
    encode_frame,
    schema_byte,
    schema_definition,
)

DOC = Path(__file__).resolve().parents[2] / "docs" / "protocol.md"
BY_NAME = {cls.__name__.upper(): cls for cls in MESSAGE_TYPES}


def _doc_vectors():
    text = DOC.read_text(encoding="utf-8")
    table = text.split("<!-- vectors:begin -->")[1].split("<!-- vectors:end -->")[0]
    rows = []
    for line in table.strip().splitlines()[2:]:
        name, seq, field_text, frame = (cell.strip().strip("`") for cell in line.strip("|").split("|"))
        values = dict(item.split("=") for item in field_text.split()) if field_text != "-" else {}
        message = BY_NAME[name](**{k: int(v) for k, v in values.items()})
        rows.append((message, int(seq), bytes.fromhex(frame)))
    return rows


VECTORS = _doc_vectors()


def test_the_doc_has_a_vector_for_every_message():
    assert {type(m) for m, _, _ in VECTORS} == set(MESSAGE_TYPES)


@pytest.mark.parametrize(("message", "seq", "frame"), VECTORS, ids=lambda v: getattr(v, "__name__", None))
def test_encode_matches_the_spec(message, seq, frame):
    assert encode_frame(message, seq) == frame


@pytest.mark.parametrize(("message", "seq", "frame"), VECTORS)
def test_decode_matches_the_spec(message, seq, frame):
    packet = decode_frame(frame[:-1])
    assert (packet.seq, packet.message) == (seq, message)


def test_schema_table_in_the_doc_matches_the_code():
    text = DOC.read_text(encoding="utf-8")
    for cls in MESSAGE_TYPES:
        row = f"| `{schema_definition(cls)}` | 0x{schema_byte(cls):02X} |"
        assert row in text, f"{cls.__name__} schema row missing or stale in docs/protocol.md"


def test_worked_example_in_the_doc():
    body = bytes.fromhex("30 01 07 a2 fe dc 05 96 00 40 e2 01 00 00 00")
    assert crc16_ccitt_false(body + bytes([0x9E])) == 0xF7EA
    assert "crc                0xf7ea" in DOC.read_text(encoding="utf-8")


def test_crc_check_value():
    assert crc16_ccitt_false(b"123456789") == 0x29B1


def test_crc_continues_across_pieces():
    assert crc16_ccitt_false(b"6789", crc16_ccitt_false(b"12345")) == 0x29B1


@pytest.mark.parametrize(
    ("raw", "encoded"),
    [
        (b"\x00", b"\x01\x01"),
        (b"\x00\x00", b"\x01\x01\x01"),
        (b"\x00\x11\x00", b"\x01\x02\x11\x01"),
        (b"\x11\x22\x00\x33", b"\x03\x11\x22\x02\x33"),
        (b"\x11\x22\x33\x44", b"\x05\x11\x22\x33\x44"),
        (b"\x11\x00\x00\x00", b"\x02\x11\x01\x01\x01"),
        (bytes(range(1, 255)), b"\xff" + bytes(range(1, 255)) + b"\x01"),
        (bytes(range(0, 255)), b"\x01\xff" + bytes(range(1, 255)) + b"\x01"),
        (bytes(range(1, 256)), b"\xff" + bytes(range(1, 255)) + b"\x02\xff"),
    ],
)
def test_cobs_reference_examples(raw, encoded):
    assert cobs_encode(raw) == encoded
    assert cobs_decode(encoded) == raw


def test_cobs_rejects_a_code_past_the_end():
    with pytest.raises(FramingError):
        cobs_decode(b"\x05\x11\x22")


def test_a_schema_mismatch_fails_the_crc():
    """A peer with another DRIVE layout computes another CRC, so the frame is rejected, not misread."""
    good = encode_frame(Drive(100, 200, 50, 0), 1)
    body = bytearray(cobs_decode(good[:-1]))
    wrong_schema = (schema_byte(Drive) + 1) & 0xFF
    crc = crc16_ccitt_false(bytes(body[:-2]) + bytes([wrong_schema]))
    body[-2:] = crc.to_bytes(2, "little")
    decoder = StreamDecoder()
    assert decoder.feed(cobs_encode(bytes(body)) + b"\x00") == []
    assert decoder.stats.crc_errors == 1


@pytest.mark.parametrize(
    ("mutate", "counter"),
    [
        (lambda b: bytes([0x10]) + b[1:], "bad_version"),
        (lambda b: bytes([0x31]) + b[1:], "unknown_flags"),
        (lambda b: b[:1] + b"\x7f" + b[2:], "unknown_ids"),
        (lambda b: b + b"\x55", "bad_lengths"),
        (lambda b: b[:3], "short_frames"),
    ],
)
def test_each_discard_reason_is_counted(mutate, counter):
    body = cobs_decode(encode_frame(Drive(1, 2, 3, 5), 4)[:-1])
    decoder = StreamDecoder()
    assert decoder.feed(cobs_encode(mutate(body)) + b"\x00") == []
    assert getattr(decoder.stats, counter) == 1
    assert decoder.stats.discarded == 1


def test_a_frame_of_another_version_is_discarded_and_its_version_noted():
    body = cobs_decode(encode_frame(Drive(1, 2, 3, 5), 4)[:-1])
    decoder = StreamDecoder()
    assert decoder.feed(cobs_encode(bytes([0x10]) + body[1:]) + b"\x00") == []
    assert (decoder.stats.bad_version, decoder.stats.foreign_version) == (1, 1)


def test_field_out_of_wire_range_is_a_framing_error():
    with pytest.raises(FramingError, match="wire range"):
        encode_frame(Drive(40000, 0, 10, 0), 0)


def test_every_message_field_is_an_int_on_the_wire():
    for message, _, _ in VECTORS:
        assert all(isinstance(getattr(message, f.name), int) for f in fields(message))
