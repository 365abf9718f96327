"""Indoor corridors for the scooter profile ("Self-Balancing Steering"): one path, about 3 m wide,
straight segments joined by left and right corners, no junctions.

A course is its centreline, a polyline from the start to the finish with 90-degree corners, and
the walls that follow from it: each side offset by half the width, mitred at the corners, closed
behind the start and beyond the finish. Coordinates are metres in the world frame, x east, y north,
headings counter-clockwise from +x (ROS REP 103).
"""

import itertools
from dataclasses import dataclass

import numpy as np

WIDTH_M = 3.0
SEGMENT_M = (6.0, 15.0)  # straight lengths between corners
CLEARANCE_M = 6.0  # distance kept between centreline segments that do not meet at a corner
ATTEMPTS = 200


@dataclass(frozen=True)
class Corridor:
    seed: int
    width_m: float
    centreline: np.ndarray  # (n, 2) vertices, start first
    walls: np.ndarray  # (m, 2, 2) wall segments: [[x0, y0], [x1, y1]]

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(np.diff(self.centreline, axis=0), axis=1).sum())

    @property
    def start_heading_rad(self) -> float:
        dx, dy = self.centreline[1] - self.centreline[0]
        return float(np.arctan2(dy, dx))


def generate(seed: int, corners: int = 6, width_m: float = WIDTH_M) -> Corridor:
    """The same seed always gives the same corridor; raises ValueError if no layout fits."""
    rng = np.random.default_rng(seed)
    for _ in range(ATTEMPTS):
        points = [np.zeros(2)]
        heading = 0
        for index in range(corners + 1):
            direction = np.array([np.cos(heading * np.pi / 2), np.sin(heading * np.pi / 2)]).round()
            points.append(points[-1] + direction * rng.uniform(*SEGMENT_M))
            if index < corners:
                heading += rng.choice((-1, 1))
        centreline = np.array(points)
        if _clear_of_itself(centreline, CLEARANCE_M):
            return Corridor(seed, width_m, centreline, _walls(centreline, width_m / 2))
    raise ValueError(f"corridor seed {seed}: no layout without crossings in {ATTEMPTS} attempts")


def _clear_of_itself(centreline: np.ndarray, clearance: float) -> bool:
    segments = list(itertools.pairwise(centreline))
    for i, first in enumerate(segments):
        for second in segments[i + 2 :]:
            if _segment_distance(*first, *second) < clearance:
                return False
    return True


def _segment_distance(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> float:
    """Between two axis-aligned segments (every corridor segment is one)."""
    lo_a, hi_a = np.minimum(a0, a1), np.maximum(a0, a1)
    lo_b, hi_b = np.minimum(b0, b1), np.maximum(b0, b1)
    gap = np.maximum(0.0, np.maximum(lo_a - hi_b, lo_b - hi_a))
    return float(np.hypot(*gap))


def _walls(centreline: np.ndarray, half_width: float) -> np.ndarray:
    """Both sides offset by half_width; at a 90-degree corner the mitre point is P + w/2 (n1 + n2)."""
    directions = np.diff(centreline, axis=0)
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    normals = np.stack([-directions[:, 1], directions[:, 0]], axis=1)  # to the left
    offsets = np.concatenate([normals[:1], normals[:-1] + normals[1:], normals[-1:]]) * half_width
    left, right = centreline + offsets, centreline - offsets
    sides = [np.stack([side[:-1], side[1:]], axis=1) for side in (left, right)]
    caps = np.array([[left[0], right[0]], [left[-1], right[-1]]])
    return np.concatenate([*sides, caps])
