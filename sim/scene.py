"""A profile's world for one seed and style: its course, its camera, and what the robot can hit."""

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from profiles import Profile
from sim.corridor import generate as generate_corridor
from sim.course import Referee, Track
from sim.depth_camera import DepthRenderer
from sim.event_camera import EventCamera, EventCameraModel
from sim.event_sensor import EventSensor
from sim.fisheye_camera import FisheyeModel, FisheyeRenderer
from sim.goal_referee import GoalReferee
from sim.maze import SIDE
from sim.maze import generate as generate_maze
from sim.maze_camera import MazeCameraModel, MazeRenderer, WallRenderer
from sim.rays import clearance
from sim.room import generate as generate_room
from sim.room import pattern_bank
from sim.style import Style
from sim.trail import generate as generate_trail

START_M = 1.0  # the robot starts this far along the centreline, clear of the wall behind the start
# A repeat of a taught route starts within this of the taught start: across the corridor, and in heading
REPEAT_START_LATERAL_M = 0.2
REPEAT_START_YAW_DEG = 10.0
# A room's camera: 70 degrees across, half a metre up, in rooms 2.5 m high
ROOM_CAMERA = MazeCameraModel(hfov_deg=70.0, mount_height_m=0.5, wall_height_m=2.5, falloff_m=12.0)


@dataclass
class Scene:
    kind: str
    seed: int
    track: Track
    half_width_m: float
    start: tuple[float, float, float]  # x, y, yaw
    render: Callable[[float, float, float], np.ndarray]
    obstacles: np.ndarray  # trail: (k, 3) cylinders x, y, radius; corridor and maze: (m, 2, 2) wall segments
    outline: list[np.ndarray]  # polylines to draw on a map: the trail's edges or the walls
    event_sensor: EventSensor | None = None  # an event camera instead of a frame camera: its events are the frames
    # The depth, in metres along the optical axis, that the camera sees at a pose (the maze's only).
    render_depth: Callable[[float, float, float], np.ndarray] | None = None
    junctions_m: tuple[float, ...] = ()  # where along the track a side branch leaves it (the maze's)
    goal: tuple[float, float, float] | None = None  # a room's: the pose its target view was taken from

    def render_goal(self) -> np.ndarray:
        """The target view: what the camera sees from the goal pose."""
        assert self.goal is not None, "only a room has a goal"
        return self.render(*self.goal)

    def collides(self, x: float, y: float, radius_m: float) -> bool:
        if self.kind == "trail":
            gap = np.hypot(self.obstacles[:, 0] - x, self.obstacles[:, 1] - y) - self.obstacles[:, 2]
            return bool(len(gap)) and float(gap.min()) < radius_m
        return clearance(self.obstacles, x, y) < radius_m


def referee_for(profile: Profile, scene: Scene) -> Referee:
    """The profile's rules on this course: its grace off course, and its time limit, which is
    world.time_limit_factor times the course at actuation.speed_mps, plus 10 s."""
    w = profile.world
    at_speed_s = scene.track.length_m / profile.actuation.speed_mps
    if scene.goal is not None:
        return GoalReferee(scene.track, scene.goal, w.goal_distance_m, w.goal_angle_deg,
                           w.time_limit_factor * at_speed_s + 10.0)  # fmt: skip
    return Referee(scene.track, scene.half_width_m, w.off_course_grace_s, w.time_limit_factor * at_speed_s + 10.0,
                   scene.junctions_m)  # fmt: skip


def scene_for(profile: Profile, seed: int, style: Style, length_m: float | None = None) -> Scene:
    """The profile's world for one seed: its kind, its camera's size and format, and its taught site."""
    w = profile.world
    camera_px = (profile.camera.width, profile.camera.height)
    return build_scene(w.kind, seed, style, length_m, camera_px, profile.camera.frame_format.events, w.site)


