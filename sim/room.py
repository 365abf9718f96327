"""Rooms for the goal profile ("Path Planning for Autonomous Mobile Robots"): an indoor scene the robot must find a
view in, and one episode of it, a goal pose whose view is the target and a start near it.

A room is a rectangle whose walls are cut into panels, each drawn with one pattern of a bank
(posters, doors, windows, shelves, stripes), with a few full-height cabinets and pillars standing
in it, so that a view shows where it was taken from: the patterns tell the walls apart, and the
cabinets move against the walls behind them as the robot moves, as they do not when it turns.
Coordinates are metres, x east, y north, headings counter-clockwise from +x (ROS REP 103).
"""

import itertools
import math
import random
from dataclasses import dataclass

import cv2
import numpy as np

from sim.course import wrap_rad
from sim.maze_camera import TEXTURE_PX, MazeLook
from sim.rays import clearance

PANEL_M = (0.8, 1.6)  # the length of a wall panel, drawn per panel
PATTERNS = 24
CLEARANCE_M = 0.6  # a goal or a start stands at least this far from any wall
# A start is this far from the goal, and turned this far from its heading, as the paper's
# evaluation starts a few moves away from the target view
START_DISTANCE_M = (0.5, 1.5)
START_TURN_DEG = 30.0
PATH_CLEARANCE_M = 0.35  # the straight way from start to goal passes no cabinet closer than this


@dataclass(frozen=True)
class Room:
    seed: int
    size_m: tuple[float, float]
    # (m, 2, 2) wall faces [[x0, y0], [x1, y1]], running left to right as seen from their front:
    # the room's inside faces and the cabinets' outside ones
    walls: np.ndarray
    patterns: np.ndarray  # (m,) index into the bank of each face
    goal: tuple[float, float, float]  # x, y, yaw: where the target view was taken
    start: tuple[float, float, float]


def generate(seed: int) -> Room:
    """The same seed always gives the same room, goal and start."""
    rng = random.Random(f"room:{seed}")
    width, depth = rng.uniform(5.0, 7.0), rng.uniform(4.0, 6.0)
    corners = [(0.0, 0.0), (width, 0.0), (width, depth), (0.0, depth)]
    faces: list[tuple[Point, Point]] = []
    # Walls seen from inside run clockwise; a cabinet seen from outside runs counter-clockwise.
    for a, b in zip(corners[::-1], corners[::-1][1:] + corners[::-1][:1], strict=True):
        faces += _panels(rng, a, b)
    cabinets = _cabinets(rng, width, depth)
    for x0, y0, x1, y1 in cabinets:
        box = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
        faces += [(p, q) for p, q in zip(box, box[1:] + box[:1], strict=True)]
    walls = np.array(faces, np.float64)
    patterns = np.array([rng.randrange(PATTERNS) for _ in faces], np.intp)
    goal = free_pose(rng, walls)
    start = _start_near(rng, walls, goal)
    return Room(seed, (width, depth), walls, patterns, goal, start)


Point = tuple[float, float]


def _panels(rng: random.Random, a: Point, b: Point) -> list[tuple[Point, Point]]:
    length = math.dist(a, b)
    cuts = [0.0]
    while length - cuts[-1] > PANEL_M[1]:
        cuts.append(cuts[-1] + rng.uniform(*PANEL_M))
    cuts.append(length)
    points = [(a[0] + (b[0] - a[0]) * c / length, a[1] + (b[1] - a[1]) * c / length) for c in cuts]
    return list(itertools.pairwise(points))


def _cabinets(rng: random.Random, width: float, depth: float) -> list[tuple[float, float, float, float]]:
    """Two to four boxes, against a wall or free-standing, apart from one another."""
    boxes: list[tuple[float, float, float, float]] = []
    for _ in range(200):
        if len(boxes) == rng.randint(2, 4):
            break
        w, d = rng.uniform(0.3, 0.9), rng.uniform(0.3, 0.9)
        x, y = rng.uniform(0.0, width - w), rng.uniform(0.0, depth - d)
        box = (x, y, x + w, y + d)
        if all(_apart(box, other, 1.2) for other in boxes):
            boxes.append(box)
    return boxes


def _apart(a: tuple[float, ...], b: tuple[float, ...], gap: float) -> bool:
    return a[2] + gap < b[0] or b[2] + gap < a[0] or a[3] + gap < b[1] or b[3] + gap < a[1]


