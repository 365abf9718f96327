"""One way to build what decides from a profile: the models and their preprocessing, the decision
step (preprocess -> model -> filter -> command) and the control loop around it.

`navrun`, `check`, `bench`, `replay` and the training rollouts in export/ all build theirs here,
so each decides the way the robot does.
"""

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from firmware_bridge.controller_link import ControllerLink
from firmware_bridge.ratekeeper import Ratekeeper
from profiles import Profile
from runtime.actuate import Actuator
from runtime.capture.camera import Camera, FrameSpec
from runtime.decider import Decider, Runner
from runtime.errors import ContractError
from runtime.filters import filter_for
from runtime.goal import set_goal_from_profile
from runtime.loop import ControlLoop, OperatorSwitch
from runtime.pipeline import Pipeline, load_pipeline
from runtime.preprocess import FramePreprocessor, preprocessor_for
from runtime.run_clock import RunClock
from runtime.supervisor import Supervisor

log = logging.getLogger("navrun")
SPIN_NS = 200_000  # busy-wait the last 0.2 ms before each release (see Ratekeeper)


@dataclass(frozen=True)
class Models:
    """The profile's models, each checked against its contract, and the first one's preprocessing
    of the profile's camera frames."""

    pipeline: Pipeline
    preprocess: FramePreprocessor

    @classmethod
    def of(cls, pipeline: Pipeline, profile: Profile) -> "Models":
        return cls(pipeline, preprocessor_for(pipeline.first.contract.preprocess, profile.camera.frame_format))


def load_models(profile: Profile, model: str | None = None) -> Models:
    """The profile's model or pipeline, or the model given instead of it."""
    return Models.of(load_pipeline(profile, model), profile)


def refuse_untrained(models: Models, profile: Profile, simulated: bool) -> None:
    """An untrained model drives a real robot only where the profile allows it; a simulated one it
    may, with a warning."""
    for _, runner in models.pipeline.models:
        if runner.contract.provenance.trained:
            continue
        if not simulated and not profile.model.allow_untrained:
            raise ContractError(
                f"{runner.path} is untrained (its contract says so); refusing to drive {profile.link.url}. "
                "Set model.allow_untrained=true to do it anyway"
            )
        log.warning("model %s is UNTRAINED (its contract says so): its steering means nothing", runner.path.name)


def aim(models: Models, profile: Profile, goal: Path | None = None) -> Path | None:
    """A model that steers towards a goal view gets it (goal, else the profile's); returns the file
    used, if a model took one."""
    return set_goal_from_profile(models.pipeline, profile, models.preprocess, goal)


def warm_up(models: Models, profile: Profile) -> None:
    """Every model runs its warm-up, on a frame of the camera's shape through the preprocessing."""
    spec = FrameSpec.of(profile.camera)
    models.pipeline.warm_up(models.preprocess(np.zeros(spec.shape, spec.dtype)).copy(), profile.model.warmup_runs)


def decider_for(profile: Profile, runner: Runner, preprocess: Callable[[np.ndarray], np.ndarray]) -> Decider:
    """The decision step: the profile's filter and actuator after the runner."""
    actuator = Actuator(profile.steering, profile.actuation, 1.0 / profile.rate_hz)
    return Decider(preprocess, runner, filter_for(profile.filter), actuator)


def control_loop(
    profile: Profile,
    camera: Camera,
    camera_phase_ns: int,
    clock: RunClock,
    link: ControllerLink,
    decider: Decider,
    operator: OperatorSwitch | None = None,
) -> ControlLoop:
    """The loop at the profile's rate, its releases on the camera's phase, on the run's clock;
    operator: the arm switch of a robot driven by hand."""
    return ControlLoop(
        camera=camera,
        decider=decider,
        link=link,
        supervisor=Supervisor(profile.deadline),
        budget=profile.budget,
        deadline=profile.deadline,
        frame_spec=FrameSpec.of(profile.camera),
        model_budget_ms={stage.name: stage.budget_ms for stage in profile.model.stages},
        ratekeeper=Ratekeeper(
            profile.period_ns,
            clock=clock.now_ns,
            sleep=clock.sleep,
            # In lockstep the world lives through the wait, so there is nothing to spin for.
            spin_ns=0 if clock.lockstep else SPIN_NS,
            phase_ns=camera_phase_ns,
        ),
        clock=clock.now_ns,
        tick_clock=clock.tick_clock,
        operator=operator,
    )
