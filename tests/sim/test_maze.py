"""Mazes: a perfect maze from a seed, its route, and an arrow on the wall ahead at every turn that
points the way; and the first-person camera that shows them."""

import itertools
import math

import numpy as np
import pytest

from sim.maze import STEPS, Maze, generate
from sim.maze_camera import MazeCameraModel, MazeLook, MazeRenderer
from sim.scene import build_scene
from sim.style import load_style


def _heading(a, b) -> int:
    return STEPS.index((b[0] - a[0], b[1] - a[1]))


def _wall_between(maze: Maze, a, b) -> int | None:
    """Index of the wall face that cell a sees on its side towards b (b may be outside), or None."""
    k = _heading(a, b)
    centre = (np.array(a) + 0.5) * maze.cell_m
    mid = centre + 0.5 * np.array(STEPS[k]) * maze.cell_m
    for index, (p, q) in enumerate(maze.walls):
        left_first = STEPS[k][0] * (p[1] - centre[1]) - STEPS[k][1] * (p[0] - centre[0]) > 0
        if np.allclose((p + q) / 2, mid) and left_first:
            return index
    return None


def test_the_same_seed_gives_the_same_maze_and_another_seed_another():
    a, b, c = generate(3), generate(3), generate(4)
    assert a.route_cells == b.route_cells and np.array_equal(a.walls, b.walls)
    assert a.route_cells != c.route_cells


@pytest.mark.parametrize("seed", range(10))
def test_the_route_is_open_from_start_to_goal_and_walled_around(seed):
    maze = generate(seed)
    route = maze.route_cells
    assert route[0] == (0, 0) and len(set(route)) == len(route)
    for a, b in itertools.pairwise(route):
        assert abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1
        assert _wall_between(maze, a, b) is None and _wall_between(maze, b, a) is None  # nothing across the route
    # Each face is made once; a side between two cells has two, running opposite ways.
    faces = {tuple(map(tuple, np.round(w, 6))) for w in maze.walls}
    assert len(faces) == len(maze.walls)


@pytest.mark.parametrize("seed", range(10))
def test_every_turn_has_a_wall_ahead_with_an_arrow_the_way_it_turns(seed):
    maze = generate(seed)
    route = maze.route_cells
    turns = 0
    for before, turn, after in zip(route, route[1:], route[2:], strict=False):
        heading_in, heading_out = _heading(before, turn), _heading(turn, after)
        ahead = (turn[0] + STEPS[heading_in][0], turn[1] + STEPS[heading_in][1])
        wall = _wall_between(maze, turn, ahead)
        if heading_in == heading_out:
            assert wall is None or maze.arrows[wall] == 0  # straight on: no arrow
            continue
        turns += 1
        left = heading_out == (heading_in + 1) % 4
        assert wall is not None and maze.arrows[wall] == (1 if left else -1)
    assert turns == int(np.count_nonzero(maze.arrows)) > 3


def _arrow_head_side(seed: int) -> tuple[str, str]:
    """The first turn of the route, and which side the arrow's head is on in a view of its wall."""
    maze = generate(seed)
    route = maze.route_cells
    index = next(
        i for i in range(1, len(route) - 1) if _heading(route[i - 1], route[i]) != _heading(route[i], route[i + 1])
    )
    turn = (
        "left"
        if _heading(route[index], route[index + 1]) == (_heading(route[index - 1], route[index]) + 1) % 4
        else "right"
    )
    look = MazeLook()
    renderer = MazeRenderer(maze, MazeCameraModel(), look)
    heading = _heading(route[index - 1], route[index])
    x, y = (np.array(route[index - 1]) + 0.5) * maze.cell_m  # a cell before the turn, facing its wall
    image = renderer.render(x, y, heading * math.pi / 2).astype(int)
    arrow = np.abs(image - (np.array(look.arrow) * renderer._illumination)).sum(axis=2) < 120
    columns = np.flatnonzero(arrow.any(axis=0))
    assert columns.size > 5, "the arrow is in view"
    height = arrow.sum(axis=0)
    # The head is the arrow's tallest part.
    head = int(np.argmax(height))
    return turn, "left" if head < columns.mean() else "right"


@pytest.mark.parametrize("seed", range(6))
def test_a_left_arrow_is_seen_pointing_left_and_a_right_one_right(seed):
    turn, head = _arrow_head_side(seed)
    assert head == turn


