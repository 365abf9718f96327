"""Scooter corridors from a seed: one path, 3 m wide, 90-degree corners, never crossing itself."""

import numpy as np
import pytest

from sim.corridor import CLEARANCE_M, generate


def test_a_seed_always_gives_the_same_corridor_and_seeds_differ():
    assert np.array_equal(generate(5).centreline, generate(5).centreline)
    assert not np.array_equal(generate(5).centreline, generate(6).centreline)


@pytest.mark.parametrize("seed", range(20))
def test_corridors_are_straights_joined_by_right_angles_and_never_meet_themselves(seed):
    corridor = generate(seed)
    steps = np.diff(corridor.centreline, axis=0)
    assert np.all((np.abs(steps) < 1e-9).sum(axis=1) == 1)  # each segment runs along x or along y
    assert np.all(np.abs(np.einsum("ij,ij->i", steps[:-1], steps[1:])) < 1e-9)  # 90-degree corners
    lengths = np.linalg.norm(steps, axis=1)
    assert lengths.min() >= 6.0 and lengths.max() <= 15.0
    points = corridor.centreline
    for i in range(len(points) - 1):
        for j in range(i + 2, len(points) - 1):
            # Sampled points of segments that do not share a corner stay apart.
            a = points[i] + np.linspace(0, 1, 50)[:, None] * (points[i + 1] - points[i])
            b = points[j] + np.linspace(0, 1, 50)[:, None] * (points[j + 1] - points[j])
            assert np.min(np.linalg.norm(a[:, None] - b[None], axis=2)) >= CLEARANCE_M - 1e-9


def _distance_to_segments(point, walls):
    p, q = walls[:, 0], walls[:, 1]
    e = q - p
    s = np.clip(np.einsum("ij,ij->i", point - p, e) / np.einsum("ij,ij->i", e, e), 0, 1)
    return np.linalg.norm(p + s[:, None] * e - point, axis=1)


def test_the_walls_are_half_the_width_either_side_of_the_centreline_and_closed_at_both_ends():
    corridor = generate(11)
    points = corridor.centreline
    for i in range(len(points) - 1):
        for f in np.linspace(0.05, 0.95, 10):  # along each segment, clear of the corners
            point = points[i] + f * (points[i + 1] - points[i])
            side_walls = corridor.walls[:-2]  # the last two close the ends
            assert _distance_to_segments(point, side_walls).min() == pytest.approx(1.5, abs=1e-9)
    start_cap, finish_cap = corridor.walls[-2], corridor.walls[-1]
    assert np.allclose(start_cap.mean(axis=0), points[0]) and np.allclose(finish_cap.mean(axis=0), points[-1])
    assert corridor.length_m == pytest.approx(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
