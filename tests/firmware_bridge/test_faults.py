import random

import pytest

from firmware_bridge.errors import FaultSpecError
from firmware_bridge.faults import (
    ByteCorruptor,
    DelayLine,
    FaultSpec,
    Window,
    format_fault_spec,
    parse_fault_spec,
)

ISSUE_SPEC = "flip=0.01,drop=0.01,garbage=0.01,disconnect=2+1,reset=5,host_stall=7+1"


def test_parses_every_key():
    spec = parse_fault_spec(ISSUE_SPEC + ",latency=5,jitter=20,stall=3+0.5,burst=4+0.25")
    assert spec == FaultSpec(
        flip=0.01,
        drop=0.01,
        garbage=0.01,
        latency_ms=5.0,
        jitter_ms=20.0,
        disconnect=(Window(2.0, 1.0),),
        reset=(5.0,),
        stall=(Window(3.0, 0.5),),
        burst=(Window(4.0, 0.25),),
        host_stall=(Window(7.0, 1.0),),
    )


def test_windows_resets_and_trips_may_repeat():
    spec = parse_fault_spec("disconnect=1+1,disconnect=4+0.5,reset=2,reset=6,trip=1,trip=3")
    assert [w.start_s for w in spec.disconnect] == [1.0, 4.0]
    assert spec.reset == (2.0, 6.0) and spec.trip == (1.0, 3.0)


def test_a_foreign_protocol_version_round_trips():
    spec = parse_fault_spec("version=1,trip=0.5")
    assert spec.version == 1 and parse_fault_spec(format_fault_spec(spec)) == spec


def test_empty_spec_is_no_faults():
    assert parse_fault_spec("") == FaultSpec()
    assert format_fault_spec(FaultSpec()) == ""


def test_format_round_trips():
    spec = parse_fault_spec(ISSUE_SPEC + ",latency=2.5,jitter=4,stall=1+2,burst=3+0.5")
    assert parse_fault_spec(format_fault_spec(spec)) == spec


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("flp=0.1", "did you mean 'flip'"),
        ("flip", "not key=value"),
        ("flip=2", "probability must be in 0..1"),
        ("drop=-0.1", ">= 0"),
        ("drop=nan", "finite"),
        ("flip=abc", "not a number"),
        ("disconnect=2", r"expected T\+D"),
        ("stall=1+0", "duration must be positive"),
        ("flip=0.1,flip=0.2", "given twice"),
        ("qqq=1", "valid keys"),
        ("version=3", "other than 3, the host's"),
        ("version=16", "1..15"),
        ("version=x", "1..15"),
    ],
)
def test_bad_specs_give_one_clear_line(spec, message):
    with pytest.raises(FaultSpecError, match=message) as info:
        parse_fault_spec(spec)
    assert "\n" not in str(info.value)
    assert isinstance(info.value, ValueError)


def test_window_contains_is_half_open():
    w = Window(2.0, 1.0)
    assert not w.contains(1.999) and w.contains(2.0) and w.contains(2.999) and not w.contains(3.0)


def test_corruptor_rates_are_close_to_the_spec():
    noise = ByteCorruptor(flip=0.05, drop=0.05, garbage=0.0, rng=random.Random(1))
    data = bytes(range(1, 256)) * 200
    out = noise.apply(data)
    n = len(data)
    assert 0.04 * n < noise.counts["dropped"] < 0.06 * n
    assert 0.04 * n < noise.counts["flipped"] < 0.06 * n
    assert len(out) == n - noise.counts["dropped"]


def test_garbage_follows_delimiters():
    noise = ByteCorruptor(flip=0.0, drop=0.0, garbage=1.0, rng=random.Random(2))
    out = noise.apply(b"\x01\x00\x02\x00")
    assert noise.counts["garbage_bursts"] == 2
    assert out.startswith(b"\x01\x00") and len(out) > 4


def test_corruptor_is_deterministic_per_seed():
    def run(seed):
        return ByteCorruptor(0.1, 0.1, 0.1, random.Random(seed)).apply(bytes(range(256)) * 4)

    assert run(7) == run(7) != run(8)


def test_delay_line_holds_bytes_in_order():
    line = DelayLine(delay_ns=10)
    line.push(0, b"ab")
    line.push(5, b"cd")
    assert line.pop_ready(9) == b""
    assert line.pop_ready(10) == b"ab"
    assert line.pop_ready(20) == b"cd"


def test_zero_delay_passes_straight_through():
    line = DelayLine(delay_ns=0)
    line.push(3, b"x")
    assert line.pop_ready(3) == b"x"


def test_jitter_delays_each_frame_by_up_to_its_bound_and_keeps_their_order():
    line = DelayLine(delay_ns=100, jitter_ns=50, rng=random.Random(4))
    frames = [bytes([1, n, 0]) for n in range(1, 200)]
    for n, frame in enumerate(frames):
        line.push(n * 10, frame)
    released = []
    for now in range(0, 3000):
        out = line.pop_ready(now)
        released += [(now, out[i : i + 3]) for i in range(0, len(out), 3)]
    assert [frame for _, frame in released] == frames  # none lost, none overtaken
    delays = [now - n * 10 for n, (now, _) in enumerate(released)]
    assert min(delays) >= 100 and max(delays) <= 150
    assert len(set(delays)) > 10  # per frame, not one delay for all


def test_jitter_keeps_a_partial_frame_apart_from_the_next():
    line = DelayLine(delay_ns=0, jitter_ns=5, rng=random.Random(1))
    line.push(0, b"\x01\x00\x02")
    line.push(1, b"\x03\x00")
    assert line.pop_ready(100) == b"\x01\x00\x02\x03\x00"


def test_duplicates_and_replays_are_whole_earlier_frames_after_the_frame():
    frames = [bytes([i + 1, i + 2, 0]) for i in range(40)]
    noisy = ByteCorruptor(0.0, 0.0, 0.0, random.Random(3), duplicate=0.2, replay=0.2)
    out = noisy.apply(b"".join(frames))
    delivered = [piece + b"\x00" for piece in out.split(b"\x00")[:-1]]
    originals = [frame for frame in delivered if frame in frames]
    assert noisy.counts["duplicated"] > 0 and noisy.counts["replayed"] > 0
    assert len(delivered) == 40 + noisy.counts["duplicated"] + noisy.counts["replayed"]
    assert set(delivered) <= set(frames)  # nothing but frames that were sent
    first_seen = [frames.index(frame) for frame in dict.fromkeys(originals)]
    assert first_seen == sorted(first_seen)  # each new frame still arrives in order
