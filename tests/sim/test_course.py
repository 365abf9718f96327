"""Progress along a course and the referee's verdicts, on an injected time."""

import math

import numpy as np
import pytest

from sim.course import FINISH_M, Referee, Result, Track

S = 1_000_000_000
L_SHAPE = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])


def test_locate_gives_arc_length_and_a_signed_lateral_offset():
    track = Track(L_SHAPE)
    assert track.length_m == pytest.approx(20.0)
    for x in (1.0, 2.0, 3.0):  # it follows the robot along
        track.locate(x, 0.5)
    place = track.locate(4.0, 0.5)
    assert place.s_m == pytest.approx(4.0, abs=0.11)
    assert place.lateral_m == pytest.approx(0.5, abs=1e-6)  # REP 103: left is positive
    assert place.tangent_rad == pytest.approx(0.0)


def test_progress_never_jumps_to_a_part_of_the_course_far_ahead():
    """A U-turn course passes 2 m from its start; standing there, progress is the start, not the end."""
    track = Track(np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 2.0], [0.0, 2.0]]))
    assert track.locate(1.0, 0.9).s_m < 2.0


def _referee(grace_s: float = 1.0, limit_s: float = 100.0) -> Referee:
    return Referee(Track(L_SHAPE), half_width_m=1.5, grace_s=grace_s, time_limit_s=limit_s)


def test_a_run_to_the_end_finishes_with_completion_one():
    referee = _referee()
    for i in range(101):
        s = 0.2 * i
        x, y = (s, 0.0) if s <= 10 else (10.0, s - 10)
        referee.observe(i * S // 10, x, y, 0.0 if s <= 10 else math.pi / 2, collided=False)
    assert referee.result is Result.FINISHED
    assert referee.completion == 1.0
    assert referee.mean_abs_heading_error_deg < 1.0
    assert referee.progress_m >= 20.0 - FINISH_M


def test_off_course_fails_only_after_the_grace_time():
    referee = _referee(grace_s=1.0)
    referee.observe(0, 2.0, 0.0, 0.0, False)
    referee.observe(1 * S, 2.0, 2.0, 0.0, False)  # 2 m out, beyond the 1.5 m half width
    referee.observe(int(1.9 * S), 2.0, 2.0, 0.0, False)
    assert referee.result is Result.RUNNING
    referee.observe(int(2.1 * S), 2.0, 2.0, 0.0, False)
    assert referee.result is Result.OFF_COURSE


def test_coming_back_in_time_resets_the_grace():
    referee = _referee(grace_s=1.0)
    referee.observe(0, 2.0, 2.0, 0.0, False)
    referee.observe(int(0.9 * S), 2.5, 0.0, 0.0, False)
    referee.observe(int(1.5 * S), 3.0, 2.0, 0.0, False)
    assert referee.result is Result.RUNNING


def test_a_collision_ends_the_run_and_is_counted():
    referee = _referee()
    referee.observe(0, 1.0, 0.0, 0.0, collided=True)
    referee.observe(S, 2.0, 0.0, 0.0, collided=True)  # after the end, nothing more is judged
    assert referee.result is Result.COLLISION
    assert referee.collisions == 1
    assert referee.judged_ns == 0  # the time of the end, not of the poses after it


def test_a_run_still_going_has_been_judged_up_to_its_last_pose():
    referee = _referee()
    referee.observe(0, 1.0, 0.0, 0.0, False)
    referee.observe(3 * S, 2.0, 0.0, 0.0, False)
    assert referee.result is Result.RUNNING
    assert referee.judged_ns == 3 * S  # what a run stopped by hand reports as its time


def test_out_of_time():
    referee = _referee(limit_s=5.0)
    referee.observe(6 * S, 1.0, 0.0, 0.0, False)
    assert referee.result is Result.TIMEOUT


def test_a_junction_is_passed_once_the_robot_is_past_its_cell_along_the_course():
    referee = Referee(Track(L_SHAPE), half_width_m=1.0, grace_s=1.0, time_limit_s=100.0, junctions_m=(4.0, 10.0))
    referee.observe(0, 2.9, 0.0, 0.0, False)
    assert (referee.junctions_reached, referee.junctions_passed) == (0, 0)
    referee.observe(S, 3.5, 0.0, 0.0, False)  # in the first junction's cell
    assert (referee.junctions_reached, referee.junctions_passed) == (1, 0)
    referee.observe(2 * S, 5.3, 0.0, 0.0, False)  # past it
    assert (referee.junctions_reached, referee.junctions_passed) == (1, 1)
    for i, x in enumerate((7.0, 9.2, 9.6)):  # into the second junction's cell at the corner
        referee.observe((3 + i) * S, x, 0.0, 0.0, False)
    referee.observe(6 * S, 9.6, -1.5, -math.pi / 2, False)  # and out of it to the right, not the course's left
    referee.observe(8 * S, 9.6, -2.0, -math.pi / 2, False)
    assert referee.result is Result.OFF_COURSE
    assert (referee.junctions_reached, referee.junctions_passed) == (2, 1)
