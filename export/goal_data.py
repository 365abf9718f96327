"""Training pairs for the goal profile: views near a goal pose, each with the goal's view and the
move the expert would make there (sim/expert.py's GoalExpert).

Two sources, as the other profiles' recipes have:
- sampled poses around goals drawn in the training rooms, spread wider than the evaluation's
  starts, so the network has seen the views on the way to the goal from any of them;
- rollouts (DAgger): a trained model drives from starts in new rooms, as navrun drives it, and
  the expert labels every view the model itself got to, mistakes included.
Every view goes through the runtime's own preprocessing (the profile's crop, if any, and grey), so training
and driving see the same pixels. Rooms are drawn by seed; evaluation seeds are never among them.
"""

import math
import random
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from export.data import DatasetError, Sample, load_image
from firmware_bridge.simulator.plants import plant_for
from profiles import Profile
from profiles.schema import ImagePreprocess
from runtime.build import Models, decider_for
from runtime.pipeline import pipeline_of
from runtime.preprocess import ImagePreprocessor
from runtime.supervisor import Action
from sim.body import Body
from sim.course import Result, wrap_rad
from sim.expert import GoalExpert, view_centre
from sim.rays import clearance
from sim.room import free_pose
from sim.scene import Scene, referee_for, scene_for
from sim.style import Style

SUBSTEPS = 10  # plant steps per decision period
# Sampled poses: up to this far from the goal, and turned up to this far from facing the point its
# view is centred on (sim/expert.py's view_centre), wider than the starts
# (0.5..1.5 m; that point is up to 60 degrees off in 95 of 100 starts) so that a start's
# neighbourhood is all inside. Most are turned only a little: that is where every move but
# turning is made, and where the expert stops turning (GoalExpert.TURN_DEG, 10 degrees). The
# distance is uniform, not the area: as many views within half a metre of the goal as between 1.5
# and 2 m, for the last half metre is where the moves differ least in what the camera sees.
SAMPLE_DISTANCE_M = 2.0
SAMPLE_TURN_DEG = 60.0
SAMPLE_ALIGNED_DEG = 12.0
ALIGNED_SHARE = 0.6
SAMPLE_CLEARANCE_M = 0.3


@dataclass
class Pairs:
    """Views (N, H, W) uint8 grey, the goal views they pair with (G, H, W), and labels."""

    views: np.ndarray
    goals: np.ndarray
    goal_of: np.ndarray  # (N,) index into goals
    labels: np.ndarray  # (N,) the expert's move

    @staticmethod
    def join(parts: Iterable["Pairs"]) -> "Pairs":
        parts = list(parts)
        offsets = np.cumsum([0] + [len(p.goals) for p in parts[:-1]])
        return Pairs(
            np.concatenate([p.views for p in parts]),
            np.concatenate([p.goals for p in parts]),
            np.concatenate([p.goal_of + o for p, o in zip(parts, offsets, strict=True)]),
            np.concatenate([p.labels for p in parts]),
        )

    def save(self, folder: Path) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        np.savez(folder / "pairs.npz", views=self.views, goals=self.goals, goal_of=self.goal_of, labels=self.labels)

    @staticmethod
    def load(folder: Path) -> "Pairs":
        with np.load(folder / "pairs.npz") as data:
            return Pairs(data["views"], data["goals"], data["goal_of"], data["labels"])


def require_goals(samples: Sequence[Sample], folder_goals: dict[str, Path]) -> None:
    missing = sorted({sample.sequence for sample in samples} - set(folder_goals))
    if missing:
        raise DatasetError(f"no goal view for the frames of {', '.join(missing)}: were they driven towards one?")


def pairs_from_dataset(samples: Sequence[Sample], folder_goals: dict[str, Path], profile: Profile) -> Pairs:
    """A dataset folder's frames (`navrun dataset from-recording` of a goal profile's drives), each
    paired with its recording's goal view, through the runtime's preprocessing."""
    require_goals(samples, folder_goals)
    grey = GreyViews(profile)
    order = sorted(folder_goals)
    progress = tqdm(samples, desc="views", unit="frame", file=sys.stderr, disable=None)
    views = [grey(load_image(sample.frame)) for sample in progress]
    return Pairs(
        np.array(views),
        np.array([grey(load_image(folder_goals[name])) for name in order]),
        np.array([order.index(s.sequence) for s in samples]),
        np.array([s.label for s in samples]),
    )


