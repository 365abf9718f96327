"""The upward fisheye: a yaw of the robot only rotates the image about its centre, the trail ahead
is below the centre, and objects hide what is behind them."""

import numpy as np
import pytest

from sim.fisheye_camera import FisheyeRenderer, Look
from sim.trail import Trail, generate

TRAIL = generate(2)


@pytest.fixture(scope="module")
def renderer():
    return FisheyeRenderer(TRAIL)


def _mismatch(a: np.ndarray, b: np.ndarray) -> float:
    return float((np.abs(a.astype(int) - b.astype(int)).max(axis=2) > 8).mean())


@pytest.mark.parametrize("turns", [1, 2, 3])
def test_a_yaw_only_rotates_the_image_about_its_centre(renderer, turns):
    """The label synthesis of "Uncalibrated Spherical Images" rests on this. Quarter turns map pixels onto pixels,
    so the rotated image must match the rendered one almost everywhere; what differs is texels and
    silhouette edges that fall on a rounding boundary."""
    x, y = TRAIL.centreline[40]
    yaw = 0.3
    before = renderer.render(x, y, yaw)
    after = renderer.render(x, y, yaw + turns * np.pi / 2)
    # A yaw to the left turns the image counter-clockwise as displayed, which is np.rot90's sense.
    assert _mismatch(after, np.rot90(before, turns)) < 0.01
    if turns % 2:  # a half turn is the same either way round
        assert _mismatch(after, np.rot90(before, -turns)) > 0.05  # the other sense does not match


def test_the_trail_ahead_is_below_the_centre(renderer):
    """Facing along the trail from its start, the ground straight ahead is trail and behind is grass."""
    x, y = TRAIL.centreline[0]
    image = renderer.render(x, y, TRAIL.start_heading_rad).astype(float)
    look = Look()
    trail_colour = np.array(look.paved if TRAIL.paved else look.unpaved, float)
    ahead = image[455:465, 235:245].reshape(-1, 3).mean(axis=0)  # in the ground ring, below the centre
    behind = image[15:25, 235:245].reshape(-1, 3).mean(axis=0)  # above it
    assert np.linalg.norm(ahead - trail_colour) < np.linalg.norm(behind - trail_colour)
    assert np.linalg.norm(behind - np.array(look.grass, float)) < np.linalg.norm(behind - trail_colour)


def test_the_trail_runs_on_ahead_of_the_finish(renderer):
    """At the course's end the ground ahead is trail, not a dead end in the grass."""
    x, y = TRAIL.centreline[-1]
    dx, dy = TRAIL.centreline[-1] - TRAIL.centreline[-2]
    image = renderer.render(x, y, np.arctan2(dy, dx)).astype(float)
    look = Look()
    trail_colour = np.array(look.paved if TRAIL.paved else look.unpaved, float)
    ahead = image[445:450, 237:243].reshape(-1, 3).mean(axis=0)  # 5.3 to 6.2 m ahead
    assert np.linalg.norm(ahead - trail_colour) < np.linalg.norm(ahead - np.array(look.grass, float))


def test_an_object_hides_the_ground_beyond_it_and_the_sky_below_its_top():
    # One tree 5 m due east of the camera, 1 m in radius and 6 m tall; the trail runs far away.
    tree = np.array([[5.0, 0.0, 1.0, 6.0, 1.0]])
    trail = Trail(0, 2.0, True, np.array([[0.0, 50.0], [0.25, 50.0]]), tree)
    renderer = FisheyeRenderer(trail)
    distance, top, kind = renderer.objects_by_azimuth(0.0, 0.0)
    east = 0  # the first bin starts at azimuth 0, due east
    assert distance[east] == pytest.approx(4.0, abs=0.01)
    assert top[east] == pytest.approx(np.arctan2(6.0 - 1.9, 4.0), abs=1e-3)
    assert kind[east] == 1
    assert np.isinf(distance[1024])  # due west: nothing
    # Facing east, the tree stands straight ahead: below the centre, from the horizon up to its top.
    image = renderer.render(0.0, 0.0, 0.0)
    tree_colour = np.array(Look().objects[1])
    horizon_row = 240 + round(196.4)  # r = f * 90 degrees below the centre
    assert np.array_equal(image[horizon_row - 5, 240], tree_colour)  # just above the horizon
    assert not np.array_equal(image[60, 240], tree_colour)  # far above its top


def test_the_same_seed_renders_the_same_image():
    first = FisheyeRenderer(TRAIL, seed=1).render(*TRAIL.centreline[10], 1.0)
    second = FisheyeRenderer(TRAIL, seed=1).render(*TRAIL.centreline[10], 1.0)
    assert np.array_equal(first, second)
    assert first.shape == (480, 480, 3) and first.dtype == np.uint8
    assert (first[0, 0] == 0).all()  # outside the fisheye circle
