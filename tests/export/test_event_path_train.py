"""The path stage learns from unbroken stretches of driving, as the runtime runs it between arms, on
voxel grids kept exactly."""

from pathlib import Path

import numpy as np
import pytest

from export.data import DatasetError, Sample
from export.event_path_train import stretches
from export.recording_dataset import read_voxel_grid, write_frame
from profiles.camera_format import FORMATS


def _sample(name: str, tick: int) -> Sample:
    return Sample(Path(f"/data/frames/{name}_{tick:07d}.npz"), 1, name.split("_")[0])


def test_each_stretch_of_driving_is_one_drive_in_tick_order_whatever_its_gaps():
    kept = [_sample("b_000", t) for t in (3, 4)] + [_sample("a_000", t) for t in (7, 5, 6)]
    kept += [_sample("a_001", t) for t in (9, 12)]  # after a frame left out; 10 and 11 had no new frame
    assert [[s.frame.stem for s in run] for run in stretches(kept)] == [
        ["a_000_0000005", "a_000_0000006", "a_000_0000007"],
        ["a_001_0000009", "a_001_0000012"],
        ["b_000_0000003", "b_000_0000004"],
    ]


def test_a_voxel_grid_is_kept_exactly_and_the_same_grid_gives_the_same_bytes(tmp_path):
    grid = np.zeros((5, 96, 128), np.float32)
    grid[2, 40:44, 60:64] = -1.5
    first, second = (write_frame(tmp_path / name, grid, FORMATS["events"]) for name in ("a", "b"))
    assert first.suffix == ".npz" and first.read_bytes() == second.read_bytes()  # the dataset's sha256 holds
    assert np.array_equal(read_voxel_grid(first), grid) and read_voxel_grid(first).dtype == np.float32
    (tmp_path / "c.npz").write_bytes(b"not a grid")
    with pytest.raises(DatasetError, match=f"{tmp_path}/c.npz: not a voxel grid written by"):
        read_voxel_grid(tmp_path / "c.npz")
