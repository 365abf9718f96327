"""Courses recorded in the simulated world, driven by the expert with perturbations or by a model.

"Navigation in Simulation" found that data from a driver who wanders off the ideal path and
recovers beats clean expert data: a network trained only on the ideal path has never seen the
views from which it must recover. So the recording driver follows the expert but now and then
drives a wrong class for a moment; every frame is labelled with what the expert would do there.
The driver runs as navrun does: one decision per period, through the median filter, into the
profile's plant. Perturbations end early when the robot nears the edge, so a course is not lost.

With a `Policy` (a trained model), the model drives instead and the expert only labels: the
frames then come from the states the model itself gets into, mistakes included (DAgger). Where
the model takes the robot near the edge, the expert takes over until it is back in the middle,
so one course yields many recoveries instead of ending at the first crash.

No torch here: a machine that only records courses (a Ray worker) needs none.
"""

import multiprocessing
import random
from collections import deque
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import cv2
import numpy as np

from export.data import Sample
from firmware_bridge.simulator.plants import plant_for
from profiles import Profile
from runtime.build import Models
from runtime.capture.event_format import write_event_file
from runtime.capture.voxel import grid_before
from runtime.infer import decode
from runtime.pipeline import pipeline_of
from sim.body import Body
from sim.course import Result
from sim.event_sensor import EventSensor
from sim.expert import Expert
from sim.scene import Scene, referee_for, scene_for
from sim.style import Style

SUBSTEPS = 10  # plant steps per decision period
DEPTH_SUFFIX = ".depth.png"
TAKEOVER_S = 1.0  # how long the expert drives after the model took the robot near the edge


class Policy:
    """A trained ONNX model, or a pipeline of them, run as navrun runs it: the runtime's
    preprocessing and inference."""

    def __init__(self, models: Sequence[Path], profile: Profile) -> None:
        """models: one model, or the profile's pipeline of them in the order of its model.stages."""
        names = [stage.name for stage in profile.model.stages] or ["model"]
        if len(names) != len(models):
            given, runs = len(models), " then ".join(names)
            raise ValueError(f"profile {profile.name} runs {runs}: it takes {len(names)} driver models, not {given}")
        self.models = tuple(models)
        loaded = Models.of(pipeline_of(list(zip(names, models, strict=True)), profile), profile)
        self.runner, self.preprocess = loaded.pipeline, loaded.preprocess
        self.name = " and ".join(model.name for model in models)
        self._camera = profile.camera

    def class_of(self, pixels: np.ndarray, t_ns: int) -> int | None:
        """A frame, or an event camera's events before t_ns, binned as capture bins them. None when
        the output is not finite, as the loop would refuse it."""
        if self._camera.frame_format.events:
            pixels = grid_before(pixels, self._camera, t_ns)
        decision = decode(self.runner.run(self.preprocess(pixels)))
        if not decision.finite:
            self.runner.reset_state()
        return decision.class_index if decision.finite else None

    def start_course(self) -> None:
        """No recurrent state and no previous command carried over from the course before."""
        self.runner.reset_state()

    def commanded(self, class_index: int) -> None:
        """The filtered class this tick commanded, which a previous_command input sees next."""
        self.runner.feed_back(class_index)


@dataclass(frozen=True)
class Wander:
    """How the recording driver strays: a perturbation starts on average every gap_s seconds and
    lasts duration_s; it commands the expert's class shifted by up to max_offset classes."""

    gap_s: float = 3.0
    duration_s: tuple[float, float] = (0.3, 1.2)
    max_offset: int = 2
    edge_fraction: float = 0.6  # a perturbation ends once the robot is this far out to the edge


class RenderedFrames:
    """A frame camera: the scene rendered at a tick's pose, written as PNG in the camera's units."""

    suffix = ".png"

    def __init__(self, scene: Scene) -> None:
        self._scene = scene

    def between(self, body: Body, t_ns: int) -> None:
        """The robot moved; a frame camera sees nothing until the next tick."""

    def frame(self, body: Body, t_ns: int) -> np.ndarray:
        return self._scene.render(body.x, body.y, body.yaw_rad)

    def save(self, path: Path, frame: np.ndarray, body: Body) -> None:
        cv2.imwrite(str(path), frame)


