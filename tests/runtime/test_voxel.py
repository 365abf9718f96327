"""Events binned into voxel grids: the bilinear time kernel of "Depth Estimation in Sparse Path
Networks", then normalising."""

import numpy as np

from runtime.capture.event_format import EVENT_DTYPE
from runtime.capture.voxel import bin_events, normalise, voxel_grid

WINDOW = 50_000_000  # 50 ms
BINS = 5


def events(*rows: tuple[int, int, int, int]) -> np.ndarray:
    return np.array(list(rows), EVENT_DTYPE)


def test_an_event_at_a_bin_time_goes_to_that_bin_alone():
    grid = bin_events(events((1000 + WINDOW // 2, 3, 2, 1)), BINS, 8, 6, 1000, WINDOW)
    assert grid.shape == (BINS, 6, 8) and grid.dtype == np.float32
    assert grid[2, 2, 3] == 1.0 and np.count_nonzero(grid) == 1  # t* = 2: the middle bin


def test_an_event_between_two_bins_is_shared_by_nearness():
    t = int(WINDOW * 0.3)  # t* = (B - 1) * 0.3 = 1.2
    grid = bin_events(events((t, 0, 0, -1)), BINS, 4, 4, 0, WINDOW)
    np.testing.assert_allclose(grid[:, 0, 0], [0.0, -0.8, -0.2, 0.0, 0.0], atol=1e-6)


def test_opposite_events_cancel_and_events_outside_the_window_are_left_out():
    batch = events((-1, 1, 1, 1), (0, 1, 1, 1), (0, 1, 1, -1), (WINDOW, 2, 2, 1))
    assert not bin_events(batch, BINS, 4, 4, 0, WINDOW).any()


def test_normalising_gives_the_filled_voxels_mean_0_and_std_1_and_keeps_empty_ones_0():
    rng = np.random.default_rng(0)
    n = 500
    batch = np.zeros(n, EVENT_DTYPE)
    batch["t"] = np.sort(rng.integers(0, WINDOW, n))
    batch["x"], batch["y"] = rng.integers(0, 16, n), rng.integers(0, 12, n)
    batch["p"] = rng.choice([-1, 1], n)
    raw = bin_events(batch, BINS, 16, 12, 0, WINDOW)
    grid = voxel_grid(batch, BINS, 16, 12, 0, WINDOW)
    filled = raw != 0
    assert np.all(grid[~filled] == 0)
    assert abs(grid[filled].mean()) < 1e-5 and abs(grid[filled].std() - 1.0) < 1e-4


def test_a_grid_without_spread_is_left_as_it_is():
    grid = np.zeros((BINS, 2, 2), np.float32)
    assert not normalise(grid).any()
    grid[0, 0, 0] = grid[1, 1, 1] = 0.5
    assert np.count_nonzero(normalise(grid) == 0.5) == 2
