"""The dead man's switch, on an injected clock: the operator's command drives only while the switch
is held and its input has spoken within the timeout; a let-go is seen at the next tick, whatever
the supervisor does then."""

import math

import numpy as np

from profiles import load_profile
from runtime.actuate import Actuator
from runtime.decider import Decider
from runtime.filters import filter_for
from runtime.supervisor import Action
from runtime.teleop.decider import NoModel, OperatorDecider, unprocessed
from runtime.teleop.operator import Intent, OperatorPanel, input_timeout_ns

MS = 1_000_000
TIMEOUT = 100 * MS
HELD = Intent(steer=0.5, throttle=1.0, held=True)


class Clock:
    def __init__(self) -> None:
        self.ns = 0

    def __call__(self) -> int:
        return self.ns


def rig(name: str = "scooter") -> tuple[Clock, OperatorPanel, OperatorDecider]:
    profile = load_profile(name)
    clock = Clock()
    panel = OperatorPanel(clock, TIMEOUT)
    actuator = Actuator(profile.steering, profile.actuation, 1 / profile.rate_hz)
    base = Decider(unprocessed, NoModel(), filter_for(profile.filter), actuator)
    decider = OperatorDecider(base, panel, clock, strafes=False, in_classes=profile.teleop.steer_in_classes)
    decider.infer(np.zeros((2, 2), np.uint16), clock)  # a frame in hand
    return clock, panel, decider


def test_the_default_timeout_is_the_ttl_less_one_period():
    assert input_timeout_ns(load_profile("scooter")) == 117_500_000  # 180 ms less 62.5
    assert input_timeout_ns(load_profile("spherical")) == 40_000_000  # 50 ms less 10


def test_the_operator_drives_only_while_the_switch_is_held_and_its_input_speaks():
    clock, panel, decider = rig()
    assert decider.command_for(Action.DRIVE).speed_mps == 0.0  # nobody holds it
    panel.update(HELD, "web:1")
    assert decider.command_for(Action.DRIVE).speed_mps == 1.5 and decider.held
    clock.ns = TIMEOUT
    assert decider.command_for(Action.DRIVE).speed_mps == 1.5  # the last word is TIMEOUT old: still in force
    clock.ns = TIMEOUT + 1
    assert decider.command_for(Action.DRIVE).speed_mps == 0.0 and not decider.held
    [silence] = decider.take_let_gos()
    assert silence.silent and silence.word_ns == 0 and silence.stop_ns == TIMEOUT + 1


def test_letting_go_or_a_page_gone_is_seen_at_the_next_tick():
    for let_go in ("update", "release"):
        clock, panel, decider = rig()
        panel.update(HELD, "web:1")
        decider.command_for(Action.DRIVE)
        clock.ns = 5 * MS
        if let_go == "update":
            panel.update(Intent(steer=0.5, throttle=1.0, held=False), "web:1")
        else:
            panel.release("web:1")
        clock.ns = 6 * MS
        assert decider.command_for(Action.DRIVE).speed_mps == 0.0
        [seen] = decider.take_let_gos()
        assert not seen.silent and (seen.word_ns, seen.stop_ns) == (5 * MS, 6 * MS)


def test_a_let_go_during_the_supervisors_hold_is_still_a_let_go():
    _clock, panel, decider = rig()
    panel.update(HELD, "pad")
    decider.command_for(Action.DRIVE)
    panel.update(Intent(), "pad")
    decider.command_for(Action.HOLD)  # a stale frame, say, on the tick the switch was let go
    assert len(decider.take_let_gos()) == 1
    decider.command_for(Action.DRIVE)
    assert decider.take_let_gos() == []


def test_one_input_holds_the_switch_at_a_time():
    clock, panel, _decider = rig()
    assert panel.update(HELD, "web:1")
    assert not panel.update(HELD, "web:2") and panel.refused_updates == 1
    assert not panel.update(Intent(), "gamepad") and panel.refused_updates == 1  # at rest, it asks nothing
    assert panel.holder(clock()) == "web:1"
    clock.ns = TIMEOUT + 1  # web:1 fell silent: another may take it
    assert panel.update(HELD, "web:2") and panel.holder(clock()) == "web:2"


def test_input_that_is_not_finite_lets_go_and_values_are_clipped():
    assert Intent(steer=math.nan, throttle=1.0, held=True).bounded() == Intent()
    assert Intent(steer=3.0, throttle=-1.0, strafe=-2.0, held=True).bounded() == Intent(1.0, 0.0, -1.0, True)


def test_the_supervisors_stop_is_never_overridden_by_the_hand():
    _clock, panel, decider = rig()
    panel.update(HELD, "web:1")
    assert decider.command_for(Action.SAFE_STOP) is None
    assert decider.command_for(Action.ARM).speed_mps == 0.0


def test_a_profile_that_steers_in_classes_drives_the_hand_as_its_nearest_class():
    _, panel, decider = rig("event")  # teleop.steer_in_classes: -45, 0, +45
    panel.update(HELD, "web:1")  # half the hardest turn, full throttle
    assert decider.command_for(Action.DRIVE).steer_deg == 0.0  # a tie turns less
    panel.update(Intent(steer=0.6, throttle=1.0, held=True), "web:1")
    command = decider.command_for(Action.DRIVE)
    assert (command.steer_deg, command.speed_mps) == (45.0, 0.5)
    _, panel, decider = rig("scooter")
    panel.update(Intent(steer=0.6, throttle=1.0, held=True), "web:1")
    # Finely, towards 0.6 of 5 degrees at the handlebar's 20 deg/s: no class of 1 degree steps.
    assert decider.command_for(Action.DRIVE).steer_deg == 1.25
