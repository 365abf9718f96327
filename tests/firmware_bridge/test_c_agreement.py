"""The C library agrees with the Python reference byte for byte: its encoder on every message, its
streaming decoder on random and mutated streams (the same packets, the same counters), and its
state machine on random sessions (the same bytes sent and the same history, step by step)."""

import ctypes
import random
from dataclasses import replace

from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_bridge import c_library as c
from firmware_bridge.protocol import (
    Arm,
    Disarm,
    Drive,
    Estop,
    Event,
    Message,
    Packet,
    StreamDecoder,
    Telemetry,
    encode_frame,
)
from firmware_bridge.simulator.firmwares import FIRMWARES

from .conftest import FirmwareHarness
from .test_protocol_properties import messages

C_MESSAGES = {Drive: "drive", Telemetry: "telemetry", Event: "event"}
CLASS_BY_ID = {cls.MSG_ID: cls for cls in (Drive, Arm, Disarm, Estop, Telemetry, Event)}


def to_c(packet: Packet) -> c.Packet:
    out = c.Packet(packet.message.MSG_ID, packet.seq)
    message = packet.message
    if isinstance(message, Estop):
        out.u.estop_reason = message.reason
    elif type(message) in C_MESSAGES:
        target = getattr(out.u, C_MESSAGES[type(message)])
        for name, _ in type(target)._fields_:
            setattr(target, name, getattr(message, name))
    return out


def from_c(packet: c.Packet) -> Packet:
    cls = CLASS_BY_ID[packet.msg_id]
    if cls is Estop:
        return Packet(packet.seq, Estop(packet.u.estop_reason))
    if cls in C_MESSAGES:
        fields = getattr(packet.u, C_MESSAGES[cls])
        return Packet(packet.seq, cls(**{name: getattr(fields, name) for name, _ in type(fields)._fields_}))
    return Packet(packet.seq, cls())


def c_decode_stream(lib, data: bytes) -> tuple[list[Packet], dict[str, int]]:
    decoder, packet, packets = c.Decoder(), c.Packet(), []
    lib.nav_decoder_init(ctypes.byref(decoder))
    for byte in data:
        if lib.nav_decoder_push(ctypes.byref(decoder), byte, ctypes.byref(packet)):
            packets.append(from_c(packet))
    return packets, {name: getattr(decoder.stats, name) for name, _ in c.DecodeStats._fields_}


def py_decode_stream(data: bytes) -> tuple[list[Packet], dict[str, int]]:
    decoder = StreamDecoder()
    packets = decoder.feed(data)
    return packets, {name: getattr(decoder.stats, name) for name, _ in c.DecodeStats._fields_}


all_messages = st.one_of(messages, st.just(Disarm()), st.builds(Drive, *[st.integers(-0x8000, 0x7FFF)] * 2,
                         st.integers(0, 0xFFFF), st.integers(0, 0xFFFFFFFF), st.integers(-0x8000, 0x7FFF)))  # fmt: skip


@settings(max_examples=400, deadline=None)
@given(message=all_messages, seq=st.integers(0, 255), version=st.integers(0, 15))
def test_every_message_encodes_to_the_same_bytes(c_lib, message: Message, seq: int, version: int):
    out = (ctypes.c_uint8 * 64)()
    written = c_lib.nav_encode_frame(ctypes.byref(to_c(Packet(seq, message))), version, out, len(out))
    assert bytes(out[:written]) == encode_frame(message, seq, version)


def test_encoding_never_writes_past_the_capacity_it_is_given(c_lib):
    frame = encode_frame(Telemetry(*range(13)), 9)
    guard = b"\xaa" * 8
    for capacity in range(len(frame) + 2):
        out = (ctypes.c_uint8 * (capacity + 8)).from_buffer_copy(b"\x55" * capacity + guard)
        written = c_lib.nav_encode_frame(ctypes.byref(to_c(Packet(9, Telemetry(*range(13))))), 3, out, capacity)
        assert written == (len(frame) if capacity >= len(frame) else 0)
        assert bytes(out[capacity:]) == guard


@settings(max_examples=400, deadline=None)
@given(
    sent=st.lists(st.tuples(st.integers(0, 255), all_messages), min_size=1, max_size=10),
    flips=st.lists(st.tuples(st.integers(0, 10_000), st.integers(0, 7)), max_size=6),
    garbage=st.binary(max_size=80),
    cut=st.integers(0, 10_000),
)
def test_the_stream_decoders_agree_on_mutated_streams(c_lib, sent, flips, garbage, cut):
    """The same packets, and the same count under every discard reason, foreign version included."""
    wire = bytearray(b"".join(encode_frame(m, s) for s, m in sent))
    for at, bit in flips:
        wire[at % len(wire)] ^= 1 << bit
    at = cut % (len(wire) + 1)
    stream = bytes(wire[:at]) + garbage + bytes(wire[at:])
    assert c_decode_stream(c_lib, stream) == py_decode_stream(stream)


