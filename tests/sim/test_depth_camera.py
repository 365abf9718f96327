"""The D415-like depth camera: geometry of walls, floor and ceiling, its units, range and faults."""

import numpy as np
import pytest

from sim.depth_camera import DepthCameraModel, DepthRenderer

# A straight corridor along +x, 3 m wide, closed by a wall at x = 10.
WALLS = np.array(
    [
        [[-5.0, 1.5], [10.0, 1.5]],
        [[-5.0, -1.5], [10.0, -1.5]],
        [[10.0, -1.5], [10.0, 1.5]],
    ]
)
CLEAN = DepthCameraModel(noise_per_m=0.0, dropout=0.0, left_band_px=0)


def test_the_centre_column_sees_the_end_wall_and_the_side_columns_the_side_walls():
    renderer = DepthRenderer(WALLS, CLEAN)
    distance = renderer.wall_distance(4.0, 0.0, 0.0)
    assert distance[319] == pytest.approx(6.0, rel=1e-3) and distance[320] == pytest.approx(6.0, rel=1e-3)
    # The leftmost ray points 32.5 degrees left, so it meets the left wall 1.5 / sin(32.5) m away.
    assert distance[0] == pytest.approx(1.5 / np.sin(np.radians(32.5)), rel=1e-2)
    assert distance[-1] == pytest.approx(distance[0], rel=1e-6)  # and the mirror image on the right


def test_yaw_turns_the_view_counter_clockwise():
    renderer = DepthRenderer(WALLS, CLEAN)
    left = renderer.wall_distance(4.0, 0.0, np.radians(20))
    # Turned 20 degrees left, the centre ray meets the left wall: 1.5 / sin(20).
    assert (left[319] + left[320]) / 2 == pytest.approx(1.5 / np.sin(np.radians(20)), rel=1e-3)


def test_depth_is_along_the_optical_axis_in_millimetres_with_floor_and_ceiling():
    model = CLEAN
    frame = DepthRenderer(WALLS, model).render(4.0, 0.0, 0.0)
    assert frame.dtype == np.uint16 and frame.shape == (480, 640)
    assert abs(int(frame[240, 320]) - 6000) <= 2  # the end wall, 6 m ahead
    focal = 320 / np.tan(np.radians(32.5))
    y_c = (479.5 - 240) / focal
    assert abs(int(frame[479, 320]) - 1000 * model.mount_height_m / y_c) <= 1  # the floor at the bottom row
    assert abs(int(frame[0, 320]) - 1000 * (model.ceiling_m - model.mount_height_m) / y_c) <= 1  # the ceiling
    # The side wall seen by the leftmost column, at mid height, is 1.5 / sin(32.5) m along the ray.
    assert abs(int(frame[240, 0]) - 1000 * 1.5 / np.sin(np.radians(32.5)) * np.cos(np.radians(32.5))) <= 20


def test_nothing_nearer_than_0_3_m_or_beyond_20_m_and_the_left_band_has_no_depth():
    model = DepthCameraModel(noise_per_m=0.0, dropout=0.0)
    far = DepthRenderer(np.array([[[30.0, -50.0], [30.0, 50.0]]]), model).render(0.0, 0.0, 0.0)
    assert far[240, 320] == 0  # the only wall is 30 m away
    near = DepthRenderer(np.array([[[0.2, -5.0], [0.2, 5.0]]]), model).render(0.0, 0.0, 0.0)
    assert near[240, 320] == 0  # 0.2 m: too near for the stereo pair
    frame = DepthRenderer(WALLS, model).render(4.0, 0.0, 0.0)
    assert np.all(frame[:, : model.left_band_px] == 0) and np.all(frame[:, model.left_band_px :] > 0)


def test_noise_grows_with_the_square_of_the_range_and_dropouts_are_rare():
    model = DepthCameraModel(dropout=0.01, left_band_px=0)
    renderer = DepthRenderer(WALLS, model, seed=1)
    near = np.stack([renderer.render(8.0, 0.0, 0.0) for _ in range(40)]).astype(float)  # wall at 2 m
    far = np.stack([renderer.render(0.0, 0.0, 0.0) for _ in range(40)]).astype(float)  # wall at 10 m
    centre = (slice(None), slice(200, 250), slice(300, 340))  # above where the floor is nearer than 10 m
    near_std = near[centre][near[centre] > 0].std()
    far_std = far[centre][far[centre] > 0].std()
    assert near_std == pytest.approx(1000 * 0.0025 * 2.0**2, rel=0.15)
    assert far_std / near_std == pytest.approx(25.0, rel=0.2)  # (10 / 2) ** 2
    assert 0.005 < (near == 0).mean() < 0.02
