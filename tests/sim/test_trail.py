"""Spherical trails from a seed: bends no tighter than the minimum radius, a run-out past the
course's end, nothing on the trail."""

import numpy as np
import pytest

from sim.trail import EDGE_GAP_M, MIN_RADIUS_M, RUN_OUT_M, SAMPLE_M, distance_to, generate


def test_a_seed_always_gives_the_same_trail_and_seeds_differ():
    a, b = generate(3), generate(3)
    assert np.array_equal(a.centreline, b.centreline) and np.array_equal(a.objects, b.objects)
    assert not np.array_equal(a.centreline, generate(4).centreline)


@pytest.mark.parametrize("seed", range(10))
def test_bends_are_no_tighter_than_the_minimum_radius(seed):
    trail = generate(seed, length_m=60.0)
    assert trail.length_m == pytest.approx(60.0)
    steps = np.diff(trail.centreline, axis=0)
    assert np.allclose(np.linalg.norm(steps, axis=1), SAMPLE_M)
    turn = np.abs(np.diff(np.unwrap(np.arctan2(steps[:, 1], steps[:, 0]))))
    assert turn.max() <= SAMPLE_M / MIN_RADIUS_M + 1e-9


@pytest.mark.parametrize("seed", range(10))
def test_nothing_stands_on_the_trail(seed):
    trail = generate(seed)
    kinds = set(trail.objects[:, 4].astype(int))
    assert kinds == {0, 1, 2}  # poles, trees and buildings
    clearance = distance_to(trail.drawn, trail.objects[:, :2]) - trail.objects[:, 2]
    assert clearance.min() >= trail.width_m / 2 + EDGE_GAP_M  # the run-out past the finish too


@pytest.mark.parametrize("seed", [0, 27])
def test_the_trail_runs_on_straight_past_the_course_end(seed):
    trail = generate(seed)
    drawn, course = trail.drawn, trail.centreline
    assert np.array_equal(drawn[: len(course)], course)
    run_out = drawn[len(course) - 1 :]
    steps = np.diff(run_out, axis=0)
    assert np.allclose(np.linalg.norm(steps, axis=1), SAMPLE_M)
    assert np.allclose(steps, course[-1] - course[-2])  # on along the course's last heading
    assert SAMPLE_M * len(steps) == pytest.approx(RUN_OUT_M)
