"""The HIL host's stalls begin only from driving, on an injected timeline."""

from firmware_bridge.faults import parse_fault_spec
from firmware_bridge.host_stalls import HostStalls

MS = 1_000_000


def run(spec: str, armed_from_ms: int, until_ms: int = 3000) -> HostStalls:
    """Ticks every 10 ms of a controller ARMED from armed_from_ms; the silent ticks are not polled."""
    stalls = HostStalls(parse_fault_spec(spec).host_stall)
    for now_ms in range(0, until_ms, 10):
        now = now_ms * MS
        if not stalls.active(now):
            stalls.begin_if_due(now, now_ms / 1000, armed=now_ms >= armed_from_ms)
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
