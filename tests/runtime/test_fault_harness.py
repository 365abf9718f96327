"""The fault harness's reading of a drive: which tick stopped it, counted from the fault's start."""

from firmware_bridge.hil_checks import audit_commands
from firmware_bridge.simulator.history import SimHistory
from runtime.faults.harness import MS, DriveRun
from runtime.supervisor import State

T0 = 5_000 * MS


def run_with(states: list[tuple[int, State]], armed_ns: int | None = T0) -> DriveRun:
    history = SimHistory()
    return DriveRun("", armed_ns, {}, [], history, audit_commands([], history), states)


def test_the_stop_tick_is_the_first_that_left_armed_counted_from_one_with_its_time():
    states = [(T0 + 12 * MS, State.ARMED), (T0 + 27 * MS, State.ARMED), (T0 + 41_500_000, State.DEGRADED)]
    assert run_with([*states, (T0 + 55 * MS, State.FAILSAFE)]).stop_tick() == (3, 41.5)


def test_no_stop_tick_when_it_never_left_armed_or_never_settled():
    assert run_with([(T0 + MS, State.ARMED), (T0 + 2 * MS, State.ARMED)]).stop_tick() is None
    assert run_with([(T0 + MS, State.DEGRADED)], armed_ns=None).stop_tick() is None


def test_a_stop_tick_from_a_later_moment_counts_only_the_ticks_that_ended_after_it():
    states = [(T0 + 10 * MS, State.ARMED), (T0 + 20 * MS, State.ARMED), (T0 + 30 * MS, State.DEGRADED)]
    assert run_with(states).stop_tick(from_ns=T0 + 15 * MS) == (2, 15.0)
    assert run_with(states, armed_ns=None).stop_tick(from_ns=T0 + 15 * MS) == (2, 15.0)
