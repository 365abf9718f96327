import numpy as np
import pytest

from profiles import load_profile
from profiles.schema import Filter
from runtime.actuate import Actuator, nearest_class
from runtime.filters import MedianFilter, ModeFilter, filter_for
from runtime.timing import LatencyRecord

from .fakes import MS


def test_median_of_three_removes_single_spikes():
    median = MedianFilter(3)
    assert [median.update(x) for x in [3, 3, 6, 3, 3, 0, 0, 0]] == [3, 3, 3, 3, 3, 3, 0, 0]


def test_median_while_filling_returns_a_predicted_class():
    median = MedianFilter(5)
    assert [median.update(x) for x in [4, 1]] == [4, 1]


@pytest.mark.parametrize("make", [MedianFilter, ModeFilter])
def test_reset_forgets(make):
    class_filter = make(3)
    for x in (6, 6, 6):
        class_filter.update(x)
    class_filter.reset()
    assert class_filter.update(0) == 0


@pytest.mark.parametrize("window", [0, 2, -1])
def test_median_window_must_be_odd(window):
    with pytest.raises(ValueError, match="odd"):
        MedianFilter(window)


def test_mode_of_three_takes_the_most_frequent_class_and_a_tie_goes_to_the_newest():
    mode = ModeFilter(3)
    assert [mode.update(x) for x in [1, 5, 1, 4, 4, 2]] == [1, 5, 1, 4, 4, 4]  # [5, 1, 4]: a tie, the newest


def test_the_profile_picks_the_filter():
    assert isinstance(filter_for(Filter("mode", 3)), ModeFilter)
    assert isinstance(filter_for(Filter("median", 3)), MedianFilter)


def test_actuator_gives_each_class_its_forward_and_sideways_speed():
    profile = load_profile("goal")  # forward, backward, strafe-left, strafe-right, CCW, CW at 0.25 m/s
    actuator = Actuator(profile.steering, profile.actuation, 1 / 20)
    moves = [actuator.command(c) for c in range(6)]
    assert [(m.speed_mps, m.lateral_mps) for m in moves] == [
        (0.25, 0.0), (-0.25, 0.0), (0.0, 0.25), (0.0, -0.25), (0.0, 0.0), (0.0, 0.0)
    ]  # fmt: skip
    assert actuator.hold().lateral_mps == 0.0


def test_actuator_maps_classes_to_steering_with_a_slew_limit():
    profile = load_profile("scooter")  # 20 deg/s at 16 Hz: 1.25 deg per tick
    actuator = Actuator(profile.steering, profile.actuation, 1 / 16)
    steps = [actuator.command(10).steer_deg for _ in range(5)]  # class 10 = +5 deg (left)
    assert steps == pytest.approx([1.25, 2.5, 3.75, 5.0, 5.0])
    command = actuator.command(10)
    assert command.speed_mps == profile.actuation.speed_mps and command.ttl_ms == 180
    holds = [actuator.hold() for _ in range(5)]  # speed 0 at once; the handlebar back at the slew rate
    assert [h.speed_mps for h in holds] == [0.0] * 5
    assert [h.steer_deg for h in holds] == pytest.approx([3.75, 2.5, 1.25, 0.0, 0.0])
    assert actuator.command(0).steer_deg == -1.25  # from centre again, toward the right
    actuator.command(0)
    actuator.reset()  # an ESTOP: the controller centred the steering itself
    assert actuator.hold().steer_deg == 0.0


def test_the_nearest_class_of_a_command_sent():
    scooter = load_profile("scooter")  # handlebar -5..5 in 1 degree steps
    nearest = lambda *command: nearest_class(scooter.steering, scooter.actuation, *command)  # noqa: E731
    assert nearest(2.4, 1.5, 0.0) == 7
    assert nearest(-5.0, 1.5, 0.0) == 0
    assert nearest(0.5, 1.5, 0.0) == 5  # a tie turns less
    goal = load_profile("goal")  # forward, back, left, right, turn left, turn right
    assert nearest_class(goal.steering, goal.actuation, 0.0, 0.0, -0.2) == 3
    assert nearest_class(goal.steering, goal.actuation, -30.0, 0.0, 0.0) == 5


def test_a_hand_in_classes_drives_the_nearest_class_and_a_stick_at_rest_stops():
    event = load_profile("event")  # -45, 0, +45 at 0.5 m/s
    actuator = Actuator(event.steering, event.actuation, 1 / event.rate_hz)
    assert actuator.by_hand(0.6, 1.0, 0.0, in_classes=True) == actuator.command(2)
    assert actuator.by_hand(0.3, 0.5, 0.0, in_classes=True) == actuator.command(1)
    stop = actuator.by_hand(0.9, 0.0, 0.0, in_classes=True)  # no throttle: a stop, its steering as asked
    assert (stop.steer_deg, stop.speed_mps, stop.lateral_mps) == (pytest.approx(40.5), 0.0, 0.0)
    assert actuator.by_hand(0.2, 1.0, 0.0).steer_deg == pytest.approx(9.0)  # finely, without


def test_latency_percentiles_are_exact_to_the_microsecond_over_the_whole_run():
    record = LatencyRecord(("x",))
    values_us = np.random.default_rng(1).integers(0, 30_000, 10_001)
    for value in values_us:
        record.add("x", int(value) * 1000 + 999)  # the sub-microsecond part is dropped
    summary = record.summary_ms("x")
    ordered = np.sort(values_us)
    for key, q in (("p50", 0.5), ("p99", 0.99), ("p999", 0.999)):
        nearest_rank = ordered[int(np.ceil(q * len(ordered))) - 1]
        assert summary[key] == nearest_rank / 1000
    assert summary["max"] == round((ordered[-1] * 1000 + 999) / 1e6, 4)
    assert record.count("x") == 10_001
    assert LatencyRecord(("y",)).summary_ms("y") == {"p50": None, "p99": None, "p999": None, "max": None}


def test_latencies_past_the_histogram_are_kept_exactly():
    record = LatencyRecord(("x",))
    for _ in range(98):
        record.add("x", 2 * MS)
    record.add("x", 250 * MS + 17)  # a stall of a quarter second
    record.add("x", 900 * MS)
    summary = record.summary_ms("x")
    assert summary["p50"] == 2.0 and summary["p99"] == 250.0 and summary["p999"] == 900.0
    assert summary["max"] == 900.0
