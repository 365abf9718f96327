"""The vehicle's long texts joined from their chunks, and a refusal said with the text that explains it."""

import logging

from firmware_bridge.mavlink.statustext import (
    CHUNK_WAIT_NS,
    REASON_WAIT_NS,
    ChunkJoiner,
    Refusals,
    StatusText,
    says_why_arming_failed,
    says_why_mode_failed,
)

MS = 1_000_000
FIRST = "Mode change to GUID denied, GCS entry disabled (FL"  # 50 characters: more follows
LAST = "TMODE_GCSBLOCK)"
WHOLE = FIRST + LAST


def test_a_text_in_two_chunks_is_one_text_at_its_severity():
    joiner = ChunkJoiner()
    assert len(FIRST) == 50
    assert joiner.feed(5, FIRST, 1, 0, 0) == []
    assert joiner.feed(5, LAST, 1, 1, MS) == [StatusText(5, WHOLE)]


def test_a_text_of_one_message_is_said_as_it_comes():
    assert ChunkJoiner().feed(6, "navrun guard: running\x00\x00", 0, 0, 0) == [StatusText(6, "navrun guard: running")]


def test_a_text_whose_end_is_lost_is_said_marked_when_the_next_text_comes():
    joiner = ChunkJoiner()
    joiner.feed(5, FIRST, 1, 0, 0)
    assert joiner.feed(6, "Throttle armed", 0, 0, MS) == [StatusText(5, FIRST + "…"), StatusText(6, "Throttle armed")]


def test_a_text_whose_end_is_lost_is_said_once_its_next_chunk_is_late():
    joiner = ChunkJoiner()
    joiner.feed(5, FIRST, 1, 0, 0)
    assert joiner.stale(CHUNK_WAIT_NS - 1) == []
    assert joiner.stale(CHUNK_WAIT_NS) == [StatusText(5, FIRST + "…")]
    assert joiner.stale(2 * CHUNK_WAIT_NS) == []


def test_a_lost_middle_or_start_is_marked_where_it_was():
    joiner = ChunkJoiner()
    joiner.feed(5, FIRST, 2, 0, 0)
    assert joiner.feed(5, LAST, 2, 2, MS) == [StatusText(5, FIRST + "…"), StatusText(5, "…" + LAST)]


def test_a_text_that_never_ends_is_cut_at_a_bound():
    joiner = ChunkJoiner()
    said = [text for seq in range(20) for text in joiner.feed(4, "x" * 50, 3, seq, seq * MS)]
    # 8 chunks and the mark; then the next 8, marked at both ends (the four left wait for their end)
    assert [len(text.text) for text in said] == [401, 402]


def test_a_refusal_waits_for_the_text_that_says_why(caplog):
    refusals = Refusals()
    with caplog.at_level(logging.WARNING, logger="navrun.mavlink"):
        refusals.refused("the vehicle refused GUIDED (MAV_RESULT_FAILED)", says_why_mode_failed, 0)
        refusals.heard("Throttle disarmed", MS)  # not about the mode: not the reason
        assert refusals.latest == ""
        refusals.heard(WHOLE, 40 * MS)
    assert refusals.latest == f"the vehicle refused GUIDED (MAV_RESULT_FAILED): {WHOLE}"
    assert caplog.messages == [refusals.latest]


def test_a_refusal_takes_a_reason_said_just_before_it():
    refusals = Refusals()
    refusals.heard("Arm: Hardware safety switch", 0)
    refusals.refused("the vehicle refused to arm (MAV_RESULT_FAILED)", says_why_arming_failed, REASON_WAIT_NS)
    assert refusals.latest == "the vehicle refused to arm (MAV_RESULT_FAILED): Arm: Hardware safety switch"


def test_a_reason_said_long_before_is_not_taken_and_a_refusal_without_one_is_said_bare():
    refusals = Refusals()
    refusals.heard("PreArm: AHRS: waiting for home", 0)
    refusals.refused("the vehicle refused to arm (MAV_RESULT_FAILED)", says_why_arming_failed, REASON_WAIT_NS + 1)
    refusals.expire(2 * REASON_WAIT_NS + 1)
    assert refusals.latest == ""
    refusals.expire(2 * REASON_WAIT_NS + 2)
    assert refusals.latest == "the vehicle refused to arm (MAV_RESULT_FAILED)"


def test_each_refusal_is_logged_once_per_arming(caplog):
    refusals = Refusals()
    with caplog.at_level(logging.WARNING, logger="navrun.mavlink"):
        for attempt in range(3):
            now = attempt * 500 * MS
            refusals.refused("the vehicle refused to arm (MAV_RESULT_FAILED)", says_why_arming_failed, now)
            refusals.heard("Arm: Mode not armable", now + MS)
        refusals.clear()
        refusals.refused("the vehicle refused to arm (MAV_RESULT_FAILED)", says_why_arming_failed, 2000 * MS)
        refusals.heard("Arm: Mode not armable", 2001 * MS)
    assert caplog.messages == ["the vehicle refused to arm (MAV_RESULT_FAILED): Arm: Mode not armable"] * 2
