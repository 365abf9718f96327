"""The decision step driven by hand: the model still sees every frame (its scores go to the page and
the recording), but a DRIVE carries the operator's steering and speed, and only while the dead man's
switch is held; otherwise it is a hold. Everything else, the supervisor's actions and the resets
that come with them, is the network's Decider's, so the hand never drives around them."""

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from firmware_bridge.link import DriveCommand
from runtime.decider import Decider, Inference
from runtime.infer import Decision
from runtime.supervisor import Action
from runtime.teleop.operator import OperatorPanel

NO_CLASS = -1  # driven by hand with no model: a frame is in hand, and no class comes of it
NO_LOGITS = np.zeros((1, 0), np.float32)


class NoModel:
    """No model yet: a new robot's profile, driven by hand to collect the data its first model is
    trained on. Nothing infers; the loop, the supervisor and the link are the same."""

    stage_names: tuple[str, ...] = ()

    def run(self, tensor: np.ndarray) -> np.ndarray:
        raise AssertionError("nothing infers without a model")

    def stage_ns(self) -> list[int]:
        return []

    def reset_state(self) -> None:
        pass

    def feed_back(self, class_index: int) -> None:
        pass


def unprocessed(pixels: np.ndarray) -> np.ndarray:
    """The preprocessing of a run without a model: none."""
    return pixels


@dataclass(frozen=True, slots=True)
class LetGo:
    """A drive by hand that ended: the input's last word (its let-go, or the last before it fell
    silent) and the tick that asked for the stop, on the run's clock."""

    word_ns: int
    stop_ns: int
    silent: bool  # the input said nothing more, rather than letting go


class OperatorDecider(Decider):
    def __init__(
        self, decider: Decider, panel: OperatorPanel, clock: Callable[[], int], strafes: bool, in_classes: bool = False
    ) -> None:
        """strafes: the plant moves sideways (a holonomic one); otherwise the operator's strafe is 0.
        in_classes: the hand drives the class nearest its steering (teleop.steer_in_classes)."""
        super().__init__(decider.preprocess, decider.runner, decider.class_filter, decider.actuator)
        self.panel = panel
        self._clock = clock
        self._strafes = strafes
        self._in_classes = in_classes
        self.held = False  # this tick's command was the operator's
        self._holding = False  # the switch was held at the last tick
        self._let_gos: list[LetGo] = []  # since the last take_let_gos()

    def infer(self, pixels: np.ndarray, now: Callable[[], int]) -> Inference:
        if not isinstance(self.runner, NoModel):
            return super().infer(pixels, now)
        self.filtered = NO_CLASS
        taken = now()
        return Inference(NO_LOGITS, Decision(NO_CLASS, 0.0, True), NO_CLASS, taken, taken)

    def command_for(self, action: Action) -> DriveCommand | None:
        now = self._clock()
        intent = self.panel.driving(now)
        self._note_let_go(intent is not None, now)
        if action is Action.DRIVE and self.filtered is not None and intent is not None:
            self.held = True
            strafe = intent.strafe if self._strafes else 0.0
            return self.actuator.by_hand(intent.steer, intent.throttle, strafe, self._in_classes)
        self.held = False
        if action is Action.DRIVE:
            return self.actuator.hold()  # let go, or no fresh frame: never the model's command
        return super().command_for(action)  # the supervisor's hold, arming or safe stop, with its resets

    def _note_let_go(self, holding: bool, now_ns: int) -> None:
        """The operator's hand, seen at every tick whatever the supervisor does: a let-go is the
        tick the switch is first seen let go, or its input silent."""
        was_holding, self._holding = self._holding, holding
        hand = self.panel.hand
        if was_holding and not holding and hand is not None:
            self._let_gos.append(LetGo(hand.at_ns, now_ns, silent=hand.intent.held))

    def take_let_gos(self) -> list[LetGo]:
        """The let-goes acted on since the last call (on the control thread, as the ticks are)."""
        taken, self._let_gos = self._let_gos, []
        return taken
