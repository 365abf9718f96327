"""`navrun bench-render`: milliseconds per rendered frame, at the profile's camera size.

numpy's element-wise work runs on one thread, so this is the cost on one core.
"""

import argparse
import itertools
import time
from collections.abc import Callable

import numpy as np

from profiles import load_profile
from sim.corridor import generate as generate_corridor
from sim.depth_camera import DepthCameraModel, DepthRenderer
from sim.event_camera import EventCamera, EventCameraModel
from sim.event_sensor import EventSensor
from sim.fisheye_camera import FisheyeModel, FisheyeRenderer
from sim.maze import generate as generate_maze
from sim.maze_camera import MazeCameraModel, MazeRenderer
from sim.scene import scene_for
from sim.style import load_style
from sim.trail import generate as generate_trail

HELP = "time the simulated cameras' renderers (a benchmark: prints p50 and p99 per frame)"
BUDGET_MS = 5.0  # per frame on one core, so a world can render at the camera's rate beside navrun


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--frames", type=int, default=500, help="frames to render (default 500)")
    parser.add_argument("--seed", type=int, default=0, help="course seed of the worlds")


def run(args: argparse.Namespace) -> int:
    if args.frames < 1:
        raise ValueError(f"--frames must be at least 1, got {args.frames}")
    corridor = generate_corridor(args.seed)
    depth = DepthRenderer(corridor.walls, DepthCameraModel(), seed=args.seed)
    trail = generate_trail(args.seed)
    fisheye = FisheyeRenderer(trail, FisheyeModel(size=load_profile("spherical").camera.width), seed=args.seed)
    maze = generate_maze(args.seed)
    camera = load_profile("maze").camera
    first_person = MazeRenderer(maze, MazeCameraModel(width=camera.width, height=camera.height))
    events = load_profile("event").camera
    goal = load_profile("goal")
    room = scene_for(goal, args.seed, load_style("default"))
    sensor = EventSensor(first_person.render, EventCamera(EventCameraModel(events.width, events.height), args.seed))
    for name, render, (x, y), heading in (
        (f"depth {depth.model.width}x{depth.model.height}", depth.render, corridor.centreline[0],
         corridor.start_heading_rad),
        (f"fisheye {fisheye.model.size}x{fisheye.model.size}", fisheye.render, trail.centreline[0],
         trail.start_heading_rad),
        (f"maze {camera.width}x{camera.height}", first_person.render, maze.centreline[0], maze.start_heading_rad),
        (f"room {goal.camera.width}x{goal.camera.height}", room.render, room.start[:2], room.start[2]),
    ):  # fmt: skip
        ms = _time(render, np.array([x, y]), heading, args.frames)
        p50, p99 = np.percentile(ms, (50, 99))
        print(f"{name}: p50 {p50:.2f} ms, p99 {p99:.2f} ms per frame (budget {BUDGET_MS:g} ms)")
    ms = _time(_sampled(sensor), maze.centreline[0], maze.start_heading_rad, args.frames)
    p50, p99 = np.percentile(ms, (50, 99))
    print(f"event sensor {events.width}x{events.height}: p50 {p50:.2f} ms, p99 {p99:.2f} ms per sample, "
          f"a render and its events every {sensor.sample_period_ns / 1e6:g} ms")  # fmt: skip
    return 0


def _sampled(sensor: EventSensor) -> Callable[[float, float, float], None]:
    """One sample of the sensor per call, a sample period after the one before, as the world takes them."""
    times = itertools.count(0, sensor.sample_period_ns)

    def sample(x: float, y: float, yaw: float) -> None:
        t_ns = next(times)
        sensor.sample(x, y, yaw, t_ns)
        sensor.take(before_ns=t_ns)  # so its pending events never pile up

    return sample


def _time(
    render: Callable[[float, float, float], object], start: np.ndarray, heading: float, frames: int
) -> np.ndarray:
    """Milliseconds per frame, walking 1 cm a frame from the start so each frame differs."""
    times = []
    for i in range(frames):
        along = 0.01 * i
        begin = time.perf_counter_ns()
        render(start[0] + along * np.cos(heading), start[1] + along * np.sin(heading), heading)
        times.append(time.perf_counter_ns() - begin)
    return np.array(times) / 1e6
