"""Property tests of the streaming decoder under corruption and arbitrary input."""

from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_bridge.protocol import (
    MAX_ENCODED_FRAME,
    Arm,
    Drive,
    Estop,
    Event,
    Packet,
    StreamDecoder,
    Telemetry,
    encode_frame,
)

u8, u16, u32 = st.integers(0, 255), st.integers(0, 0xFFFF), st.integers(0, 0xFFFFFFFF)
i16, i32 = st.integers(-0x8000, 0x7FFF), st.integers(-(2**31), 2**31 - 1)

messages = st.one_of(
    st.builds(Drive, i16, i16, u16, u32),
    st.just(Arm()),
    st.builds(Estop, u8),
    st.builds(Telemetry, u8, u8, u8, u16, u16, u16, u16, u16, i16, i16, i32, i32, u32),
    st.builds(Event, u8, u8, u16, u32),
)
packets = st.lists(st.builds(Packet, u8, messages), min_size=1, max_size=12)


def _wire(sent: list[Packet]) -> bytes:
    return b"".join(encode_frame(p.message, p.seq) for p in sent)


def _is_subsequence(got: list[Packet], sent: list[Packet]) -> bool:
    remaining = iter(sent)
    return all(any(p == q for q in remaining) for p in got)


@given(packets, st.lists(st.integers(1, 64), max_size=20))
def test_round_trip_in_any_chunking(sent, cuts):
    wire = _wire(sent)
    decoder = StreamDecoder()
    got, start = [], 0
    for cut in cuts:
        got += decoder.feed(wire[start : start + cut])
        start += cut
    got += decoder.feed(wire[start:])
    assert got == sent
    assert decoder.stats.discarded == 0


@st.composite
def one_corruption(draw):
    sent = draw(packets)
    wire = bytearray(_wire(sent))
    position = draw(st.integers(0, len(wire) - 1))
    kind = draw(st.sampled_from(["flip", "replace", "drop", "insert"]))
    if kind == "flip":
        wire[position] ^= 1 << draw(st.integers(0, 7))
    elif kind == "replace":
        wire[position] = draw(st.integers(0, 255).filter(lambda b: b != wire[position]))
    elif kind == "drop":
        del wire[position]
    else:
        wire.insert(position, draw(st.integers(0, 255)))
    return sent, bytes(wire)


@settings(max_examples=500)
@given(one_corruption())
def test_one_bad_byte_loses_at_most_two_frames_and_forges_none(case):
    sent, wire = case
    got = StreamDecoder().feed(wire)
    assert _is_subsequence(got, sent), "decoder produced a packet that was not sent"
    assert len(got) >= len(sent) - 2


@settings(max_examples=300)
@given(st.lists(st.binary(max_size=300), max_size=30))
def test_arbitrary_input_never_raises_and_stays_bounded(chunks):
    decoder = StreamDecoder()
    for chunk in chunks:
        for packet in decoder.feed(chunk):
            assert isinstance(packet, Packet)
        assert decoder.buffered <= MAX_ENCODED_FRAME


@given(st.binary(min_size=1, max_size=400), packets)
def test_garbage_then_a_delimiter_resynchronises(garbage, sent):
    decoder = StreamDecoder()
    decoder.feed(garbage)
    got = decoder.feed(b"\x00" + _wire(sent))
    assert got == sent
