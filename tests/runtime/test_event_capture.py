"""Event cameras: an event file in the documented layout (docs/events.md) played as voxel grids,
the synthetic event source, and the voxel grid's preprocessing."""

import time

import numpy as np
import pytest

from profiles.camera_format import FORMATS
from profiles.schema import Camera as CameraConfig
from profiles.schema import VoxelPreprocess
from runtime.capture.camera import FrameSpec
from runtime.capture.event_file import EventFileCamera
from runtime.capture.event_format import EVENT_DTYPE, write_event_file
from runtime.capture.factory import open_camera
from runtime.capture.synthetic import SyntheticCamera
from runtime.capture.voxel import voxel_grid
from runtime.errors import CameraError
from runtime.preprocess import preprocessor_for

from .fakes import FakeClock

W, H, BINS, WINDOW_MS = 32, 24, 5, 50.0
WINDOW_NS = 50_000_000


def recording(windows: int, per_window: int = 200, seed: int = 0) -> np.ndarray:
    """Events from a sensor clock that starts far from 0, as a real one does."""
    rng = np.random.default_rng(seed)
    n = windows * per_window
    events = np.zeros(n, EVENT_DTYPE)
    events["t"] = 7_000_000_000 + np.sort(rng.integers(0, windows * WINDOW_NS, n))
    events["x"], events["y"] = rng.integers(0, W, n), rng.integers(0, H, n)
    events["p"] = rng.choice(np.array([-1, 1], np.int8), n)
    return events


def grids_of(camera: EventFileCamera, timeout_s: float = 10.0) -> list[tuple[int, np.ndarray]]:
    """(seq, grid) of every grid handed out until the file ends; a slow reader misses some."""
    grids, deadline = [], time.monotonic() + timeout_s
    with camera:
        while True:
            assert time.monotonic() < deadline, "the event file never ended"
            ended = camera.ended  # before the read: the last grid is stored before the end is marked
            if frame := camera.read_latest():
                grids.append((frame.seq, frame.pixels))
            elif ended:
                return grids
            time.sleep(0.0005)


def test_an_event_file_plays_one_voxel_grid_per_window_in_order(tmp_path):
    events = recording(windows=4)
    path = tmp_path / "drive.npy"
    write_event_file(path, events)
    got = grids_of(EventFileCamera(path, W, H, BINS, WINDOW_MS, fps=200))
    seqs = [seq for seq, _ in got]
    assert seqs == sorted(seqs) and seqs[-1] == 3
    start = int(events["t"][0])
    for seq, grid in got:
        expected = voxel_grid(events, BINS, W, H, start + seq * WINDOW_NS, WINDOW_NS)
        assert grid.shape == FrameSpec.of(CameraConfig(format="events", width=W, height=H, event_bins=BINS)).shape
        np.testing.assert_array_equal(grid, expected)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda e: e.astype([("t", "<i8"), ("x", "<u2"), ("y", "<u2"), ("p", "<i2")]), "not the event layout"),
        (lambda e: e[::-1], "time order"),
        (lambda e: _set(e, "x", W), "outside the 32x24 sensor"),
        (lambda e: _set(e, "p", 0), "polarity"),
        (lambda e: e[:0], "no events"),
    ],
)
def test_a_bad_event_file_is_one_clear_error(tmp_path, change, message):
    path = tmp_path / "bad.npy"
    np.save(path, change(recording(windows=1)))
    with pytest.raises(CameraError, match=message) as caught:
        EventFileCamera(path, W, H, BINS, WINDOW_MS, fps=20)
    assert "\n" not in str(caught.value) and str(path) in str(caught.value)


def test_a_file_that_is_not_an_array_is_one_clear_error(tmp_path):
    path = tmp_path / "text.npy"
    path.write_text("x,y,t,p\n")
    with pytest.raises(CameraError, match=r"not a readable \.npy event array"):
        EventFileCamera(path, W, H, BINS, WINDOW_MS, fps=20)


def test_the_factory_opens_an_event_file_and_refuses_other_sources_for_events(tmp_path):
    path = tmp_path / "drive.npy"
    write_event_file(path, recording(windows=1))
    config = CameraConfig(uri=str(path), format="events", width=W, height=H, fps=20)
    assert isinstance(open_camera(config), EventFileCamera)
    with pytest.raises(CameraError, match="reads an event file"):
        open_camera(CameraConfig(uri="/dev/video0", format="events", width=W, height=H, fps=20))


def test_synthetic_events_are_normalised_voxel_grids_of_the_declared_shape():
    camera = SyntheticCamera(
        FORMATS["events"], W, H, fps=20, clock=FakeClock(), event_bins=BINS, event_window_ms=WINDOW_MS
    )
    camera.open()
    grid = camera.read_latest().pixels
    assert FrameSpec.of(CameraConfig(format="events", width=W, height=H, event_bins=BINS)).mismatch(grid) == ""
    filled = grid[grid != 0]
    assert len(filled) > 100 and abs(filled.mean()) < 1e-4 and abs(filled.std() - 1) < 1e-3


def test_a_voxel_grid_is_resized_bin_by_bin_into_the_network_input():
    grid = np.random.default_rng(0).normal(size=(BINS, 24, 32)).astype(np.float32)
    preprocess = preprocessor_for(VoxelPreprocess("voxel", 16, 12, "area", BINS))
    tensor = preprocess(grid)
    assert tensor.shape == (1, BINS, 12, 16) and tensor.dtype == np.float32
    blocks = grid.reshape(BINS, 12, 2, 16, 2).mean(axis=(2, 4))  # area: the mean of each 2x2 block
    np.testing.assert_allclose(tensor[0], blocks, atol=1e-5)
    with pytest.raises(ValueError, match="5xHxW float32 voxel grid"):
        preprocess(grid[:3])


def _set(events: np.ndarray, field: str, value: int) -> np.ndarray:
    events = events.copy()
    events[field][0] = value
    return events