class RecordedEvents:
    """An event camera: sampled as the robot moves between ticks, so a tick's frame is the events
    of the window before it, written as an event file (docs/events.md). Beside each goes the depth
    the camera sees at that tick, as a 16-bit millimetre PNG (DEPTH_SUFFIX): a depth network's target."""

    suffix = ".npy"

    def __init__(self, scene: Scene, sensor: EventSensor, window_ms: float) -> None:
        self._scene = scene
        self._sensor = sensor
        self._window_ns = round(window_ms * 1e6)

    def between(self, body: Body, t_ns: int) -> None:
        due = self._sensor.next_sample_ns
        if due is None or t_ns >= due:
            self._sensor.sample(body.x, body.y, body.yaw_rad, t_ns)

    def frame(self, body: Body, t_ns: int) -> np.ndarray:
        """The events of [t - ΔT, t); any older ones, from ticks not recorded, are dropped."""
        self.between(body, t_ns)  # the frame time's own sample: its events wait for the next window
        events = self._sensor.take(before_ns=t_ns)
        return events[events["t"] >= t_ns - self._window_ns]

    def save(self, path: Path, frame: np.ndarray, body: Body) -> None:
        write_event_file(path, frame)
        depth_m = self._scene.render_depth(body.x, body.y, body.yaw_rad)
        cv2.imwrite(str(depth_path(path)), np.clip(depth_m * 1000, 0, 65535).astype(np.uint16))


def depth_path(frame: Path) -> Path:
    """The depth target recorded beside an event frame."""
    return frame.with_name(frame.stem + DEPTH_SUFFIX)


def tick_of(frame: Path) -> int:
    """The tick a recorded frame was taken at, from its name."""
    return int(frame.stem.rsplit("_", 1)[1])


def tick_time_ns(tick: int, rate_hz: float) -> int:
    """A recording's time at a tick: its frame's, and an event frame's window ends there."""
    return round(tick * (1.0 / rate_hz) * 1e9)


@dataclass(frozen=True)
class CourseRecording:
    seed: int
    samples: list[Sample]
    result: Result
    completion: float
    attempts: int = 1  # more than 1: a Ray worker died under it, and it was recorded again


