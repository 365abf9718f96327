"""The target view of a model that steers towards one: read at start, preprocessed as a frame is."""

from collections.abc import Callable
from pathlib import Path

import numpy as np

from profiles.schema import Profile
from runtime.capture.folder import read_image
from runtime.errors import CameraError, ModelError
from runtime.pipeline import Pipeline


def goal_path(profile: Profile) -> Path:
    path = Path(profile.model.goal_image)
    return path if path.is_absolute() else Path(profile.source).parent / path


def recorded_goal(profile: Profile, given: Path | None) -> Path | None:
    """The goal view a drive with no model steers by hand towards, for its recording: the world's
    (given), else the profile's model.goal_image if it has one."""
    if given is not None:
        return given
    if profile.model.goal_image and goal_path(profile).is_file():
        return goal_path(profile)
    return None


def set_goal_from_profile(
    pipeline: Pipeline,
    profile: Profile,
    preprocess: Callable[[np.ndarray], np.ndarray],
    given: Path | None = None,
) -> Path | None:
    """Give each model that takes a goal view the profile's, or the one `given` (the simulated
    world's); returns the file used, if any was."""
    runners = [runner for _, runner in pipeline.models if runner.needs_goal]
    if not runners:
        return None
    if given is None and not profile.model.goal_image:
        raise ModelError(f"{runners[0].path} steers towards a goal image: set model.goal_image in the profile")
    path = given or goal_path(profile)
    if not path.is_file():
        raise ModelError(f"model.goal_image {path} does not exist")
    try:
        # The preprocessing buffer is reused on the next frame, so the goal keeps its own copy.
        goal = preprocess(read_image(path, profile.camera.frame_format)).copy()
        for runner in runners:
            runner.set_goal(goal)
    except (CameraError, ValueError) as exc:
        raise ModelError(f"model.goal_image {path}: {exc}") from exc
    return path
