"""What driving by hand adds to a run: the operator's panel and inputs, the decision step that takes
the operator's command, and the report of each let-go of the dead man's switch."""

import contextlib
import logging
from dataclasses import dataclass
from typing import Any

from profiles import Profile
from profiles.schema import HolonomicPlant
from runtime.decider import Decider
from runtime.infer import model_path
from runtime.loop import ControlLoop
from runtime.run_clock import REAL_TIME, RunClock
from runtime.teleop.decider import LetGo, OperatorDecider
from runtime.teleop.gamepad import Gamepad, layout_for, open_pad
from runtime.teleop.operator import OperatorPanel, input_timeout_ns

log = logging.getLogger("navrun")
MS = 1_000_000
AT_REST_MM_S = 20  # the controller's measured speed below which the robot is at rest


@dataclass(frozen=True)
class HandOptions:
    gamepad: str | None = None  # --gamepad: a device, auto, or replay:FILE
    scripted_operator: bool = False  # --sim-operator: the simulated world's expert drives, through the page


@dataclass(frozen=True, slots=True)
class Stop:
    """One let-go and what followed: the stop asked for, and the robot at rest, as its controller said."""

    let_go: LetGo
    at_rest_ns: int | None


class HandControl:
    """Built before anything starts, so that an input that cannot work is refused first; started,
    and closed, with the run's other resources. A person drives in real time: on REAL_TIME."""

    def __init__(self, options: HandOptions, profile: Profile) -> None:
        self.profile = profile
        self._clock = REAL_TIME
        self.panel = OperatorPanel(self._clock.now_ns, input_timeout_ns(profile))
        self._gamepad: Gamepad | None = None
        if options.gamepad is not None:
            self._gamepad = Gamepad(open_pad(options.gamepad), layout_for(profile.teleop), self.panel)
        self.decider: OperatorDecider | None = None
        self._waiting: list[LetGo] = []  # let-goes whose robot is not yet at rest
        self.stops: list[Stop] = []

    def without_model(self, override: str | None) -> bool:
        """A profile whose model does not exist yet drives by hand with none (runtime/teleop/decider.py:
        NoModel), to collect the data for its first."""
        if override is not None or self.profile.model.stages:
            return False
        path = model_path(self.profile)
        if path.exists():
            return False
        log.info("no model at %s yet: driving by hand with none; the page shows no scores", path)
        return True

    def start(self, stack: contextlib.ExitStack, clock: RunClock) -> None:
        if clock.lockstep:
            raise ValueError("a person drives in real time: a lockstep world cannot be driven by hand")
        if self._gamepad is not None:
            self._gamepad.start()
            stack.callback(self._gamepad.close)

    def decider_for(self, decider: Decider) -> OperatorDecider:
        strafes = isinstance(self.profile.plant, HolonomicPlant)
        in_classes = self.profile.teleop.steer_in_classes
        self.decider = OperatorDecider(decider, self.panel, self._clock.now_ns, strafes, in_classes)
        return self.decider

    # -- a TickObserver: each let-go, until the controller reports the robot at rest -----------------
    def after_tick(self, loop: ControlLoop) -> None:
        assert self.decider is not None
        self._waiting += self.decider.take_let_gos()
        telemetry = loop.link.telemetry
        if not self._waiting or telemetry is None:
            return
        if abs(telemetry.speed_mm_s) <= AT_REST_MM_S and abs(telemetry.lateral_mm_s) <= AT_REST_MM_S:
            now = self._clock.now_ns()
            self.stops += [Stop(let_go, now) for let_go in self._waiting]
            self._waiting = []
        elif self.decider.held:  # driving again before it came to rest
            self.stops += [Stop(let_go, None) for let_go in self._waiting]
            self._waiting = []

    def report(self, loop: ControlLoop) -> dict[str, Any]:
        ttl_ms = self.profile.actuation.ttl_ms
        asked = [(s.let_go.stop_ns - s.let_go.word_ns) / MS for s in self.stops]
        rest = [(s.at_rest_ns - s.let_go.word_ns) / MS for s in self.stops if s.at_rest_ns is not None]
        section: dict[str, Any] = {
            "input_timeout_ms": self.panel.timeout_ns / MS,
            "let_gos": len(self.stops),
            "silent_inputs": sum(s.let_go.silent for s in self.stops),
            "stop_asked_ms": _spread(asked),
            "stop_asked_within_ttl": sum(ms <= ttl_ms for ms in asked),
            "at_rest": len(rest),  # let-goes after which the controller reported the robot at rest
            "at_rest_ms": _spread(rest),
            "refused_updates": self.panel.refused_updates,
        }
        if self._gamepad is not None:
            section["gamepad"] = self._gamepad.report()
        return {"teleop": section}


def _spread(values: list[float]) -> dict[str, float] | None:
    if not values:
        return None
    ordered = sorted(values)
    return {"p50": round(ordered[len(ordered) // 2], 2), "max": round(ordered[-1], 2)}
