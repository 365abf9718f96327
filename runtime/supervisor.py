"""The host's safety state machine. Each tick it picks the network's command or the safe one.

STARTING  link up, arming the controller; holds (speed 0) until the controller reports ARMED
ARMED     drives from fresh frames; holds for a single stale frame
DEGRADED  a fault was seen and a safe stop (ESTOP) was commanded this tick
FAILSAFE  holds; after recover_ticks healthy ticks in a row it re-arms (back to STARTING)
STOPPED   holds for good: a shutdown was requested, the camera source ended, or re-arming is not
          navrun's to do (the re-arm cap was reached, or the controller was stopped by an ESTOP or
          DISARM that navrun did not send); or, driven by hand, the operator stopped it, until the
          operator arms it again

Driven by hand (navrun teleop), nothing arms until the operator asks: while the operator's stop
stands, the supervisor holds instead of arming, and stops an armed controller for good.

Faults: a non-finite model output (at once), miss_limit deadline misses in a row (a release that
was skipped because a tick overran is a miss too, so one long hang is enough), miss_limit ticks
without a fresh frame, the link going unhealthy, or the controller leaving ARMED by itself.
"""

from collections import deque
from dataclasses import dataclass
from enum import Enum

from firmware_bridge.protocol import StopReason
from profiles.schema import Deadline

# Stops that someone asked the controller for: its own e-stop input, an operator's DISARM, an
# ESTOP from another host, or an autopilot switched out of navrun's mode. navrun never re-arms those
# by itself.
_REQUESTED_STOPS = (StopReason.ESTOP, StopReason.DISARM, StopReason.OVERRIDDEN)


class State(Enum):
    STARTING = "STARTING"
    ARMED = "ARMED"
    DEGRADED = "DEGRADED"
    FAILSAFE = "FAILSAFE"
    STOPPED = "STOPPED"


class Action(Enum):
    DRIVE = "DRIVE"  # send the network's filtered command
    HOLD = "HOLD"  # speed 0, steering ramped to centre: keeps the controller's stream valid
    SAFE_STOP = "SAFE_STOP"  # ESTOP: the controller zeroes its outputs at once and latches FAILSAFE
    ARM = "ARM"  # start the arm handshake, and hold


@dataclass(frozen=True)
class TickStatus:
    now_ns: int
    link_healthy: bool
    controller_armed: bool
    controller_reason: StopReason | None  # why the controller is not driving, from its telemetry
    needs_arm: bool  # healthy, controller DISARMED/FAILSAFE, no handshake running
    frame_fresh: bool  # this tick has a frame no older than max_frame_age
    outputs_finite: bool
    misses: int  # deadline misses since the last tick: the previous tick's, plus releases skipped
    stop_requested: bool = False
    source_ended: str = ""  # why the camera has no more frames (a file's end, a course over); empty while it has
    operator_stop: bool = False  # teleop: the operator has not armed the robot, or has stopped it


class Supervisor:
    def __init__(self, policy: Deadline) -> None:
        self.miss_limit = policy.miss_limit
        self.recover_ticks = policy.recover_ticks
        self.max_rearms = policy.max_rearms
        self.rearm_window_ns = round(policy.rearm_window_s * 1e9)
        self.state = State.STARTING
        self.safe_stops = 0
        self.last_fault = ""
        self.stopped_because = ""  # why STOPPED, once it is
        self.finished = False  # STOPPED because the run is over (shutdown or end of the source)
        self.stopped_by_operator = False  # STOPPED by the operator's stop, which the operator may lift
        self.transitions: deque[tuple[State, str]] = deque(maxlen=200)  # (state, reason)
        self.transition_count = 0  # all of them, while the deque keeps the last 200
        self._misses = 0
        self._stale = 0
        self._healthy = 0
        self._rearms: deque[int] = deque()
        self._own_estop = False  # the controller's ESTOP, if it reports one, is the one navrun sent

    def decide(self, s: TickStatus) -> Action:
        self._misses = self._misses + s.misses if s.misses else 0
        self._stale = 0 if s.frame_fresh else self._stale + 1
        if s.stop_requested or s.source_ended:
            already_stopped = self.state is State.STOPPED
            self.finished = True
            if already_stopped:
                return Action.HOLD
            return self._stop_for_good("shutdown requested" if s.stop_requested else s.source_ended)
        if self.state is State.STOPPED:
            if not self.stopped_by_operator or s.operator_stop:
                return Action.HOLD
            self.stopped_by_operator = False
            self.stopped_because = ""
            self._enter(State.STARTING, "the operator armed it")
        if s.operator_stop and (self.state is State.ARMED or s.controller_armed):
            self.stopped_by_operator = True
            return self._stop_for_good("the operator stopped it")
        fault = self._fault(s)
        if self.state is State.ARMED:
            requested = self._requested_stop(s) if fault else ""
            if requested:
                return self._stop_for_good(requested)
            if fault:
                return self._safe_stop(State.DEGRADED, fault)
            return Action.DRIVE if s.frame_fresh else Action.HOLD
        if self.state is State.STARTING:
            if not s.outputs_finite:
                return self._safe_stop(State.DEGRADED, fault)
            if s.controller_armed and s.link_healthy:
                self._own_estop = False
                self._enter(State.ARMED, "controller armed")
                return Action.DRIVE if s.frame_fresh else Action.HOLD
            return Action.ARM if s.needs_arm and not s.operator_stop else Action.HOLD
        if self.state is State.DEGRADED:
            self._enter(State.FAILSAFE, self.last_fault)
        # FAILSAFE: hold, and re-arm only after a healthy run, if the policy allows.
        healthy = not fault and s.link_healthy and s.frame_fresh
        self._healthy = self._healthy + 1 if healthy else 0
        if self._healthy >= self.recover_ticks and s.needs_arm and not s.operator_stop:
            return self._rearm(s)
        return Action.HOLD

    def _rearm(self, s: TickStatus) -> Action:
        self._healthy = 0
        requested = self._requested_stop(s)
        if requested:
            return self._stop_for_good(requested)
        while self._rearms and s.now_ns - self._rearms[0] >= self.rearm_window_ns:
            self._rearms.popleft()
        if len(self._rearms) >= self.max_rearms:
            window_s = self.rearm_window_ns / 1e9
            return self._stop_for_good(
                f"{self.max_rearms} re-arms within {window_s:g} s and it failed again ({self.last_fault}): "
                "staying stopped; restart navrun once the cause is fixed"
            )
        self._rearms.append(s.now_ns)
        self._enter(State.STARTING, f"{self.recover_ticks} healthy ticks")
        return Action.ARM

    def _requested_stop(self, s: TickStatus) -> str:
        """Why navrun must not re-arm: the controller reports a stop navrun did not send; or ''."""
        reason = s.controller_reason
        if reason not in _REQUESTED_STOPS or s.controller_armed or (reason is StopReason.ESTOP and self._own_estop):
            return ""
        assert reason is not None
        return f"the controller reports {reason.name}, which navrun did not send: it re-arms only when restarted"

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
        self._own_estop = True
        self._enter(state, reason)
        return Action.SAFE_STOP

    def _stop_for_good(self, reason: str) -> Action:
        self.stopped_because = reason
        return self._safe_stop(State.STOPPED, reason)

    def _enter(self, state: State, reason: str) -> None:
        self.state = state
        self.transitions.append((state, reason))
        self.transition_count += 1
