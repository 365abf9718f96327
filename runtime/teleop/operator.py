"""The operator's hand on the robot: what each input asks for, and the dead man's switch.

Inputs (a gamepad's reader thread, the web page's server thread) write to one OperatorPanel; the
control thread reads it. The operator's steering and throttle drive only while the dead man's
switch is held and the input that holds it has spoken within the timeout: let go, lose the page,
unplug the pad or fall silent, and the next tick asks for a stop. One input drives at a time.
"""

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

from profiles import Profile


@dataclass(frozen=True, slots=True)
class Intent:
    """What the operator asks for, each in the range given: steering -1 (right) to 1 (left) of the
    profile's hardest turn (REP 103), throttle 0 to 1 of its speed, strafe -1 (right) to 1 (left)."""

    steer: float = 0.0
    throttle: float = 0.0
    strafe: float = 0.0
    held: bool = False  # the dead man's switch

    def bounded(self) -> "Intent":
        """Clipped to its ranges; a value that is not finite lets go of the switch."""
        values = (self.steer, self.throttle, self.strafe)
        if not all(math.isfinite(v) for v in values):
            return Intent()
        return Intent(_clip(self.steer, -1, 1), _clip(self.throttle, 0, 1), _clip(self.strafe, -1, 1), self.held)


def _clip(value: float, low: float, high: float) -> float:
    return min(high, max(low, value))


def input_timeout_ns(profile: Profile) -> int:
    """teleop.input_timeout_ms, or the TTL less one period: a stop is asked for before the last
    command the operator's input drove would expire at the controller."""
    timeout_ms = profile.teleop.input_timeout_ms or profile.actuation.ttl_ms - 1000 / profile.rate_hz
    return round(timeout_ms * 1e6)


@dataclass(frozen=True, slots=True)
class Hand:
    """The intent in force, from which input, and when that input last spoke (its clock)."""

    intent: Intent
    source: str
    at_ns: int


class OperatorPanel:
    """Thread-safe; every input writes here and the control thread reads."""

    def __init__(self, clock: Callable[[], int], timeout_ns: int) -> None:
        self._clock = clock
        self.timeout_ns = timeout_ns
        self._lock = threading.Lock()
        self._hand: Hand | None = None
        self._armed_wanted = False
        self.refused_updates = 0  # from an input while another one drove

    def update(self, intent: Intent, source: str) -> bool:
        """The input's latest; False if another input holds the switch now, which it keeps."""
        now = self._clock()
        intent = intent.bounded()
        with self._lock:
            hand = self._hand
            if hand is not None and hand.source != source and self._holding(hand, now):
                self.refused_updates += intent.held  # an input at rest asks for nothing
                return False
            self._hand = Hand(intent, source, now)
            return True

    def release(self, source: str) -> None:
        """The input is gone (a page closed, a pad unplugged): its switch is let go at once."""
        with self._lock:
            if self._hand is not None and self._hand.source == source:
                self._hand = Hand(Intent(), source, self._clock())

    def request_arm(self) -> None:
        self._armed_wanted = True

    def request_stop(self) -> None:
        self._armed_wanted = False

    @property
    def armed_wanted(self) -> bool:
        """Whether the operator has armed the robot and not stopped it since."""
        return self._armed_wanted

    @property
    def hand(self) -> Hand | None:
        """The latest word from the input that drives, if any has spoken."""
        with self._lock:
            return self._hand

    def driving(self, now_ns: int) -> Intent | None:
        """The intent to drive by now, or None: the switch let go, or its input silent too long."""
        hand = self.hand
        return hand.intent if hand is not None and self._holding(hand, now_ns) else None

    def holder(self, now_ns: int) -> str:
        """The input holding the switch now, or ''."""
        hand = self.hand
        return hand.source if hand is not None and self._holding(hand, now_ns) else ""

    def _holding(self, hand: Hand, now_ns: int) -> bool:
        return hand.intent.held and now_ns - hand.at_ns <= self.timeout_ns
