"""The simulated event camera: threshold crossings of log intensity, refractory time and shot noise."""

import math

import numpy as np
import pytest

from runtime.capture.event_format import EVENT_DTYPE, event_array_error
from sim.event_camera import LOG_EPS, EventCamera, EventCameraModel
from sim.scene import build_scene
from sim.style import load_style

W, H = 16, 12
IDEAL = EventCameraModel(width=W, height=H, sigma_c=0.0, refractory_ns=0, shot_noise_hz=0.0)
MS = 1_000_000


def grey(level: int) -> np.ndarray:
    return np.full((H, W), level, np.uint8)


def crossings(a: int, b: int, contrast: float) -> int:
    return math.floor(abs(math.log((b / 255 + LOG_EPS) / (a / 255 + LOG_EPS))) / contrast)


def test_the_first_frame_gives_no_events():
    assert len(EventCamera(IDEAL).events(grey(100), 0)) == 0


def test_brightening_fires_one_positive_event_per_threshold_crossed_at_interpolated_times():
    camera = EventCamera(IDEAL)
    camera.events(grey(40), 0)
    out = camera.events(grey(160), 10 * MS)
    n = crossings(40, 160, IDEAL.contrast)
    assert n >= 3
    assert out.dtype == EVENT_DTYPE and event_array_error(out, W, H) == ""
    assert len(out) == n * W * H and np.all(out["p"] == 1)
    times = np.unique(out["t"])
    assert len(times) == n and times[0] > 0 and times[-1] <= 10 * MS  # each crossing between the frames
    assert np.all(np.diff(out["t"]) >= 0)


def test_darkening_fires_negative_events_and_no_change_fires_none():
    camera = EventCamera(IDEAL)
    camera.events(grey(200), 0)
    out = camera.events(grey(50), 5 * MS)
    assert len(out) == crossings(200, 50, IDEAL.contrast) * W * H and np.all(out["p"] == -1)
    assert len(camera.events(grey(50), 10 * MS)) == 0


def test_a_change_inside_the_refractory_time_fires_later_not_never():
    model = EventCameraModel(width=W, height=H, sigma_c=0.0, refractory_ns=20 * MS, shot_noise_hz=0.0)
    camera = EventCamera(model)
    camera.events(grey(40), 0)
    n = crossings(40, 160, model.contrast)
    first = camera.events(grey(160), 1 * MS)
    assert len(first) == W * H  # one event per pixel, then blind
    later = [camera.events(grey(160), t * MS) for t in range(2, 200, 5)]
    fired = np.concatenate([first, *later])
    assert len(fired) == n * W * H  # every crossing fired in the end
    per_pixel = np.sort(fired[(fired["x"] == 3) & (fired["y"] == 4)]["t"])
    assert np.all(np.diff(per_pixel) >= 20 * MS)


def test_shot_noise_fires_at_its_rate_with_either_polarity():
    model = EventCameraModel(width=W, height=H, sigma_c=0.0, refractory_ns=0, shot_noise_hz=5.0)
    camera = EventCamera(model, seed=1)
    camera.events(grey(100), 0)
    out = np.concatenate([camera.events(grey(100), t * 10 * MS) for t in range(1, 201)])  # 2 s
    expected = 5.0 * W * H * 2.0  # 1920
    assert abs(len(out) - expected) < 5 * math.sqrt(expected)
    assert 0.4 < np.mean(out["p"] == 1) < 0.6


def test_threshold_mismatch_differs_by_pixel_and_is_seeded():
    model = EventCameraModel(width=W, height=H, sigma_c=0.05, refractory_ns=0, shot_noise_hz=0.0)

    def counts(seed: int) -> np.ndarray:
        camera = EventCamera(model, seed)
        camera.events(grey(40), 0)
        out = camera.events(grey(220), 10 * MS)
        return np.bincount(out["y"].astype(int) * W + out["x"], minlength=W * H)

    assert len(np.unique(counts(0))) > 1  # pixels cross different numbers of thresholds
    assert np.array_equal(counts(0), counts(0)) and not np.array_equal(counts(0), counts(1))


def test_the_maze_event_sensor_sees_motion_and_hands_out_each_window_once():
    scene = build_scene("maze", 3, load_style("default"), camera_px=(128, 96), events=True)
    sensor = scene.event_sensor
    assert sensor is not None
    x, y, yaw = scene.start
    for k in range(6):  # standing still for 50 ms: shot noise only
        sensor.sample(x, y, yaw, k * 10 * MS)
    still = sensor.take(before_ns=50 * MS)
    for k in range(6, 11):  # then turning at 90 degrees a second
        sensor.sample(x, y, yaw + math.radians(0.9) * (k - 5), k * 10 * MS)
    turning = sensor.take(before_ns=100 * MS)
    assert len(turning) > 20 * max(1, len(still))  # edges sweep across the sensor
    assert np.all(still["t"] < 50 * MS) and np.all((turning["t"] >= 50 * MS) & (turning["t"] < 100 * MS))
    assert event_array_error(turning, 128, 96) == ""
    assert len(sensor.take(before_ns=100 * MS)) == 0  # handed out once


def test_an_event_camera_outside_the_maze_is_refused():
    with pytest.raises(ValueError, match="only in the maze world"):
        build_scene("corridor", 3, load_style("default"), events=True)