def build_scene(
    kind: str,
    seed: int,
    style: Style,
    length_m: float | None = None,
    camera_px: tuple[int, int] = (FisheyeModel.size, FisheyeModel.size),
    events: bool = False,
    site: int | None = None,
) -> Scene:
    """kind is the profile's world kind: "trail" (spherical), "corridor" (scooter), "maze" or "room" (goal);
    camera_px is the profile's camera width and height, which the fisheye, depth and maze cameras take.
    events: the maze camera is an event camera (docs/events.md), its sensor seeded by the seed.
    site: a taught route (teach and repeat): the maze is always this seed's, and the seed draws
    one repeat of it, with its own look, sensor noise and a start pose off the taught one."""
    if events and kind != "maze":
        raise ValueError(f"an event camera rides only in the maze world, not in world.kind {kind!r}")
    if site is not None and kind != "maze":
        raise ValueError(f"a taught site is a maze's, not world.kind {kind!r}'s")
    if length_m is not None:
        check_length(kind, length_m)
    if kind == "trail":
        trail = generate_trail(seed, length_m or 80.0)
        look = style.fisheye_look(seed)
        renderer = FisheyeRenderer(trail, FisheyeModel(size=camera_px[0]), look=look, seed=seed)
        track = Track(trail.centreline)
        x, y = track.point_at(START_M)
        half = trail.width_m / 2
        edges = [track.points + half * _normals(track) * side for side in (1, -1)]
        return Scene(kind, seed, track, half, (x, y, trail.start_heading_rad), renderer.render,
                     trail.objects[:, :3], edges)  # fmt: skip
    if kind == "corridor":
        corridor = generate_corridor(seed, corners=6 if length_m is None else _corners_for(length_m))
        depth_camera = replace(style.depth_model(seed), width=camera_px[0], height=camera_px[1])
        renderer_d = DepthRenderer(corridor.walls, depth_camera, seed=seed)
        track = Track(corridor.centreline)
        x, y = track.point_at(START_M)
        return Scene(kind, seed, track, corridor.width_m / 2,
                     (x, y, corridor.start_heading_rad), renderer_d.render, corridor.walls,
                     list(corridor.walls))  # fmt: skip
    if kind == "maze":
        side = SIDE if length_m is None else _maze_side(length_m)
        maze = generate_maze(seed if site is None else site, side, side)
        camera = MazeCameraModel(width=camera_px[0], height=camera_px[1])
        renderer_m = MazeRenderer(maze, camera, style.maze_look(seed))
        track = Track(maze.centreline)
        start = (*track.point_at(0.0), maze.start_heading_rad)
        if site is not None:
            start = _repeat_start(start, seed)
        sensor = EventSensor(renderer_m.render, EventCamera(EventCameraModel(*camera_px), seed)) if events else None
        junctions_m = tuple(i * maze.cell_m for i in maze.junctions)  # the centreline steps a cell at a time
        return Scene(kind, seed, track, maze.cell_m / 2, start, renderer_m.render, maze.walls, list(maze.walls),
                     sensor, lambda x, y, yaw: renderer_m.render_with_depth(x, y, yaw)[1],
                     junctions_m)  # fmt: skip
    if kind == "room":
        room = generate_room(seed)
        look = style.maze_look(seed)
        camera = replace(ROOM_CAMERA, width=camera_px[0], height=camera_px[1])
        renderer_r = WallRenderer(room.walls, room.patterns, pattern_bank(look), camera, look)
        track = Track(np.array([room.start[:2], room.goal[:2]]))
        return Scene(kind, seed, track, math.inf, room.start, renderer_r.render, room.walls, list(room.walls),
                     goal=room.goal)  # fmt: skip
    raise ValueError(f"unknown world kind {kind!r}; the profile's world.kind is 'trail', 'corridor', 'maze' or 'room'")


def _repeat_start(taught: tuple[float, float, float], seed: int) -> tuple[float, float, float]:
    x, y, yaw = taught
    rng = np.random.default_rng(seed)
    lateral = rng.uniform(-REPEAT_START_LATERAL_M, REPEAT_START_LATERAL_M)
    yaw_off = math.radians(rng.uniform(-REPEAT_START_YAW_DEG, REPEAT_START_YAW_DEG))
    return x - lateral * math.sin(yaw), y + lateral * math.cos(yaw), yaw + yaw_off


# The longest course each world kind builds, in metres: a corridor has at most 6 corners, about
# 10.5 m apart, and a maze at most 12 cells a side. A length below a kind's smallest course gives
# that course (1 corner, 3 cells a side); the report's course_length_m says how long it is.
LONGEST_M = {"trail": 2000.0, "corridor": 84.0, "maze": 156.0}


def check_length(kind: str, length_m: float) -> None:
    """Raises ValueError in one line for a length this kind of world cannot build, rather than
    building a shorter course than the one asked for."""
    if kind not in LONGEST_M:
        raise ValueError(
            f"course length {length_m:g} m: a {kind} world's course has no length to set (its goal sets it)"
        )
    if length_m > LONGEST_M[kind]:
        raise ValueError(f"course length {length_m:g} m: a {kind} world builds courses of up to {LONGEST_M[kind]:g} m")


def _maze_side(length_m: float) -> int:
    """Cells a side for a route of about length_m: a route crosses about half a square maze's cells."""
    return max(3, min(12, round(math.sqrt(length_m))))


def _corners_for(length_m: float) -> int:
    """A shorter corridor has fewer corners: segments average 10.5 m."""
    return max(1, min(6, math.floor(length_m / 10.5) - 1))


def _normals(track: Track) -> np.ndarray:
    return np.stack([-np.sin(track.tangent), np.cos(track.tangent)], axis=1)