class GreyViews:
    """The runtime's preprocessing with no normalisation: the profile's grey view as uint8."""

    def __init__(self, profile: Profile) -> None:
        spec = profile.preprocess
        if not isinstance(spec, ImagePreprocess) or spec.color != "gray":
            raise ValueError(f"profile {profile.name} does not preprocess to grey images")
        self._preprocess = ImagePreprocessor(replace(spec, mean=(0.0,), std=(1.0,)))

    def __call__(self, pixels: np.ndarray) -> np.ndarray:
        return np.rint(self._preprocess(pixels)[0, 0] * 255).astype(np.uint8)


def sample_pairs(profile: Profile, style: Style, rooms: list[int], goals_per_room: int, per_goal: int,
                 seed: int) -> Pairs:  # fmt: skip
    """Around goals_per_room goal poses of each room, per_goal labelled views."""
    expert, grey = GoalExpert(profile), GreyViews(profile)
    rng = random.Random(seed)
    views, goals, goal_of, labels = [], [], [], []
    for room_seed in tqdm(rooms, desc="rooms", unit="room", file=sys.stderr, disable=None):
        scene = scene_for(profile, room_seed, style)
        for _ in range(goals_per_room):
            goal = free_pose(rng, scene.obstacles)
            goals.append(grey(scene.render(*goal)))
            for _ in range(per_goal):
                pose = _pose_near(rng, scene, goal)
                views.append(grey(scene.render(*pose)))
                goal_of.append(len(goals) - 1)
                labels.append(expert.class_at(pose, goal, scene.obstacles))
    return Pairs(np.array(views), np.array(goals), np.array(goal_of), np.array(labels))


def _pose_near(rng: random.Random, scene: Scene, goal: tuple[float, float, float]) -> tuple[float, float, float]:
    while True:
        distance, bearing = SAMPLE_DISTANCE_M * rng.random(), rng.uniform(-math.pi, math.pi)
        x, y = goal[0] + distance * math.cos(bearing), goal[1] + distance * math.sin(bearing)
        if clearance(scene.obstacles, x, y) >= SAMPLE_CLEARANCE_M:
            turn = SAMPLE_ALIGNED_DEG if rng.random() < ALIGNED_SHARE else SAMPLE_TURN_DEG
            aim_x, aim_y = view_centre(goal, scene.obstacles)
            return x, y, wrap_rad(math.atan2(aim_y - y, aim_x - x) + math.radians(rng.uniform(-turn, turn)))


@dataclass(frozen=True)
class Rollouts:
    pairs: Pairs
    results: list[str]  # each room's result: finished, collision or timeout


def _untimed() -> int:
    """A rollout times nothing."""
    return 0


def roll_out(profile: Profile, style: Style, rooms: list[int], model: Path, every: int) -> Rollouts:
    """The model drives from each room's start to its goal, as navrun does: one decision per
    period through the loop's decision step (runtime/build.py) into the plant; every `every`th
    view is kept, labelled by the expert."""
    expert, grey = GoalExpert(profile), GreyViews(profile)
    models = Models.of(pipeline_of([("model", model)], profile), profile)
    runner, preprocess = models.pipeline, models.preprocess
    period = 1.0 / profile.rate_hz
    parts, results = [], []
    for room_seed in tqdm(rooms, desc="rollouts", unit="room", file=sys.stderr, disable=None):
        scene = scene_for(profile, room_seed, style)
        assert scene.goal is not None
        goal_frame = scene.render_goal()
        runner.first.set_goal(preprocess(goal_frame).copy())
        body = Body(plant_for(profile.plant), *scene.start)
        referee = referee_for(profile, scene)
        runner.reset_state()
        decider = decider_for(profile, runner, preprocess)  # a filter and an actuator of its own per room
        views, labels = [], []
        tick = 0
        while referee.result is Result.RUNNING:
            pose = (body.x, body.y, body.yaw_rad)
            frame = scene.render(*pose)
            if tick % every == 0:
                views.append(grey(frame))
                labels.append(expert.class_at(pose, scene.goal, scene.obstacles))
            # A non-finite output clears the filter and the state, and the tick holds, as in the loop.
            decider.infer(frame, _untimed)
            command = decider.command_for(Action.DRIVE)
            assert command is not None  # only a safe stop has none
            for _ in range(SUBSTEPS):
                body.step(command.steer_deg, command.speed_mps, period / SUBSTEPS, command.lateral_mps)
            tick += 1
            collided = scene.collides(body.x, body.y, profile.world.robot_radius_m)
            referee.observe(round(tick * period * 1e9), body.x, body.y, body.yaw_rad, collided)
        results.append(referee.result.value)
        if views:
            parts.append(Pairs(np.array(views), grey(goal_frame)[None], np.zeros(len(views), np.int64),
                               np.array(labels)))  # fmt: skip
    return Rollouts(Pairs.join(parts), results)