def test_the_camera_sees_walls_near_and_floor_and_ceiling_beyond():
    maze = generate(0)
    renderer = MazeRenderer(maze)
    x, y = (np.array(maze.route_cells[0]) + 0.5) * maze.cell_m
    distance, _, along = renderer.wall_hits(x, y, maze.start_heading_rad)
    assert np.isfinite(distance).all() and (distance > 0).all()  # a closed maze: every ray hits a wall
    assert ((along >= 0) & (along <= 1)).all()
    image = renderer.render(x, y, maze.start_heading_rad)
    assert image.shape == (96, 128, 3) and image.dtype == np.uint8
    # The middle row is wall; the top row ceiling and the bottom row floor, shaded by distance.
    assert not np.array_equal(image[0, 64], image[-1, 64])


def test_the_depth_is_the_wall_distance_along_the_axis_and_the_floor_plane_below():
    maze = generate(0)
    model = MazeCameraModel()
    renderer = MazeRenderer(maze, model)
    x, y = (np.array(maze.route_cells[0]) + 0.5) * maze.cell_m
    image, depth = renderer.render_with_depth(x, y, maze.start_heading_rad)
    assert np.array_equal(image, renderer.render(x, y, maze.start_heading_rad))
    assert depth.shape == (96, 128) and depth.dtype == np.float32 and (depth > 0).all()
    distance, _, _ = renderer.wall_hits(x, y, maze.start_heading_rad)
    centre = model.width // 2
    assert depth[model.height // 2, centre] == pytest.approx(distance[centre], rel=1e-3)  # the axis: z = range
    # The bottom row sees the floor 0.4 m below at h * f / (row - horizon).
    focal = (model.width / 2) / math.tan(math.radians(model.hfov_deg) / 2)
    floor_m = model.mount_height_m * focal / (model.height - 0.5 - model.height / 2)
    assert distance[centre] > floor_m  # so the wall ahead ends above the bottom row
    assert depth[-1, centre] == pytest.approx(floor_m, rel=1e-3)


def test_the_maze_scene_starts_on_its_route_and_collides_with_walls():
    scene = build_scene("maze", 5, load_style("default"), camera_px=(128, 96))
    x, y, yaw = scene.start
    assert not scene.collides(x, y, 0.25)
    assert scene.collides(x - 0.9, y, 0.25)  # the start cell's west wall is 1 m away
    assert scene.render(x, y, yaw).shape == (96, 128, 3)
    assert scene.track.length_m > 10


def test_the_alt_style_changes_the_walls_and_keeps_the_arrows():
    default, alt = load_style("default").maze_look(1), load_style("alt").maze_look(1)
    assert alt.pattern != default.pattern and alt.wall != default.wall
    assert alt.arrow != alt.wall


@pytest.mark.parametrize("seed", range(10))
def test_the_junctions_are_the_route_cells_a_side_branch_leaves(seed):
    maze = generate(seed)
    for index, cell in enumerate(maze.route_cells[1:-1], start=1):
        closed = sum(_wall_between(maze, cell, (cell[0] + dx, cell[1] + dy)) is not None for dx, dy in STEPS)
        # A route cell is open to the cells before and after it; a junction to a third as well.
        assert (index in maze.junctions) == (closed < 2), (index, cell, closed)


def test_a_taught_site_is_one_maze_whose_repeats_differ_in_start_and_look():
    style = load_style("default")
    a, b = (build_scene("maze", seed, style, camera_px=(128, 96), site=32) for seed in (0, 1))
    assert np.array_equal(a.obstacles, b.obstacles) and a.junctions_m == b.junctions_m
    assert np.array_equal(a.obstacles, generate(32).walls)
    assert a.start != b.start and not np.array_equal(a.render(*a.start), b.render(*a.start))
    taught = build_scene("maze", 32, style, camera_px=(128, 96))
    for repeat in (a, b):
        offset = np.hypot(repeat.start[0] - taught.start[0], repeat.start[1] - taught.start[1])
        assert offset <= 0.2 + 1e-9 and abs(repeat.start[2] - taught.start[2]) <= math.radians(10) + 1e-9
    assert a.junctions_m == tuple(i * 2.0 for i in generate(32).junctions) and len(a.junctions_m) == 7


def test_a_site_is_refused_outside_the_maze():
    with pytest.raises(ValueError, match="taught site"):
        build_scene("corridor", 3, load_style("default"), site=3)
