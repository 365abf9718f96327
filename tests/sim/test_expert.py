"""The expert that labels training frames drives every kind of course to its end on its own, and
its spherical labels move with the robot's yaw exactly as rotation label synthesis assumes."""

import math
import random

import cv2
import numpy as np
import pytest

from export.sim_recording import Wander, depth_path, record_course
from profiles import load_profile
from runtime.capture.event_format import read_event_file
from sim.course import Result, Track
from sim.expert import LOOKAHEAD_M, NEAREST_AIM_M, SIGHT_CLEARANCE_M, Expert
from sim.scene import Scene, build_scene
from sim.style import load_style

from ..event_profile import write_event_profile


@pytest.mark.parametrize(("name", "seed"), [("spherical", 3), ("scooter", 3), ("scooter", 8)])
def test_the_wandering_driver_finishes_a_course(tmp_path, name, seed):
    """Perturbed, through the median filter and the plant, as navrun would drive: it must still finish,
    so the data shows recoveries rather than crashes."""
    profile = load_profile(name)
    recording = record_course(
        profile, load_style("default"), seed, tmp_path, every=50, wander=Wander(), rng=random.Random(0), length_m=30.0
    )
    assert recording.result is Result.FINISHED
    assert recording.completion == 1.0
    assert len(recording.samples) > 3
    assert all(sample.frame.exists() for sample in recording.samples)


def test_a_spherical_label_shifts_by_one_class_per_30_degrees_of_yaw():
    profile = load_profile("spherical")
    scene = build_scene("trail", 4, load_style("default"), 30.0)
    x, y, yaw = scene.start
    labels = [Expert(profile, scene).class_at(x, y, yaw - k * math.radians(30)) for k in range(-2, 3)]
    # Each 30 degrees the robot turns right puts the trail one class further to its left.
    assert np.diff(labels).tolist() == [1, 1, 1, 1]
    assert labels[2] == 3  # on the centreline facing along it: straight ahead


def test_scooter_labels_turn_towards_a_corner_and_saturate():
    profile = load_profile("scooter")
    scene = build_scene("corridor", 2, load_style("default"), 30.0)
    x, y, yaw = scene.start
    expert = Expert(profile, scene)
    assert expert.class_at(x, y, yaw) == 5  # centred: the handlebar straight
    labels = [expert.class_at(x, y, yaw + math.radians(d)) for d in (5, 20, 40, 60)]  # heading further left
    assert labels == sorted(labels, reverse=True) and labels[0] < 5  # ever further right
    assert labels[-1] == 0  # 60 degrees off: full right
    assert expert.class_at(x, y, yaw - math.radians(60)) == 10


def _gap(point: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """The distance from point to the segment a-b."""
    t = np.clip(np.dot(point - a, b - a) / np.dot(b - a, b - a), 0.0, 1.0)
    return float(np.linalg.norm(point - (a + t * (b - a))))


def test_a_corridor_aim_comes_nearer_where_the_line_of_sight_would_pass_close_to_a_wall():
    """A corridor 3 m wide, east for 10 m, then a left corner: its inner wall corner is at (8.5, 1.5)."""
    track = Track(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]))
    scene = Scene("corridor", 0, track, 1.5, (0.0, 0.0, 0.0), lambda x, y, yaw: None, np.zeros((0, 2, 2)), [])
    expert = Expert(load_profile("scooter"), scene)
    lookahead, clearance = LOOKAHEAD_M["corridor"], SIGHT_CLEARANCE_M["corridor"]
    assert expert.aim_s_m(5.0, 0.0, 5.0, 0.0) == 5.0 + lookahead  # on the straight: the whole lookahead
    inner_corner, robot = np.array([8.5, 1.5]), np.array([8.0, 1.0])  # on the inside, just before the corner
    assert _gap(inner_corner, robot, track.point_at(8.0 + lookahead)) < clearance
    aim = expert.aim_s_m(8.0, 1.0, 8.0, 1.0)
    assert NEAREST_AIM_M <= aim - 8.0 < lookahead
    assert _gap(inner_corner, robot, track.point_at(aim)) >= clearance


def test_an_event_camera_course_records_each_windows_events_and_the_depth_beside_them(tmp_path):
    profile = load_profile(str(write_event_profile(tmp_path)))
    recording = record_course(
        profile, load_style("default"), 6, tmp_path / "data", every=1, wander=Wander(gap_s=1e9), rng=random.Random(0),
        length_m=4.0,  # a 3 x 3 maze whose route is 5 cells, driven by the expert alone
    )  # fmt: skip
    assert recording.result is Result.FINISHED and len(recording.samples) > 20
    window_ns = 50_000_000
    counts = []
    for tick, sample in enumerate(recording.samples):
        events = read_event_file(sample.frame, 128, 96)
        t_ns = tick * window_ns  # one tick of the 20 Hz profile per sample
        assert np.all((events["t"] >= t_ns - window_ns) & (events["t"] < t_ns))
        counts.append(len(events))
        depth = cv2.imread(str(depth_path(sample.frame)), cv2.IMREAD_UNCHANGED)
        assert depth.dtype == np.uint16 and depth.shape == (96, 128) and depth.min() > 0
    assert np.median(counts) > 500  # the maze's walls sweep past as it drives