@settings(max_examples=200, deadline=None)
@given(stream=st.binary(max_size=300))
def test_the_stream_decoders_agree_on_random_bytes(c_lib, stream):
    assert c_decode_stream(c_lib, stream) == py_decode_stream(stream)


def test_the_stream_decoders_agree_on_foreign_versions_and_oversize_frames(c_lib):
    foreign = b"".join(encode_frame(Arm(), 1, version) for version in (1, 2, 15))
    oversize = bytes(range(1, 100)) + b"\x00"
    stream = foreign + oversize + encode_frame(Arm(), 2)
    packets, stats = c_decode_stream(c_lib, stream)
    assert (packets, stats) == py_decode_stream(stream)
    assert (stats["bad_version"], stats["foreign_version"], stats["oversize"], stats["frames"]) == (3, 15, 1, 1)


# -- the state machines, side by side ---------------------------------------------------------------


def _session_step(rng: random.Random, twins: list[FirmwareHarness]) -> None:
    """One random thing a host, a line or the controller's own protection does, to both twins."""
    first = twins[0]
    roll = rng.random()
    if roll < 0.1:
        # A healthy host: ARM, then a stream long enough to arm, at a steady period.
        period_ms = rng.choice([10, 20, 62.5])
        drive = Drive(rng.choice([0, 300, -450]), rng.choice([0, 1500]), rng.choice([50, 150]), 0)
        length_ms = rng.choice([300, 700, 1200])
        for twin in twins:
            twin.send(Arm())
            twin.stream(drive, length_ms, period_ms)
    elif roll < 0.45:
        drive = Drive(
            rng.choice([0, 300, -450, 18000, 18001, -18001]),
            rng.choice([0, 1500, -800, 10000, 10001]),
            rng.choice([1, 50, 150, 200, 0, 201]),
            0,
            rng.choice([0, 0, 0, 250, -10001]),
        )
        stamp = rng.random() < 0.8  # otherwise an expiry from a badly estimated clock
        if not stamp:
            drive = replace(drive, expires_ms=(first.uptime_ms + rng.randint(-100, 300)) % 2**32)
        seq = None if rng.random() < 0.9 else (first.seq + rng.choice([-1, 0, 3, 130])) % 256
        for twin in twins:
            twin.send(drive, seq=seq, stamp=stamp)
    elif roll < 0.55:
        message = rng.choice([Arm(), Arm(), Disarm(), Estop(1)])
        for twin in twins:
            twin.send(message)
    elif roll < 0.6:
        noise = bytes(rng.randrange(256) for _ in range(rng.randint(1, 40)))
        for twin in twins:
            twin.fw.feed(noise, twin.now)
    elif roll < 0.62:
        for twin in twins:
            twin.fw.trip(twin.now)
    else:
        ms, step_ms = rng.choice([1, 5, 20, 60, 250]), rng.choice([0.25, 1.0, 1.5])
        for twin in twins:
            twin.advance(ms, step_ms)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), profile=st.sampled_from(["scooter", "goal", "spherical"]))
def test_the_c_state_machine_does_what_the_python_one_does(seed, profile):
    """Same wire bytes out, same history (applies, rejects, stops, states), same telemetry, each step."""
    twins = [FirmwareHarness(profile, FIRMWARES[name]) for name in ("python", "c")]
    for twin in twins:  # it drives at least once; the rest is up to chance
        twin.send(Arm())
        twin.stream(Drive(300, 1000, 150, 0), 600, 20)
    rng = random.Random(seed)
    for _ in range(100):
        _session_step(rng, twins)
        python, c_side = twins
        assert bytes(c_side.out) == bytes(python.out)
        assert c_side.history.events == python.history.events
        assert c_side.fw.telemetry(c_side.now) == python.fw.telemetry(python.now)
    assert {event["kind"] for event in twins[0].history.events} >= {"apply", "reject", "state"}, "a dull session"


def test_the_twins_start_alike(c_lib):
    twins = [FirmwareHarness("scooter", FIRMWARES[name]) for name in ("python", "c")]
    for twin in twins:
        twin.advance(41)
    assert bytes(twins[0].out) == bytes(twins[1].out) and len(twins[0].out) > 0
