"""The 95 % intervals beside an evaluation's finish rate and mean completion."""

import pytest

from sim.intervals import bootstrap_mean_interval, wilson_interval


def test_wilsons_interval_for_a_share_of_courses_finished():
    assert wilson_interval(6, 20) == pytest.approx((0.1455, 0.5190), abs=1e-4)
    low, high = wilson_interval(20, 20)  # all finished: still not sure of 1
    assert low == pytest.approx(20 / (20 + 1.959963984540054**2)) and high == 1.0
    assert wilson_interval(0, 20) == pytest.approx((0.0, 1 - low))
    assert wilson_interval(95, 100) == pytest.approx((0.8882, 0.9785), abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError, match="21 successes of 20 trials"):
        wilson_interval(21, 20)


def test_the_bootstrap_interval_of_a_mean_repeats_and_is_about_the_normal_one():
    halves = [0.0] * 10 + [1.0] * 10
    low, high = bootstrap_mean_interval(halves)
    assert (low, high) == bootstrap_mean_interval(halves)  # a fixed seed: a table repeats
    assert low == pytest.approx(0.5 - 1.96 * (0.25 / 20) ** 0.5, abs=0.03)
    assert high == pytest.approx(0.5 + 1.96 * (0.25 / 20) ** 0.5, abs=0.03)
    assert bootstrap_mean_interval([0.7] * 5) == pytest.approx((0.7, 0.7))
    with pytest.raises(ValueError, match="no values"):
        bootstrap_mean_interval([])
