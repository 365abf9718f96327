"""The HIL host's stalls begin only from driving, on an injected timeline."""

from firmware_bridge.faults import parse_fault_spec
from firmware_bridge.host_stalls import HostStalls, drives_on_newest
from firmware_bridge.protocol import ControllerState, Telemetry

MS = 1_000_000


def run(spec: str, armed_from_ms: int, until_ms: int = 3000) -> HostStalls:
    """Ticks every 10 ms of a controller ARMED from armed_from_ms; the silent ticks are not polled."""
    stalls = HostStalls(parse_fault_spec(spec).host_stall)
    for now_ms in range(0, until_ms, 10):
        now = now_ms * MS
        if not stalls.active(now):
            stalls.begin_if_due(now, now_ms / 1000, driving=now_ms >= armed_from_ms)
    stalls.finish(until_ms * MS)
    return stalls


def test_a_stall_due_while_driving_begins_on_time_and_lasts_its_duration():
    stalls = run("host_stall=1.2+0.5", armed_from_ms=700)
    assert stalls.windows_ns == [(1200 * MS, 1700 * MS)]
    assert stalls.not_begun == 0


def test_a_stall_due_before_the_controller_armed_waits_for_it():
    stalls = run("host_stall=1.2+0.5", armed_from_ms=1450)
    assert stalls.windows_ns == [(1450 * MS, 1950 * MS)]


def test_stalls_follow_one_another_and_one_never_armed_for_is_counted():
    stalls = run("host_stall=0.5+0.3,host_stall=0.6+0.2,host_stall=2.9+1", armed_from_ms=0)
    assert stalls.windows_ns == [(500 * MS, 800 * MS), (800 * MS, 1000 * MS), (2900 * MS, 3000 * MS)]
    assert run("host_stall=1+0.2", armed_from_ms=5000).not_begun == 1


def telemetry(state: ControllerState, last_seq: int) -> Telemetry:
    return Telemetry(state, 0, last_seq, 3, 0, 0, 0, 0, 0, 0, 0, 0, 1000)


def test_a_stall_begins_only_on_telemetry_that_acknowledges_the_newest_command_while_armed():
    armed = telemetry(ControllerState.ARMED, last_seq=41)
    assert drives_on_newest(armed, newest_seq=41, newest_age_ns=62 * MS, ttl_ms=180)
    # Nothing read this poll: the state read before may be stale, as a trip of the controller's own
    # can have come since.
    assert not drives_on_newest(None, newest_seq=41, newest_age_ns=62 * MS, ttl_ms=180)
    # Armed, but on an older command: the newest may have been lost and the expiry close.
    assert not drives_on_newest(armed, newest_seq=42, newest_age_ns=62 * MS, ttl_ms=180)
    assert not drives_on_newest(telemetry(ControllerState.ARMING, 41), 41, 62 * MS, 180)
    # The newest command is half its life old: the controller may expire before the stall begins.
    assert not drives_on_newest(armed, newest_seq=41, newest_age_ns=90 * MS, ttl_ms=180)
