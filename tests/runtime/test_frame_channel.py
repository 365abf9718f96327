"""The shared-memory frame channel and its clock, between two ends in one process."""

import threading
import time

import numpy as np
import pytest

from runtime.capture.event_format import EVENT_DTYPE
from runtime.capture.frame_channel import Field, FrameChannel, event_shape, shape_of

FRAME = np.arange(48 * 64, dtype=np.uint16).reshape(48, 64)


@pytest.fixture
def ends(tmp_path):
    writer = FrameChannel(tmp_path / "frames", create_with=shape_of(FRAME))
    reader = FrameChannel(tmp_path / "frames")
    yield writer, reader
    reader.close()
    writer.close()


def test_the_reader_gets_the_newest_frame_once(ends):
    writer, reader = ends
    assert reader.newest(-1) is None
    writer.publish(FRAME, 111)
    writer.publish(FRAME + 1, 222)
    pixels, t_capture, seq = reader.newest(-1)
    assert seq == 1 and t_capture == 222
    np.testing.assert_array_equal(pixels, FRAME + 1)
    assert reader.newest(seq) is None  # nothing newer yet


def test_event_arrays_of_any_length_up_to_the_capacity_come_through_whole(tmp_path):
    writer = FrameChannel(tmp_path / "events", create_with=event_shape(100))
    reader = FrameChannel(tmp_path / "events")
    events = np.zeros(100, EVENT_DTYPE)
    events["t"], events["x"], events["y"], events["p"] = np.arange(100), 3, 4, 1
    for count in (100, 7, 0):
        writer.publish(events[:count], 1000 + count)
        got, t_capture, _ = reader.newest(-1)
        assert got.dtype == EVENT_DTYPE and t_capture == 1000 + count
        np.testing.assert_array_equal(got, events[:count])
    with pytest.raises(ValueError, match="101 rows do not fit a frame channel of 100"):
        writer.publish(np.zeros(101, EVENT_DTYPE), 0)
    reader.close()
    writer.close()


def test_a_copy_is_never_torn_while_the_writer_keeps_publishing(ends):
    """Each frame is one value everywhere; a copy that mixed two frames would hold two values."""
    writer, reader = ends
    stop = threading.Event()

    def publish() -> None:
        n = 0
        while not stop.is_set():
            writer.publish(np.full_like(FRAME, n % 60000), n)
            n += 1

    thread = threading.Thread(target=publish)
    thread.start()
    try:
        seen = 0
        deadline = time.monotonic() + 1.0
        last = -1
        while time.monotonic() < deadline:
            got = reader.newest(last)
            if got is None:
                continue
            pixels, t_capture, last = got
            assert pixels.min() == pixels.max() == t_capture % 60000
            seen += 1
    finally:
        stop.set()
        thread.join()
    assert seen > 10


def test_a_held_clock_stands_still_and_is_never_held_earlier(ends):
    writer, reader = ends
    running = reader.now_ns()
    time.sleep(0.002)
    assert reader.now_ns() > running
    writer.hold_at(reader.now_ns() + 5_000_000_000)
    held = reader.now_ns()
    time.sleep(0.01)
    assert reader.now_ns() == held
    writer.hold_at(held - 1_000_000)
    assert reader.now_ns() == held


def test_advance_waits_for_the_world_to_live_through_the_time(ends):
    world, navrun = ends
    target = navrun.now_ns() + 3_000_000_000  # 3 s ahead, answered in far less real time

    def answer() -> None:
        while (t := world.pending_advance()) is None:
            time.sleep(0.0001)
        world.hold_at(t)
        world.acknowledge()

    thread = threading.Thread(target=answer)
    thread.start()
    began = time.monotonic()
    assert navrun.advance(target, lambda: True)
    thread.join()
    assert navrun.now_ns() == target
    assert time.monotonic() - began < 2.0


def test_advance_gives_up_on_a_dead_world_and_the_clock_runs_on(ends):
    world, navrun = ends
    world.hold_at(navrun.now_ns())  # the world died holding the clock
    assert not navrun.advance(navrun.now_ns() + 1_000_000_000, lambda: False)
    before = navrun.now_ns()
    time.sleep(0.005)
    assert navrun.now_ns() > before


def test_a_world_killed_in_the_middle_of_a_clock_write_is_taken_over_not_waited_for(tmp_path):
    world = FrameChannel(tmp_path / "frames", create_with=shape_of(FRAME))
    checks = []

    def world_alive() -> bool:
        checks.append(time.monotonic_ns())
        return len(checks) < 3  # alive, as a writer preempted mid-write is; then dead

    navrun = FrameChannel(tmp_path / "frames", writer_alive=world_alive)
    held = navrun.now_ns() + 2_000_000_000
    world.hold_at(held)
    assert navrun.now_ns() == held
    # The world's last write got as far as the new base, and no further: the generation stays odd.
    world._header[Field.CLOCK_GEN] += 1
    world._header[Field.CLOCK_BASE] = held + 7_000_000
    assert navrun.now_ns() == held + 7_000_000  # the base it was writing: later than anything read
    assert len(checks) == 3  # it waited while the world lived
    time.sleep(0.002)
    assert navrun.now_ns() > held + 7_000_000  # running on, with the generation even again
    assert world._header[Field.CLOCK_GEN] % 2 == 0
    navrun.close()
    world.close()


def test_a_file_that_is_not_a_channel_is_refused(tmp_path):
    path = tmp_path / "junk"
    path.write_bytes(b"\0" * 8192)
    with pytest.raises(ValueError, match="not a navrun frame channel"):
        FrameChannel(path)
