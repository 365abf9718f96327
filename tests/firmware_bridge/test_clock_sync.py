"""The host's estimate of the controller's clock: its error bounds hold for any delays and drift."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_bridge.clock_sync import MS, ClockSync, SyncSample

BOOT_NS = 7_000 * MS  # host time at which the controller booted


class Exchange:
    """A controller whose clock runs at (1 + drift) times the host's, and one round trip with it."""

    def __init__(self, drift: float = 0.0) -> None:
        self.drift = drift

    def controller_ns(self, host_ns: float) -> float:
        return (host_ns - BOOT_NS) * (1 + self.drift)

    def sample(self, sent_ns: int, to_controller_ms: float, wait_ms: float, to_host_ms: float) -> SyncSample:
        arrived = sent_ns + to_controller_ms * MS
        told = arrived + wait_ms * MS
        read = told + to_host_ms * MS
        c_arrived, c_told = self.controller_ns(arrived), self.controller_ns(told)
        uptime_ms = int(c_told // MS)
        age_ms = int((c_told - c_arrived) // MS)
        return SyncSample(sent_ns, round(read), uptime_ms, age_ms)


def test_a_symmetric_link_is_estimated_to_the_rounding():
    exchange = Exchange()
    sync = ClockSync(drift_ppm=0)
    sync.add(exchange.sample(10_000 * MS, 20.0, 7.3, 20.0))
    now = 10_100 * MS
    assert abs(sync.controller_ns(now) - exchange.controller_ns(now)) <= 0.5 * MS
    assert sync.round_trip_ms == pytest.approx(40.0, abs=1.0)


def test_an_asymmetric_link_puts_the_estimate_ahead_by_half_the_asymmetry():
    exchange = Exchange()
    sync = ClockSync(drift_ppm=0)
    sync.add(exchange.sample(10_000 * MS, 30.0, 2.0, 10.0))  # 30 ms out, 10 ms back
    now = 10_100 * MS
    ahead_ms = (sync.controller_ns(now) - exchange.controller_ns(now)) / MS
    assert ahead_ms == pytest.approx(10.0, abs=0.5)
    assert ahead_ms <= sync.error_ms(now)


def test_the_narrowest_round_trip_wins_until_drift_makes_a_newer_one_better():
    exchange = Exchange()
    sync = ClockSync(drift_ppm=1000)
    sync.add(exchange.sample(10_000 * MS, 1.0, 3.0, 1.0))  # a 2 ms round trip
    sync.add(exchange.sample(10_020 * MS, 10.0, 3.0, 10.0))  # 20 ms: worse, ignored
    assert sync.round_trip_ms == pytest.approx(2.0, abs=1.0)
    # 20 s later the old sample's interval has grown by 2 x 20 ms of drift allowance.
    sync.add(exchange.sample(30_000 * MS, 10.0, 3.0, 10.0))
    assert sync.round_trip_ms == pytest.approx(20.0, abs=1.0)


def test_an_acknowledgement_that_cannot_match_its_send_time_is_discarded():
    sync = ClockSync(drift_ppm=1000)
    # Read 5 ms after the send, but the controller says the frame arrived 50 ms before it answered.
    sync.add(SyncSample(host_sent_ns=10_000 * MS, host_read_ns=10_005 * MS, uptime_ms=3000, age_ms=50))
    assert not sync.synced and sync.rejected_samples == 1


def test_reset_forgets_the_estimate():
    sync = ClockSync(drift_ppm=1000)
    sync.add(Exchange().sample(10_000 * MS, 1.0, 1.0, 1.0))
    sync.reset()
    assert not sync.synced
    with pytest.raises(RuntimeError):
        sync.controller_ns(0)


delays = st.floats(0.0, 150.0)
round_trips = st.lists(st.tuples(delays, st.floats(0.0, 20.0), delays), min_size=1, max_size=20)


@given(round_trips, st.floats(-1e-3, 1e-3), st.floats(0.0, 5_000.0))
def test_the_documented_error_bounds_hold_for_any_delays_and_drift(trips, drift, later_ms):
    """Never ahead by more than half the best round trip plus the rounding, never behind by more
    than the error bound: for any delays, with the drift inside the 1000 ppm bound."""
    exchange = Exchange(drift)
    sync = ClockSync(drift_ppm=1000)
    sent = 10_000 * MS
    for out, wait, back in trips:
        sync.add(exchange.sample(sent, out, wait, back))
        sent += 20 * MS
    now = sent + round(later_ms * MS)
    ahead_ms = (sync.controller_ns(now) - exchange.controller_ns(now)) / MS
    best_half_ms = sync.round_trip_ms / 2 + 0.5
    assert ahead_ms <= best_half_ms + 1e-6
    assert -ahead_ms <= sync.error_ms(now) + 1e-6