def record_course(
    profile: Profile,
    style: Style,
    seed: int,
    out: Path,
    every: int,
    wander: Wander,
    rng: random.Random,
    length_m: float | None = None,
    policy: Policy | None = None,
) -> CourseRecording:
    """Drive one course, writing every `every`-th frame under out/frames: PNG in the camera's units,
    or an event camera's event file with its depth beside it. With a policy, it drives and the
    expert labels (no perturbations then)."""
    scene = scene_for(profile, seed, style, length_m)
    sensor = scene.event_sensor
    camera = RecordedEvents(scene, sensor, profile.camera.event_window_ms) if sensor else RenderedFrames(scene)
    body = Body(plant_for(profile.plant), *scene.start)
    expert = Expert(profile, scene)
    referee = referee_for(profile, scene)
    w = profile.world
    classes = len(profile.steering.classes_deg)
    period = 1.0 / profile.rate_hz
    recent: deque[int] = deque(maxlen=profile.filter.window)
    samples: list[Sample] = []
    sequence = f"{style.name}-{seed}"
    frames = out / "frames"
    frames.mkdir(parents=True, exist_ok=True)
    perturb_until, offset = -1.0, 0
    tick = 0
    previous = -1  # the filtered class commanded on the tick before
    while referee.result is Result.RUNNING:
        t = tick * period
        t_ns = tick_time_ns(tick, profile.rate_hz)
        label = expert.class_at(body.x, body.y, body.yaw_rad)
        pixels = None
        if tick % every == 0 or policy is not None:
            pixels = camera.frame(body, t_ns)
        if tick % every == 0:
            path = frames / f"{sequence}_{tick:06d}{camera.suffix}"  # tick_of() reads it back
            camera.save(path, pixels, body)
            samples.append(Sample(path, label, sequence, previous))
        place = scene.track.locate(body.x, body.y)
        near_edge = abs(place.lateral_m) > wander.edge_fraction * scene.half_width_m
        if policy is not None:
            if near_edge:
                perturb_until = t + TAKEOVER_S  # here: the expert's takeover
            chosen = policy.class_of(pixels, t_ns) if t >= perturb_until else label
            executed = label if chosen is None else chosen
        else:
            if t >= perturb_until and not near_edge and rng.random() < period / wander.gap_s:
                perturb_until = t + rng.uniform(*wander.duration_s)
                offset = rng.choice([o for o in range(-wander.max_offset, wander.max_offset + 1) if o])
            if near_edge:
                perturb_until = -1.0
            executed = label if t >= perturb_until else min(classes - 1, max(0, label + offset))
        recent.append(executed)
        previous = int(np.median(recent))
        if policy is not None:
            policy.commanded(previous)
        command = profile.steering.classes_deg[previous]
        for step in range(1, SUBSTEPS + 1):
            body.step(command, profile.actuation.speed_mps, period / SUBSTEPS)
            camera.between(body, t_ns + round(step * period / SUBSTEPS * 1e9))
        tick += 1
        collided = scene.collides(body.x, body.y, w.robot_radius_m)
        referee.observe(round(tick * period * 1e9), body.x, body.y, body.yaw_rad, collided)
    return CourseRecording(seed, samples, referee.result, referee.completion)


def record_courses(
    profile: Profile,
    style: Style,
    seeds: list[int],
    out: Path,
    every: int,
    wander: Wander,
    seed: int,
    length_m: float | None = None,
    policy: Policy | None = None,
    jobs: int = 1,
    ray_address: str | None = None,
) -> Iterator[CourseRecording]:
    """The courses in the order of seeds, `jobs` at a time, or as tasks on a Ray cluster. Each draws
    its perturbations from its own generator, seeded by `seed` and the course's seed, and a driver
    model starts afresh on each, so a course records the same frames whatever is recorded with it,
    however many at once, and wherever."""
    plan = CoursePlan(profile, style, out, every, wander, seed, length_m)
    if ray_address is not None:
        from export.ray_recording import record_on_ray  # which imports this module

        yield from record_on_ray(plan, seeds, policy, ray_address)
        return
    if jobs == 1:
        yield from (plan.record(course_seed, policy) for course_seed in seeds)
        return
    # spawn: a forked worker would inherit the parent's threads (onnxruntime's, tqdm's) mid-state.
    with ProcessPoolExecutor(
        jobs,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_load_worker_policy,
        initargs=(policy.models if policy else (), profile),
    ) as pool:
        yield from pool.map(partial(_record_in_worker, plan), seeds)


@dataclass(frozen=True)
class CoursePlan:
    """What each course of one dataset is recorded with."""

    profile: Profile
    style: Style
    out: Path
    every: int
    wander: Wander
    seed: int
    length_m: float | None

    def record(self, course_seed: int, policy: Policy | None) -> CourseRecording:
        if policy is not None:
            policy.start_course()
        rng = random.Random(f"{self.seed}/{course_seed}")
        return record_course(
            self.profile, self.style, course_seed, self.out, self.every, self.wander, rng, self.length_m, policy
        )


_worker_policy: Policy | None = None  # a worker process's own driver, loaded once for all its courses


def _load_worker_policy(models: tuple[Path, ...], profile: Profile) -> None:
    global _worker_policy
    _worker_policy = Policy(models, profile) if models else None


def _record_in_worker(plan: CoursePlan, course_seed: int) -> CourseRecording:
    return plan.record(course_seed, _worker_policy)
