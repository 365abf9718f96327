"""The host's safety state machine. Each tick it picks the network's command or the safe one.

STARTING  link up, arming the controller; holds (speed 0) until the controller reports ARMED
ARMED     drives from fresh frames; holds for a single stale frame
DEGRADED  a fault was seen and a safe stop (ESTOP) was commanded this tick
FAILSAFE  holds; after recover_ticks healthy ticks in a row it re-arms (back to STARTING)
STOPPED   shutdown was requested; safe stop, nothing more

Faults: a non-finite model output (at once), miss_limit consecutive deadline misses or ticks without
a fresh frame, the link going unhealthy, or the controller leaving ARMED by itself.
"""

from collections import deque
from dataclasses import dataclass
from enum import Enum


class State(Enum):
    STARTING = "STARTING"
    ARMED = "ARMED"
    DEGRADED = "DEGRADED"
    FAILSAFE = "FAILSAFE"
    STOPPED = "STOPPED"


class Action(Enum):
    DRIVE = "DRIVE"  # send the network's filtered command
    HOLD = "HOLD"  # send speed 0, steering centred: keeps the controller's stream valid
    SAFE_STOP = "SAFE_STOP"  # ESTOP: the controller latches FAILSAFE
    ARM = "ARM"  # start the arm handshake, and hold


@dataclass(frozen=True)
class TickStatus:
    link_healthy: bool
    controller_armed: bool
    needs_arm: bool  # healthy, controller DISARMED/FAILSAFE, no handshake running
    frame_fresh: bool  # this tick has a frame no older than max_frame_age
    outputs_finite: bool
    deadline_missed: bool  # the previous tick ended past its deadline
    stop_requested: bool = False


class Supervisor:
    def __init__(self, miss_limit: int, recover_ticks: int) -> None:
        self.miss_limit = miss_limit
        self.recover_ticks = recover_ticks
        self.state = State.STARTING
        self.safe_stops = 0
        self.last_fault = ""
        self.transitions: deque[tuple[str, str]] = deque(maxlen=200)  # (state, reason), for the report
        self._misses = 0
        self._stale = 0
        self._healthy = 0

    def decide(self, s: TickStatus) -> Action:
        self._misses = self._misses + 1 if s.deadline_missed else 0
        self._stale = 0 if s.frame_fresh else self._stale + 1
        if s.stop_requested:
            if self.state is State.STOPPED:
                return Action.HOLD
            return self._safe_stop(State.STOPPED, "shutdown requested")
        fault = self._fault(s)
        if self.state is State.ARMED:
            if fault:
                return self._safe_stop(State.DEGRADED, fault)
            return Action.DRIVE if s.frame_fresh else Action.HOLD
        if self.state is State.STARTING:
            if not s.outputs_finite:
                return self._safe_stop(State.DEGRADED, fault)
            if s.controller_armed and s.link_healthy:
                self._enter(State.ARMED, "controller armed")
                return Action.DRIVE if s.frame_fresh else Action.HOLD
            return Action.ARM if s.needs_arm else Action.HOLD
        if self.state is State.DEGRADED:
            self._enter(State.FAILSAFE, self.last_fault)
        # FAILSAFE (and STOPPED, which never leaves): hold, and re-arm only after a healthy run.
        if self.state is State.FAILSAFE:
            healthy = not fault and s.link_healthy and s.frame_fresh
            self._healthy = self._healthy + 1 if healthy else 0
            if self._healthy >= self.recover_ticks and s.needs_arm:
                self._healthy = 0
                self._enter(State.STARTING, f"{self.recover_ticks} healthy ticks")
                return Action.ARM
        return Action.HOLD

    def _fault(self, s: TickStatus) -> str:
        if not s.outputs_finite:
            return "model output not finite"
        if self._misses >= self.miss_limit:
            return f"{self._misses} consecutive deadline misses"
        if self._stale >= self.miss_limit:
            return f"{self._stale} consecutive ticks without a fresh frame"
        if self.state is State.ARMED and not s.link_healthy:
            return "link unhealthy"
        if self.state is State.ARMED and not s.controller_armed:
            return "controller left ARMED"
        return ""

    def _safe_stop(self, state: State, reason: str) -> Action:
        self.safe_stops += 1
        self.last_fault = reason
        self._healthy = 0
        self._enter(state, reason)
        return Action.SAFE_STOP

    def _enter(self, state: State, reason: str) -> None:
        self.state = state
        self.transitions.append((state.value, reason))