def free_pose(rng: random.Random, walls: np.ndarray) -> tuple[float, float, float]:
    """A pose in the room, CLEARANCE_M from every wall, facing any way."""
    (x0, y0), (x1, y1) = walls.reshape(-1, 2).min(axis=0).tolist(), walls.reshape(-1, 2).max(axis=0).tolist()
    while True:
        x, y = rng.uniform(x0 + CLEARANCE_M, x1 - CLEARANCE_M), rng.uniform(y0 + CLEARANCE_M, y1 - CLEARANCE_M)
        if clearance(walls, x, y) >= CLEARANCE_M:
            return x, y, rng.uniform(-math.pi, math.pi)


def _start_near(rng: random.Random, walls: np.ndarray, goal: tuple[float, float, float]) -> tuple[float, float, float]:
    """A pose a short way from the goal, facing near its way, with a clear straight way there."""
    gx, gy, gyaw = goal
    while True:
        distance, bearing = rng.uniform(*START_DISTANCE_M), rng.uniform(-math.pi, math.pi)
        x, y = gx + distance * math.cos(bearing), gy + distance * math.sin(bearing)
        if clearance(walls, x, y) < CLEARANCE_M:
            continue
        way = np.linspace((x, y), (gx, gy), 16)
        if min(clearance(walls, *p) for p in way) < PATH_CLEARANCE_M:
            continue
        return x, y, wrap_rad(gyaw + math.radians(rng.uniform(-START_TURN_DEG, START_TURN_DEG)))


def pattern_bank(look: MazeLook) -> np.ndarray:
    """(PATTERNS, T, T, 3) BGR: the look's wall and joint colours in 24 patterns, each a mix of the
    two (light and dark) with its own grey level, so that they differ in grey too."""
    t = TEXTURE_PX
    rng = np.random.default_rng(4)  # the bank is the same in every room: rooms differ in its arrangement
    light, dark = np.asarray(look.wall, np.float64), np.asarray(look.joint, np.float64)
    ys, xs = np.mgrid[0:t, 0:t] / t
    bank = []
    for k in range(PATTERNS):
        kind = k % 6
        if kind == 0:  # stripes, vertical or horizontal, at several widths
            mask = (np.floor((xs if k % 12 == 0 else ys) * (3 + k // 6)) % 2).astype(float)
        elif kind == 1:  # a checkerboard
            n = 2 + k // 6
            mask = ((np.floor(xs * n) + np.floor(ys * n)) % 2).astype(float)
        elif kind == 2:  # a door: a dark leaf with a handle, on plain wall
            mask = np.ones((t, t))
            x0 = rng.uniform(0.15, 0.45)
            mask[int(t * 0.15) :, int(t * x0) : int(t * (x0 + 0.4))] = 0.0
            cv2.circle(mask, (int(t * (x0 + 0.33)), int(t * 0.55)), 2, 1.0, -1)
        elif kind == 3:  # a window: bright panes in a frame
            mask = np.zeros((t, t))
            x0, y0 = rng.uniform(0.1, 0.3), rng.uniform(0.05, 0.2)
            for i, j in itertools.product(range(2), range(2)):
                left, top = int(t * (x0 + 0.3 * i)), int(t * (y0 + 0.25 * j))
                cv2.rectangle(mask, (left, top), (left + int(t * 0.26), top + int(t * 0.21)), 1.0, -1)
        elif kind == 4:  # shelves: rows of books of random heights
            mask = np.ones((t, t))
            for row in range(3):
                base = int(t * (0.3 + 0.22 * row))
                x = 2
                while x < t - 2:
                    w, h = int(rng.integers(2, 6)), int(rng.integers(6, 12))
                    mask[base - h : base, x : x + w] = rng.uniform(0.0, 0.5)
                    x += w + 1
                mask[base : base + 2] = 0.0
        else:  # a poster: blobs of grey on plain wall
            mask = np.ones((t, t))
            for _ in range(3):
                centre = (int(rng.integers(8, t - 8)), int(rng.integers(8, t - 8)))
                cv2.circle(mask, centre, int(rng.integers(4, 14)), float(rng.uniform(0.0, 0.6)), -1)
        level = 0.55 + 0.45 * (k * 7 % PATTERNS) / PATTERNS  # each pattern's own brightness
        bank.append((dark + (light - dark) * mask[..., None]) * level)
    return np.array(bank).clip(0, 255).astype(np.uint8)


def pose_error(pose: tuple[float, float, float], goal: tuple[float, float, float]) -> tuple[float, float, float]:
    """The goal as seen from the pose: metres ahead, metres to the left, and the turn to its heading."""
    x, y, yaw = pose
    dx, dy = goal[0] - x, goal[1] - y
    ahead = dx * math.cos(yaw) + dy * math.sin(yaw)
    left = -dx * math.sin(yaw) + dy * math.cos(yaw)
    return ahead, left, wrap_rad(goal[2] - yaw)
