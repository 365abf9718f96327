"""Where the robot is along its course, and the referee's verdict on the run.

A course is a centreline from the start to the finish. Progress is the arc length of the nearest
centreline point, searched near the last one, so a course that passes close to itself further on
is never mistaken for a shortcut.
"""

import enum
import itertools
import math
from dataclasses import dataclass

import numpy as np

SAMPLE_M = 0.1
SEARCH_M = 3.0  # how far along the centreline to look from the last nearest point
FINISH_M = 0.5  # progress this close to the end counts as finished


class Result(enum.Enum):
    RUNNING = "running"
    FINISHED = "finished"
    COLLISION = "collision"
    OFF_COURSE = "off_course"
    TIMEOUT = "timeout"


@dataclass(frozen=True)
class Place:
    s_m: float  # arc length of the nearest centreline point
    lateral_m: float  # signed distance from the centreline, positive to the left
    tangent_rad: float  # the course's heading there


class Track:
    """locate() follows the robot: it searches SEARCH_M either side of the last place, so it must be
    called at least every few metres of travel."""

    def __init__(self, centreline: np.ndarray) -> None:
        points = [centreline[0]]
        for a, b in itertools.pairwise(centreline):
            steps = max(1, math.ceil(np.linalg.norm(b - a) / SAMPLE_M))
            points += [a + (b - a) * (i / steps) for i in range(1, steps + 1)]
        self.points = np.array(points)
        step = np.diff(self.points, axis=0)
        self.s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(step, axis=1))])
        self.tangent = np.arctan2(step[:, 1], step[:, 0])
        self.tangent = np.append(self.tangent, self.tangent[-1])
        self.length_m = float(self.s[-1])
        self._window = math.ceil(SEARCH_M / SAMPLE_M)
        self._index = 0

    def locate(self, x: float, y: float) -> Place:
        lo = max(0, self._index - self._window)
        hi = min(len(self.points), self._index + self._window + 1)
        d2 = ((self.points[lo:hi] - (x, y)) ** 2).sum(axis=1)
        self._index = lo + int(d2.argmin())
        i = self._index
        tangent = float(self.tangent[i])
        dx, dy = x - self.points[i, 0], y - self.points[i, 1]
        lateral = -math.sin(tangent) * dx + math.cos(tangent) * dy
        return Place(float(self.s[i]), lateral, tangent)

    def point_at(self, s_m: float) -> np.ndarray:
        return self.points[min(len(self.points) - 1, int(np.searchsorted(self.s, s_m)))]


def wrap_rad(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


class Referee:
    """Judges a run from the poses the world reports: finished, collided, off course or out of time."""

    def __init__(
        self,
        track: Track,
        half_width_m: float,
        grace_s: float,
        time_limit_s: float,
        junctions_m: tuple[float, ...] = (),
    ) -> None:
        self.track = track
        self.half_width_m = half_width_m
        self.junctions_m = junctions_m
        self.grace_ns = round(grace_s * 1e9)
        self.time_limit_ns = round(time_limit_s * 1e9)
        self.result = Result.RUNNING
        self.progress_m = 0.0
        self.distance_m = 0.0
        self.collisions = 0
        self.judged_ns = 0  # world time of the last pose judged: the end, or now if still running
        self._off_since_ns: int | None = None
        self._heading_error_sum = 0.0
        self._samples = 0
        self._last: tuple[float, float] | None = None

    @property
    def completion(self) -> float:
        return min(1.0, self.progress_m / self.track.length_m)

    @property
    def junctions_reached(self) -> int:
        """Junctions whose cell the robot entered along the course (it reaches half a width before)."""
        return sum(self.progress_m >= s - self.half_width_m for s in self.junctions_m)

    @property
    def junctions_passed(self) -> int:
        """Junctions left by the course's way: past the junction's cell along the course. Turning
        into a side branch takes the robot off course before it gets there."""
        return sum(self.progress_m > s + self.half_width_m for s in self.junctions_m)

    @property
    def mean_abs_heading_error_deg(self) -> float:
        return math.degrees(self._heading_error_sum / self._samples) if self._samples else 0.0

    def observe(self, t_ns: int, x: float, y: float, yaw: float, collided: bool) -> Place:
        place = self.track.locate(x, y)
        if self._last is not None:
            self.distance_m += math.hypot(x - self._last[0], y - self._last[1])
        self._last = (x, y)
        if self.result is Result.RUNNING:
            self.judged_ns = t_ns
            self.progress_m = max(self.progress_m, place.s_m)
            self._judge(t_ns, x, y, yaw, place, collided)
        return place

    def _judge(self, t_ns: int, x: float, y: float, yaw: float, place: Place, collided: bool) -> None:
        self._heading_error_sum += abs(wrap_rad(yaw - place.tangent_rad))
        self._samples += 1
        off = abs(place.lateral_m) > self.half_width_m
        if not off:
            self._off_since_ns = None
        elif self._off_since_ns is None:
            self._off_since_ns = t_ns
        if collided:
            self.collisions += 1
            self._end(Result.COLLISION)
        elif self.progress_m >= self.track.length_m - FINISH_M:
            self._end(Result.FINISHED)
        elif self._off_since_ns is not None and t_ns - self._off_since_ns > self.grace_ns:
            self._end(Result.OFF_COURSE)
        elif t_ns > self.time_limit_ns:
            self._end(Result.TIMEOUT)

    def _end(self, result: Result) -> None:
        if result is Result.FINISHED:
            self.progress_m = self.track.length_m  # the finish line is FINISH_M short of the end
        self.result = result
