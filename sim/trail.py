"""Open-field trails for the spherical profile ("Uncalibrated Spherical Images"): a trail with bends
through grass, with trees and poles beside it and buildings further off.

The centreline is sampled every SAMPLE_M metres: straights and arcs of random length, with turn
radii no tighter than MIN_RADIUS_M. The trail runs on straight for RUN_OUT_M past the course's
end, so the finish line is drawn on a trail, not at a dead end in the grass. Objects stand on the
ground as vertical cylinders, which is what a 360-degree camera 1.9 m up sees of them: a
silhouette at an azimuth and up to an elevation.
Coordinates are metres, x east, y north, headings counter-clockwise from +x (ROS REP 103).
"""

from dataclasses import dataclass

import numpy as np

SAMPLE_M = 0.25
PIECE_M = (5.0, 15.0)  # length of each straight or arc
MIN_RADIUS_M = 8.0
# The camera sees the ground out to the horizon, so a dead end just past the finish line shows from
# metres before it, in frames no expert label is right for: models turned off the trail in its last
# 2 m (profiles/spherical.md). From the finish line the end of a 20 m run-out is about 2 px below
# the horizon at 101x101.
RUN_OUT_M = 20.0
EDGE_GAP_M = 0.3  # the least gap between an object and the trail's edge
# Cylinder kinds: (name, radius range m, height range m, gap to the trail's edge m, count per 100 m)
KINDS = (
    ("pole", (0.06, 0.1), (3.0, 6.0), (0.5, 1.5), 6),
    ("tree", (0.8, 2.0), (4.0, 9.0), (2.0, 12.0), 30),
    ("building", (4.0, 7.0), (6.0, 14.0), (15.0, 35.0), 4),
)


@dataclass(frozen=True)
class Trail:
    seed: int
    width_m: float
    paved: bool
    centreline: np.ndarray  # (n, 2), every SAMPLE_M from the start to the course's end
    objects: np.ndarray  # (k, 5): x, y, radius, height, kind index into KINDS

    @property
    def length_m(self) -> float:
        return SAMPLE_M * (len(self.centreline) - 1)

    @property
    def start_heading_rad(self) -> float:
        dx, dy = self.centreline[1] - self.centreline[0]
        return float(np.arctan2(dy, dx))

    @property
    def drawn(self) -> np.ndarray:
        """The whole trail on the ground: the centreline and the run-out past the course's end."""
        return _with_run_out(self.centreline)


def generate(seed: int, length_m: float = 80.0) -> Trail:
    """The same seed always gives the same trail."""
    rng = np.random.default_rng(seed)
    curvatures = []
    while len(curvatures) * SAMPLE_M < length_m:
        steps = int(rng.uniform(*PIECE_M) / SAMPLE_M)
        curvature = 0.0 if rng.random() < 0.4 else rng.choice((-1, 1)) * rng.uniform(0.25, 1.0) / MIN_RADIUS_M
        curvatures += [curvature] * steps
    curvatures = np.array(curvatures[: int(length_m / SAMPLE_M)])
    headings = np.concatenate([[0.0], np.cumsum(curvatures * SAMPLE_M)])
    steps = SAMPLE_M * np.stack([np.cos(headings[:-1]), np.sin(headings[:-1])], axis=1)
    centreline = np.concatenate([np.zeros((1, 2)), np.cumsum(steps, axis=0)])
    paved = bool(rng.random() < 0.5)
    width = 2.5 if paved else 1.5
    return Trail(seed, width, paved, centreline, _objects(rng, centreline, _with_run_out(centreline), width))


def _with_run_out(centreline: np.ndarray) -> np.ndarray:
    end, before = centreline[-1], centreline[-2]
    heading = (end - before) / np.linalg.norm(end - before)
    ahead = SAMPLE_M * np.arange(1, round(RUN_OUT_M / SAMPLE_M) + 1)
    return np.concatenate([centreline, end + ahead[:, None] * heading])


def distance_to(centreline: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Distance from each point to the nearest centreline sample (the samples are SAMPLE_M apart)."""
    d2 = ((points[:, None, :] - centreline[None, :, :]) ** 2).sum(axis=2)
    return np.sqrt(d2.min(axis=1))


def _objects(rng: np.random.Generator, centreline: np.ndarray, drawn: np.ndarray, width: float) -> np.ndarray:
    """Objects along the course, none on the drawn trail."""
    length = SAMPLE_M * (len(centreline) - 1)
    rows = []
    for kind, (_, radius, height, offset, per_100m) in enumerate(KINDS):
        count = round(per_100m * length / 100)
        placed = 0
        for _ in range(50 * count):
            if placed == count:
                break
            anchor = centreline[rng.integers(len(centreline))]
            r = rng.uniform(*radius)
            angle = rng.uniform(0, 2 * np.pi)
            spot = anchor + (width / 2 + r + rng.uniform(*offset)) * np.array([np.cos(angle), np.sin(angle)])
            # Nothing stands on the trail, where it bends back or runs on either: the cylinder stays off it.
            if distance_to(drawn, spot[None])[0] - r < width / 2 + EDGE_GAP_M:
                continue
            rows.append((*spot, r, rng.uniform(*height), kind))
            placed += 1
    return np.array(rows, np.float64).reshape(-1, 5)
