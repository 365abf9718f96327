"""Events to a voxel grid, as "Depth Estimation in Sparse Path Networks" feeds its depth network (after its [47]).

Each event's time is scaled onto B bins over the window, t* = (B - 1)(t - t0) / ΔT, and its polarity
is shared between the two bins around t* in proportion to how near it is (the paper's
max(0, 1 - |t_n - t*|) kernel). The grid is then normalised to mean 0 and standard deviation 1. Only
the voxels that got events are normalised: most of a 50 ms window is empty, and moving empty space
off zero would make the network see motion where there was none.
"""

import numpy as np

from profiles.schema import Camera


def grid_before(events: np.ndarray, camera: Camera, end_ns: int) -> np.ndarray:
    """An event camera's frame at end_ns, as the profile's camera section bins it: the events of
    [end_ns - ΔT, end_ns), so a frame holds only events from before its time."""
    window_ns = round(camera.event_window_ms * 1e6)
    return voxel_grid(events, camera.event_bins, camera.width, camera.height, end_ns - window_ns, window_ns)


def voxel_grid(events: np.ndarray, bins: int, width: int, height: int, t0_ns: int, window_ns: int) -> np.ndarray:
    """(bins, height, width) float32 from the events of [t0, t0 + window), in the event layout, normalised."""
    return normalise(bin_events(events, bins, width, height, t0_ns, window_ns))


def bin_events(events: np.ndarray, bins: int, width: int, height: int, t0_ns: int, window_ns: int) -> np.ndarray:
    """The voxel grid before normalising: each voxel the sum of its events' shares of polarity."""
    inside = events[(events["t"] >= t0_ns) & (events["t"] < t0_ns + window_ns)]
    scaled = (bins - 1) * (inside["t"] - t0_ns).astype(np.float64) / window_ns
    lower = np.floor(scaled).astype(np.int64)
    upper_share = scaled - lower
    pixel = inside["y"].astype(np.int64) * width + inside["x"]
    polarity = inside["p"].astype(np.float64)
    # The window is open at its end, so t* < B - 1 and every event's later bin exists.
    index = np.concatenate([lower * height * width + pixel, (lower + 1) * height * width + pixel])
    share = np.concatenate([polarity * (1.0 - upper_share), polarity * upper_share])
    grid = np.bincount(index, share, minlength=bins * height * width)
    return grid.reshape(bins, height, width).astype(np.float32)


def normalise(grid: np.ndarray) -> np.ndarray:
    """Mean 0 and standard deviation 1 over the non-zero voxels; the others stay 0. In place.
    Voxels that all hold one value have no spread to scale by, and are left as they are."""
    filled = grid != 0
    values = grid[filled]
    std = values.std() if len(values) else 0.0
    if std > 0:
        grid[filled] = (values - values.mean()) / std
    return grid
