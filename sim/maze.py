"""Mazes for the maze profile ("Navigation in Simulation"): corridors one cell wide carved by the
growing-tree algorithm, a route from a start cell to the goal cell furthest from it, and an arrow
on the wall ahead at each of the route's turns, pointing the way.

A maze is a perfect one (one path between any two cells), so the route is unique and every side
branch off it is a dead end. At a turn cell the way straight on is walled off, so that each turn
has a wall ahead to carry its arrow. Coordinates are metres, x east, y north, headings
counter-clockwise from +x (ROS REP 103); cell (i, j) spans x in [i, i+1) and y in [j, j+1) cells.
"""

import random
from dataclasses import dataclass

import numpy as np

CELL_M = 2.0
SIDE = 6  # cells a side: routes of about 20 cells, 40 m, with a turn every two or three
NEWEST_SHARE = 0.75  # growing tree: carve from the newest cell this often, else from a random one
STEPS = ((1, 0), (0, 1), (-1, 0), (0, -1))  # east, north, west, south: heading index k is k * 90 degrees


@dataclass(frozen=True)
class Maze:
    seed: int
    cell_m: float
    route_cells: list[tuple[int, int]]  # start first, goal last
    # (m, 2, 2) wall faces [[x0, y0], [x1, y1]], one per closed side of each cell, running left to
    # right as seen from inside that cell: the camera sees a face only from its front
    walls: np.ndarray
    arrows: np.ndarray  # (m,) per face: 0 none, +1 an arrow pointing left, -1 pointing right
    # Indices into route_cells of the cells where a side branch leaves the route: the places a
    # driver must choose the route's way out among two or three
    junctions: tuple[int, ...]

    @property
    def centreline(self) -> np.ndarray:
        """Through the route's cell centres; it ends at the goal cell's centre."""
        return (np.array(self.route_cells, np.float64) + 0.5) * self.cell_m

    @property
    def start_heading_rad(self) -> float:
        (x0, y0), (x1, y1) = self.route_cells[:2]
        return float(np.arctan2(y1 - y0, x1 - x0))


def generate(seed: int, columns: int = SIDE, rows: int = SIDE, cell_m: float = CELL_M) -> Maze:
    """The same seed always gives the same maze."""
    rng = random.Random(seed)
    open_sides = _carve(rng, columns, rows)
    start = (0, 0)
    route = _path(open_sides, start, _furthest(open_sides, start))
    for before, turn, after in zip(route, route[1:], route[2:], strict=False):
        heading_in = _heading(before, turn)
        if heading_in != _heading(turn, after):
            open_sides[turn].discard(heading_in)  # wall off the way straight on: the arrow's wall
            ahead = (turn[0] + STEPS[heading_in][0], turn[1] + STEPS[heading_in][1])
            open_sides.get(ahead, set()).discard((heading_in + 2) % 4)
    walls, arrows = _walls(open_sides, route, cell_m)
    junctions = tuple(i for i, cell in enumerate(route[1:-1], start=1) if len(open_sides[cell]) > 2)
    return Maze(seed, cell_m, route, walls, arrows, junctions)


def _carve(rng: random.Random, columns: int, rows: int) -> dict[tuple[int, int], set[int]]:
    """Growing tree: from an active cell carve into an unvisited neighbour; a cell with none left
    is retired. Mostly the newest cell (long corridors), sometimes a random one (more branches)."""
    open_sides: dict[tuple[int, int], set[int]] = {(i, j): set() for i in range(columns) for j in range(rows)}
    first = (rng.randrange(columns), rng.randrange(rows))
    active, visited = [first], {first}
    while active:
        index = len(active) - 1 if rng.random() < NEWEST_SHARE else rng.randrange(len(active))
        cell = active[index]
        choices = [
            k
            for k, (dx, dy) in enumerate(STEPS)
            if (cell[0] + dx, cell[1] + dy) in open_sides and (cell[0] + dx, cell[1] + dy) not in visited
        ]
        if not choices:
            active.pop(index)
            continue
        k = rng.choice(choices)
        neighbour = (cell[0] + STEPS[k][0], cell[1] + STEPS[k][1])
        open_sides[cell].add(k)
        open_sides[neighbour].add((k + 2) % 4)
        visited.add(neighbour)
        active.append(neighbour)
    return open_sides


def _neighbours(open_sides: dict[tuple[int, int], set[int]], cell: tuple[int, int]) -> list[tuple[int, int]]:
    return [(cell[0] + STEPS[k][0], cell[1] + STEPS[k][1]) for k in sorted(open_sides[cell])]


def _distances(open_sides: dict[tuple[int, int], set[int]], start: tuple[int, int]) -> dict[tuple[int, int], int]:
    distance, frontier = {start: 0}, [start]
    while frontier:
        following = []
        for cell in frontier:
            for neighbour in _neighbours(open_sides, cell):
                if neighbour not in distance:
                    distance[neighbour] = distance[cell] + 1
                    following.append(neighbour)
        frontier = following
    return distance


def _furthest(open_sides: dict[tuple[int, int], set[int]], start: tuple[int, int]) -> tuple[int, int]:
    distance = _distances(open_sides, start)
    return max(distance, key=lambda cell: (distance[cell], cell))


def _path(
    open_sides: dict[tuple[int, int], set[int]], start: tuple[int, int], goal: tuple[int, int]
) -> list[tuple[int, int]]:
    distance = _distances(open_sides, start)
    path = [goal]
    while path[-1] != start:
        path.append(min(_neighbours(open_sides, path[-1]), key=lambda cell: distance.get(cell, 1 << 30)))
    return path[::-1]


def _heading(a: tuple[int, int], b: tuple[int, int]) -> int:
    return STEPS.index((b[0] - a[0], b[1] - a[1]))


def _walls(
    open_sides: dict[tuple[int, int], set[int]], route: list[tuple[int, int]], cell_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """One segment per face of a wall: a side between two cells has a face on each, seen from that
    cell, so that each turn's arrow is its own and reads right from where it is seen. Faces on the
    outside of the maze are never seen and not made."""
    arrow_at: dict[tuple[tuple[int, int], int], int] = {}
    for before, turn, after in zip(route, route[1:], route[2:], strict=False):
        heading_in, heading_out = _heading(before, turn), _heading(turn, after)
        if heading_in != heading_out:
            arrow_at[(turn, heading_in)] = 1 if heading_out == (heading_in + 1) % 4 else -1
    # Each side's corners, in the order that puts the first on the left of a viewer in the cell facing it.
    ends = {0: ((1, 1), (1, 0)), 1: ((0, 1), (1, 1)), 2: ((0, 0), (0, 1)), 3: ((1, 0), (0, 0))}
    segments, arrows = [], []
    for (i, j), open_here in sorted(open_sides.items()):
        for k in sorted(set(range(4)) - open_here):
            (a, b), (c, d) = ends[k]
            segments.append([[(i + a) * cell_m, (j + b) * cell_m], [(i + c) * cell_m, (j + d) * cell_m]])
            arrows.append(arrow_at.get(((i, j), k), 0))
    return np.array(segments, np.float64), np.array(arrows, np.int8)
