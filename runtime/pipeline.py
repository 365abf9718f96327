"""The profile's models in order: the first is fed the frame, each later one the output before it,
and the last gives the logits. One model is a pipeline of one, so the loop has one code path."""

import itertools
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from profiles.schema import Profile
from runtime.errors import ContractError, ModelError
from runtime.infer import ModelRunner, model_path


class Pipeline:
    def __init__(self, models: list[tuple[str, ModelRunner]], clock: Callable[[], int] = time.monotonic_ns) -> None:
        self.models = models
        self.clock = clock
        # A single model's time is the infer stage itself; only a pipeline has a line per model.
        self.stage_names = tuple(name for name, _ in models) if len(models) > 1 else ()
        self._ns = [0] * len(models)
        for (before_name, before), (name, after) in itertools.pairwise(models):
            gives, takes = before.output_shape[1:], tuple(after.contract.input.shape[1:])
            if gives != takes:
                raise ContractError(
                    f"pipeline: model {before_name!r} gives {list(gives)}, and {name!r} takes {list(takes)}"
                )

    @property
    def first(self) -> ModelRunner:
        return self.models[0][1]

    @property
    def last(self) -> ModelRunner:
        return self.models[-1][1]

    def run(self, tensor: np.ndarray) -> np.ndarray:
        """The logits of one preprocessed frame. A non-finite tensor between two models makes the
        logits NaN, whatever the next model would make of it: a safe stop, never a guess."""
        clock = self.clock
        for index, (_, runner) in enumerate(self.models):
            start = clock()
            tensor = runner.run(tensor)
            self._ns[index] = clock() - start
            if runner is not self.last and not np.isfinite(tensor).all():
                self._ns[index + 1 :] = [0] * (len(self.models) - index - 1)
                return np.full((1, self.last.contract.classes), np.nan, np.float32)
        return tensor

    def stage_ns(self) -> list[int]:
        """The last run's time in each model of stage_names (none for a single model)."""
        return self._ns if self.stage_names else []

    def reset_state(self) -> None:
        for _, runner in self.models:
            runner.reset_state()

    def feed_back(self, class_index: int) -> None:
        for _, runner in self.models:
            runner.feed_back(class_index)

    def warm_up(self, tensor: np.ndarray, runs: int) -> None:
        """Each model on the input it will really get, so that a failure names the model."""
        for _, runner in self.models:
            runner.warm_up(tensor, runs)
            if runner is not self.last:
                tensor = runner.run(tensor).copy()
                runner.reset_state()


def load_pipeline(profile: Profile, override: str | None = None) -> Pipeline:
    """The profile's model, or its model.stages, each checked against its contract and its place.
    override: the model instead of the profile's, or for a pipeline NAME=FILE, one stage's."""
    stages = profile.model.stages
    if not stages:
        path = model_path(profile) if override is None else existing_model(override)
        return Pipeline([("model", ModelRunner(path, profile))])
    return pipeline_of(with_stage_replaced(stage_files(profile), override), profile)


def existing_model(override: str) -> Path:
    """--model's file, for a single model; ModelError in one line if there is none."""
    if not Path(override).is_file():
        raise ModelError(f"--model {override}: no such file")
    return Path(override)


def stage_files(profile: Profile) -> list[tuple[str, Path]]:
    """Each model.stages entry's name and file, a relative path taken from the profile's folder."""
    base = Path(profile.source).parent
    return [(stage.name, Path(stage.path) if Path(stage.path).is_absolute() else base / stage.path)
            for stage in profile.model.stages]  # fmt: skip


def split_model_argument(argument: str) -> tuple[str | None, str]:
    """--model's stage name (None for a whole model) and its file: NAME=FILE, or FILE."""
    name, equals, file = argument.partition("=")
    return (name, file) if equals else (None, argument)


def with_stage_replaced(files: list[tuple[str, Path]], override: str | None) -> list[tuple[str, Path]]:
    """A pipeline's named files with --model NAME=FILE's stage replaced (none replaced without one)."""
    if override is None:
        return files
    names = [name for name, _ in files]
    name, file = split_model_argument(override)
    if name not in names:
        raise ModelError(f"--model {override}: this pipeline's models are {', '.join(names)}; replace one with "
                         f"--model NAME=FILE, such as --model {names[-1]}=new.onnx")  # fmt: skip
    if not Path(file).is_file():
        raise ModelError(f"--model {override}: no such file {file}")
    return [(stage, Path(file) if stage == name else path) for stage, path in files]


def pipeline_of(models: list[tuple[str, Path]], profile: Profile) -> Pipeline:
    """Named model files in order, each checked against its contract and its place in the profile."""
    last = len(models) - 1
    return Pipeline([(name, ModelRunner(path, profile, takes_frames=index == 0, gives_logits=index == last))
                     for index, (name, path) in enumerate(models)])  # fmt: skip
