"""What the page shows of a frame: colour as it is, depth and events in false colour."""

import numpy as np

from profiles.camera_format import FORMATS
from runtime.web.view import viewable


def test_colour_is_shown_as_it_is():
    frame = np.random.default_rng(0).integers(0, 255, (4, 6, 3), np.uint8)
    assert viewable(frame, FORMATS["bgr8"]) is frame


def test_depth_is_warmer_nearer_and_black_where_nothing_returned():
    depth = np.array([[500, 4000, 0]], np.uint16)  # millimetres: near, far, no return
    view = viewable(depth, FORMATS["depth16_mm"])
    assert view.shape == (1, 3, 3) and view.dtype == np.uint8
    near, far, none = view[0].astype(int)
    assert near[2] > far[2] and near[0] < far[0]  # red near, blue far (TURBO)
    assert (none == 0).all()
    metres = viewable(depth.astype(np.float32) / 1000, FORMATS["depth32f_m"])
    assert (metres == view).all()


def test_events_show_brightening_red_and_darkening_blue():
    grid = np.zeros((5, 1, 3), np.float32)
    grid[:, 0, 0] = 1.0
    grid[:, 0, 1] = -0.5
    view = viewable(grid, FORMATS["events"])
    assert view[0, 0].tolist() == [0, 0, 255] and view[0, 1].tolist() == [127, 0, 0]
    assert view[0, 2].tolist() == [0, 0, 0]
