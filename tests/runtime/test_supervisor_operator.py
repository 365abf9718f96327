"""Driven by hand: the supervisor arms only when the operator asks, and the operator's stop is a safe
stop that the operator, and only the operator, lifts."""

from dataclasses import replace

from firmware_bridge.protocol import StopReason
from profiles.schema import Deadline
from runtime.supervisor import Action, State, Supervisor, TickStatus

READY = TickStatus(
    now_ns=0,
    link_healthy=True,
    controller_armed=False,
    controller_reason=StopReason.POWER_ON,
    needs_arm=True,
    frame_fresh=True,
    outputs_finite=True,
    misses=0,
)
ARMED = replace(READY, controller_armed=True, controller_reason=None, needs_arm=False)


def supervisor() -> Supervisor:
    return Supervisor(Deadline(max_frame_age_ms=50, recover_ticks=2))


def test_nothing_arms_until_the_operator_asks():
    s = supervisor()
    for _ in range(10):
        assert s.decide(replace(READY, operator_stop=True)) is Action.HOLD
    assert s.state is State.STARTING and s.safe_stops == 0
    assert s.decide(READY) is Action.ARM


def test_the_operators_stop_stops_an_armed_robot_for_good_until_the_operator_arms_it():
    s = supervisor()
    s.decide(READY)
    assert s.decide(ARMED) is Action.DRIVE
    assert s.decide(replace(ARMED, operator_stop=True)) is Action.SAFE_STOP
    assert s.state is State.STOPPED and s.stopped_by_operator and not s.finished
    assert s.stopped_because == "the operator stopped it"
    stopped = replace(READY, controller_reason=StopReason.ESTOP, operator_stop=True)
    for _ in range(5):  # healthy ticks do not re-arm it, as they would after a fault
        assert s.decide(stopped) is Action.HOLD
    assert s.decide(replace(stopped, operator_stop=False)) is Action.ARM
    assert s.state is State.STARTING and s.stopped_because == ""
    assert s.decide(ARMED) is Action.DRIVE


def test_a_stop_during_the_arming_handshake_stops_the_controller_once_it_arms():
    s = supervisor()
    assert s.decide(READY) is Action.ARM
    handshaking = replace(READY, needs_arm=False, operator_stop=True)
    assert s.decide(handshaking) is Action.HOLD
    assert s.decide(replace(ARMED, operator_stop=True)) is Action.SAFE_STOP
    assert s.state is State.STOPPED


def test_after_a_fault_the_operators_stop_holds_off_the_re_arm():
    s = supervisor()
    s.decide(READY)
    s.decide(ARMED)
    assert s.decide(replace(ARMED, outputs_finite=False)) is Action.SAFE_STOP
    failsafe = replace(READY, controller_reason=StopReason.ESTOP)
    for _ in range(5):
        assert s.decide(replace(failsafe, operator_stop=True)) is Action.HOLD
    assert s.state is State.FAILSAFE
    s.decide(failsafe)
    assert s.decide(failsafe) is Action.ARM


def test_a_stop_that_is_not_the_operators_is_not_lifted_by_the_operator():
    s = supervisor()
    s.decide(READY)
    s.decide(ARMED)
    s.decide(replace(ARMED, stop_requested=True))
    assert s.state is State.STOPPED and s.finished
    assert s.decide(READY) is Action.HOLD
    other = supervisor()
    other.decide(READY)
    other.decide(ARMED)
    foreign = replace(READY, controller_reason=StopReason.DISARM)
    assert other.decide(foreign) is Action.SAFE_STOP  # somebody disarmed it: for good
    assert other.state is State.STOPPED and not other.stopped_by_operator
    assert other.decide(foreign) is Action.HOLD


def test_without_an_operator_nothing_changes():
    s = supervisor()
    assert s.decide(READY) is Action.ARM
    assert s.decide(ARMED) is Action.DRIVE
