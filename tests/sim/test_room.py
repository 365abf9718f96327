"""Rooms for the goal profile: a room, a goal and a start from a seed; the camera among its walls;
the referee that judges reaching the goal's view; the expert's moves towards it."""

import math
from dataclasses import replace

import numpy as np
import pytest

from profiles import load_profile
from sim.course import Result
from sim.expert import GoalExpert, view_centre
from sim.rays import clearance
from sim.room import CLEARANCE_M, START_DISTANCE_M, START_TURN_DEG, generate, pose_error
from sim.scene import build_scene, referee_for, scene_for
from sim.style import load_style

PROFILE = load_profile("goal")
FORWARD, BACKWARD, LEFT, RIGHT, CCW, CW = range(6)


def test_the_same_seed_gives_the_same_room_and_another_seed_another():
    a, b, c = generate(5), generate(5), generate(6)
    assert np.array_equal(a.walls, b.walls) and a.goal == b.goal and a.start == b.start
    assert a.goal != c.goal


@pytest.mark.parametrize("seed", range(20))
def test_the_start_is_near_the_goal_and_both_are_clear_of_the_walls(seed):
    room = generate(seed)
    ahead, left, turn = pose_error(room.start, room.goal)
    assert START_DISTANCE_M[0] <= math.hypot(ahead, left) <= START_DISTANCE_M[1]
    assert abs(math.degrees(turn)) <= START_TURN_DEG + 1e-9
    for x, y, _ in (room.goal, room.start):
        assert clearance(room.walls, x, y) >= CLEARANCE_M


def test_pose_error_is_the_goal_seen_from_the_robot():
    ahead, left, turn = pose_error((1.0, 1.0, math.pi / 2), (1.0, 3.0, 0.0))  # facing north, goal 2 m north
    assert (ahead, left) == pytest.approx((2.0, 0.0))
    assert turn == pytest.approx(-math.pi / 2)  # its heading is a quarter turn clockwise


def test_the_camera_sees_the_room_and_a_turn_shifts_the_view():
    scene = scene_for(PROFILE, 3, load_style("default"))
    x, y, yaw = scene.goal
    view = scene.render(x, y, yaw)
    assert view.shape == (PROFILE.camera.height, PROFILE.camera.width, 3) and view.dtype == np.uint8
    assert view.std() > 10  # patterns, not a blank wall
    # A turn to the left moves what was left of centre towards the centre: columns shift right.
    column_deg = 70.0 / PROFILE.camera.width
    turned = scene.render(x, y, yaw + math.radians(20 * column_deg))
    grey, turned_grey = view.mean(axis=(0, 2)), turned.mean(axis=(0, 2))
    errors = {s: np.abs(grey[60 - s : 200 - s] - turned_grey[60:200]).mean() for s in range(0, 41)}
    assert 16 <= min(errors, key=errors.get) <= 24


def test_the_referee_finishes_at_the_goal_view_within_distance_and_angle():
    scene = build_scene("room", 4, load_style("default"), camera_px=(64, 48))
    referee = referee_for(PROFILE, scene)
    gx, gy, gyaw = scene.goal
    tolerance = PROFILE.world.goal_distance_m
    referee.observe(0, *scene.start, collided=False)
    assert referee.result is Result.RUNNING and referee.completion == 0.0
    referee.observe(1, gx + tolerance * 0.9, gy, gyaw + math.radians(PROFILE.world.goal_angle_deg + 5), False)
    assert referee.result is Result.RUNNING  # at the place, turned too far
    assert referee.completion > 0.5
    referee.observe(2, gx + tolerance * 0.9, gy, gyaw, False)
    assert referee.result is Result.FINISHED and referee.completion == 1.0


def test_a_room_run_ends_on_a_collision_or_at_its_time_limit():
    scene = build_scene("room", 4, load_style("default"), camera_px=(64, 48))
    referee = referee_for(PROFILE, scene)
    referee.observe(0, *scene.start, collided=True)
    assert referee.result is Result.COLLISION and referee.collisions == 1
    referee = referee_for(PROFILE, scene)
    referee.observe(referee.time_limit_ns + 1, *scene.start, collided=False)
    assert referee.result is Result.TIMEOUT


def box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """The four walls of a rectangular room, (4, 2, 2)."""
    corners = [(x0, y0), (x0, y1), (x1, y1), (x1, y0)]
    return np.array([(corners[k], corners[(k + 1) % 4]) for k in range(4)], np.float64)


ROOM = box(-5.0, -5.0, 5.0, 5.0)


def test_the_expert_turns_first_then_closes_the_larger_distance():
    expert = GoalExpert(PROFILE)
    here = (0.0, 0.0, 0.0)
    assert expert.class_at(here, (1.0, 0.5, math.radians(20)), ROOM) == CCW
    assert expert.class_at(here, (1.0, 0.5, math.radians(-20)), ROOM) == CW
    assert expert.class_at(here, (1.0, 0.5, 0.0), ROOM) == FORWARD
    assert expert.class_at(here, (-1.0, 0.5, 0.0), ROOM) == BACKWARD
    assert expert.class_at(here, (0.2, 0.5, 0.0), ROOM) == LEFT
    assert expert.class_at(here, (0.2, -0.5, 0.0), ROOM) == RIGHT


def test_the_expert_turns_by_where_the_goal_s_view_is_centred_not_by_the_heading_error():
    expert = GoalExpert(PROFILE)
    near_wall = box(-5.0, -5.0, 2.0, 5.0)  # the goal looks at a wall 2 m ahead of it
    goal = (0.0, 1.0, 0.0)
    assert view_centre(goal, near_wall) == pytest.approx((2.0, 1.0))
    # Facing the goal's way 1 m to its right, the robot sees the wall the goal sees 27 degrees to
    # its left: it turns to it rather than strafing, as the view's content is shifted like a turn.
    assert expert.class_at((0.0, 0.0, 0.0), goal, near_wall) == CCW
    # Facing that point, it strafes; where the wall is far, the same offset is a strafe at once.
    assert expert.class_at((0.0, 0.0, math.atan2(1.0, 2.0)), goal, near_wall) == LEFT
    assert expert.class_at((0.0, 0.0, 0.0), goal, box(-5.0, -5.0, 40.0, 5.0)) == LEFT
    # At the goal's place, the turn is the heading error, either way.
    assert expert.class_at((0.0, 1.0, math.radians(-12)), goal, near_wall) == CCW
    assert expert.class_at((0.0, 1.0, math.radians(12)), goal, near_wall) == CW


def test_a_view_needs_a_wall_ahead():
    with pytest.raises(ValueError, match="no wall ahead"):
        view_centre((0.0, 0.0, math.pi), box(1.0, -1.0, 2.0, 1.0))


def test_the_expert_follows_the_profiles_class_order():
    steering = PROFILE.steering
    order = [5, 4, 3, 2, 1, 0]  # the same moves, listed backwards
    reordered = replace(
        PROFILE,
        steering=replace(
            steering,
            classes_deg=tuple(steering.classes_deg[i] for i in order),
            classes_forward=tuple(steering.classes_forward[i] for i in order),
            classes_lateral=tuple(steering.classes_lateral[i] for i in order),
        ),
    )
    assert GoalExpert(reordered).class_at((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), ROOM) == order.index(FORWARD)
