"""Frame -> filtered class -> the command to ask for: the part of the tick that decides, with its state.

The control loop and `navrun replay` both decide through this one object, so a replay of a
recording makes its decisions the way the live loop made them: the same preprocessing, model,
filter, fed-back previous command and recurrent state, reset at the same supervisor actions.
"""

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from firmware_bridge.link import DriveCommand
from runtime.actuate import Actuator
from runtime.filters import ClassFilter
from runtime.infer import Decision, decode
from runtime.supervisor import Action


class Runner(Protocol):
    # A pipeline's models, each with its own latency and budget line infer.<name>; () for one model.
    stage_names: tuple[str, ...]

    def run(self, tensor: np.ndarray) -> np.ndarray: ...

    def stage_ns(self) -> list[int]: ...

    def reset_state(self) -> None: ...

    def feed_back(self, class_index: int) -> None: ...


@dataclass(frozen=True)
class Inference:
    logits: np.ndarray
    decision: Decision
    filtered: int | None  # None: the output was not finite, and the filter and state were reset
    preprocessed_ns: int  # the clock when preprocessing ended
    inferred_ns: int  # the clock when the model returned


class Decider:
    def __init__(
        self,
        preprocess: Callable[[np.ndarray], np.ndarray],
        runner: Runner,
        class_filter: ClassFilter,
        actuator: Actuator,
    ) -> None:
        self.preprocess = preprocess
        self.runner = runner
        self.class_filter = class_filter
        self.actuator = actuator
        self.filtered: int | None = None  # the class the next DRIVE steers by

    def infer(self, pixels: np.ndarray, now: Callable[[], int]) -> Inference:
        """A frame through the model and the filter; a non-finite output clears the class in hand,
        the filter and the recurrent state, so nothing from before it steers after it."""
        tensor = self.preprocess(pixels)
        preprocessed = now()
        logits = self.runner.run(tensor)
        inferred = now()
        decision = decode(logits)
        if decision.finite:
            self.filtered = self.class_filter.update(decision.class_index)
            self.runner.feed_back(self.filtered)
        else:
            self.filtered = None
            self.class_filter.reset()
            self.runner.reset_state()
        return Inference(logits, decision, self.filtered, preprocessed, inferred)

    def command_for(self, action: Action) -> DriveCommand | None:
        """What the supervisor's action asks the controller for: the filtered class's command, a
        hold, or None for a safe stop, which also clears everything the decisions carry. A re-arm
        starts from a clean recurrent state too."""
        if action is Action.DRIVE and self.filtered is not None:
            return self.actuator.command(self.filtered)
        if action is Action.SAFE_STOP:
            self.runner.reset_state()  # recurrent state from before a fault never steers after it
            self.class_filter.reset()
            self.filtered = None
            self.actuator.reset()  # the controller centres the steering itself on an ESTOP
            return None
        if action is Action.ARM:
            self.runner.reset_state()
        return self.actuator.hold()
