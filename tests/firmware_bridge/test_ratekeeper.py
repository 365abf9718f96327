"""One rate keeper for every fixed-rate loop: absolute deadlines, and an explicit overrun policy."""

import pytest

from firmware_bridge.ratekeeper import Overrun, Ratekeeper

MS = 1_000_000


class Clock:
    def __init__(self, start_ns: int = 1_000 * MS) -> None:
        self.now = start_ns
        self.sleeps: list[float] = []

    def __call__(self) -> int:
        return self.now

    def advance_ms(self, ms: float) -> None:
        self.now += round(ms * MS)

    def sleep(self, seconds: float) -> None:
        self.sleeps.append(seconds)
        self.now += round(seconds * 1e9)


@pytest.mark.parametrize("overrun", list(Overrun))
def test_releases_fall_on_absolute_deadlines_without_drift(overrun):
    clock = Clock()
    keeper = Ratekeeper(10 * MS, clock=clock, sleep=clock.sleep, overrun=overrun)
    first, _ = keeper.wait()
    releases = []
    for work_ms in [3, 7, 1, 9.9, 0]:
        clock.advance_ms(work_ms)
        release, skipped = keeper.wait()
        releases.append(release - first)
        assert skipped == []
    assert releases == [10 * MS, 20 * MS, 30 * MS, 40 * MS, 50 * MS]


def test_releases_align_to_a_phase():
    clock = Clock(start_ns=1_000 * MS)
    keeper = Ratekeeper(10 * MS, clock=clock, sleep=clock.sleep, phase_ns=995_300_000)
    release, _ = keeper.wait()
    assert release == 1_005_300_000  # the next phase + k * period after now


def test_skip_keeps_the_grid_and_hands_back_the_releases_it_skipped():
    clock = Clock()
    keeper = Ratekeeper(10 * MS, clock=clock, sleep=clock.sleep, overrun=Overrun.SKIP)
    first, _ = keeper.wait()
    clock.advance_ms(34)  # a step that ran over three releases
    release, skipped = keeper.wait()
    assert [t - first for t in skipped] == [10 * MS, 20 * MS]
    assert release - first == 30 * MS and clock.sleeps == []  # 4 ms late: at once, on the grid
    clock.advance_ms(1)
    assert keeper.wait()[0] - first == 40 * MS


def test_rebase_runs_a_late_release_at_once_and_the_next_a_period_after_it_with_no_burst():
    clock = Clock()
    keeper = Ratekeeper(10 * MS, clock=clock, sleep=clock.sleep, overrun=Overrun.REBASE)
    first, _ = keeper.wait()
    clock.advance_ms(34)
    release, skipped = keeper.wait()
    assert skipped == [] and release - first == 34 * MS and clock.sleeps == []
    clock.advance_ms(1)
    assert keeper.wait()[0] - first == 44 * MS


def test_take_places_a_release_for_a_loop_that_waits_in_its_own_way():
    keeper = Ratekeeper(10 * MS, overrun=Overrun.REBASE, phase_ns=0)
    assert keeper.take(0) == (0, [])
    assert keeper.take(3 * MS) == (10 * MS, [])  # on time: the grid
    assert keeper.take(25 * MS) == (25 * MS, [])  # late: at once, and the grid moves


def test_a_period_that_is_not_positive_is_refused():
    with pytest.raises(ValueError, match="period must be positive"):
        Ratekeeper(0)
