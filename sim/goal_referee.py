"""The referee of a room: the run is won when the robot stands at the goal's view, within a
distance and a heading of the pose the target view was taken from ("Path Planning for Autonomous Mobile Robots").
It ends lost on a collision or at the time limit; there is no course to leave. The course it
draws and measures progress along is the straight way from the start to the goal."""

import math

from sim.course import Place, Referee, Result, Track
from sim.room import pose_error


class GoalReferee(Referee):
    def __init__(
        self, track: Track, goal: tuple[float, float, float], distance_m: float, angle_deg: float, time_limit_s: float
    ) -> None:
        """track: the straight way from the start to the goal."""
        super().__init__(track, half_width_m=math.inf, grace_s=0.0, time_limit_s=time_limit_s)
        self.goal = goal
        self.distance_allowed_m = distance_m
        self.angle_allowed_rad = math.radians(angle_deg)
        self._start_error = max(track.length_m, 1e-6)
        self.closest_m = self._start_error

    @property
    def completion(self) -> float:
        """1 at the goal; short of it, how much of the start's distance to the goal was closed, at best."""
        if self.result is Result.FINISHED:
            return 1.0
        return max(0.0, 1.0 - self.closest_m / self._start_error)

    def _judge(self, t_ns: int, x: float, y: float, yaw: float, place: Place, collided: bool) -> None:
        """By the pose at the goal, instead of the progress along a course."""
        ahead, left, turn = pose_error((x, y, yaw), self.goal)
        distance = math.hypot(ahead, left)
        self.closest_m = min(self.closest_m, distance)
        self._heading_error_sum += abs(turn)
        self._samples += 1
        if collided:
            self.collisions += 1
            self._end(Result.COLLISION)
        elif distance <= self.distance_allowed_m and abs(turn) <= self.angle_allowed_rad:
            self._end(Result.FINISHED)
        elif t_ns > self.time_limit_ns:
            self._end(Result.TIMEOUT)
