"""The HIL cross-checks on histories built by hand, so each check is seen to fail as well as pass."""

from firmware_bridge.faults import parse_fault_spec
from firmware_bridge.hil_checks import HostRecord, SentCommand, evaluate
from firmware_bridge.simulator.history import SimHistory
from profiles import load_profile

MS = 1_000_000
COUNTERS = {"controller_late_rejected": 1, "crc_errors": 0, "reconnects": 0, "controller_resets": 0}


def _run_with_one_refusal(transit_ms: float) -> dict:
    """A spherical run (ttl 50 ms) on a 20 ms link: 20 commands applied, then one refused as late."""
    history = SimHistory()
    history.record("state", 0, state="ARMED", reason="NONE")
    sent = []
    for i in range(20):
        sent.append(SentCommand(i * 10 * MS, i, 0, 500, 50))
        history.record("apply", i * 10 * MS + 21 * MS, seq=i, steer_cdeg=0, speed_mm_s=500, ttl_ms=50)
    sent.append(SentCommand(200 * MS, 20, 0, 500, 50))
    history.record("reject", 200 * MS + round(transit_ms * MS), reason="LATE", seq=20)
    host = HostRecord(epoch_ns=0, sent=sent, expiry_error_ms=2.0)
    return evaluate(load_profile("spherical"), parse_fault_spec("latency=20"), host, history, dict(COUNTERS))


def test_a_refusal_after_the_commands_life_is_a_stall_not_a_fault():
    report = _run_with_one_refusal(transit_ms=60.0)
    assert report["checks"]["late_refusals_were_held_past_their_life"]
    assert report["late_transit_ms"] == {"min": 60.0, "max": 60.0}


def test_a_refusal_inside_the_commands_life_means_the_expiry_was_set_early():
    # 50 ms of ttl less 2 ms of clock error and 1 ms of rounding: a refusal after 21 ms is the host's fault.
    report = _run_with_one_refusal(transit_ms=21.0)
    assert not report["checks"]["late_refusals_were_held_past_their_life"]
    assert not report["ok"]


def _driven_then_tripped(times_ms: list[int], trip_ms: int) -> tuple[list[SentCommand], SimHistory]:
    """Spherical commands (ttl 50 ms) sent at times_ms, each applied 1 ms on, then a silence trip."""
    history = SimHistory()
    history.record("state", 0, state="ARMED", reason="NONE")
    sent = [SentCommand(t * MS, i, 0, 500, 50) for i, t in enumerate(times_ms)]
    for command in sent:
        history.record("apply", command.t_ns + MS, seq=command.seq, steer_cdeg=0, speed_mm_s=500, ttl_ms=50)
    history.record("state", trip_ms * MS, state="FAILSAFE", reason="TTL_EXPIRED")
    return sent, history


def _run_with_a_trip(gap_ms: tuple[int, int] | None, spec: str = "", error_ms: float = 0.0) -> dict:
    """A command every 10 ms to 400 ms but in gap_ms, a silence trip at 250 ms."""
    times = [t for t in range(0, 410, 10) if gap_ms is None or not gap_ms[0] < t < gap_ms[1]]
    sent, history = _driven_then_tripped(times, trip_ms=250)
    gaps = [] if gap_ms is None else [(gap_ms[0] * MS, gap_ms[1] * MS)]
    host = HostRecord(epoch_ns=0, sent=sent, send_gaps_ns=gaps, expiry_error_ms=error_ms)
    counters = {**COUNTERS, "controller_late_rejected": 0}
    return evaluate(load_profile("spherical"), parse_fault_spec(spec), host, history, counters)


def test_a_trip_after_the_host_fell_silent_for_the_commands_life_is_explained():
    report = _run_with_a_trip(gap_ms=(190, 300))
    assert (report["failsafe_trips"], report["unexplained_trips"]) == (1, 0)
    assert report["stalls_ms"] == [110.0]


def test_a_trip_while_a_command_read_in_time_was_alive_is_not():
    assert _run_with_a_trip(gap_ms=None)["unexplained_trips"] == 1
    # Sent at 220 ms, read by 227 ms and good for 49 ms: the trip at 250 ms is the link's doing.
    assert _run_with_a_trip(gap_ms=(190, 220))["unexplained_trips"] == 1


def test_latency_shortens_the_silence_a_trip_needs():
    # 20 ms each way: the command sent at 240 ms is read at 260 ms at best, after the trip at 250 ms;
    # the newest read by then is the one sent at 200 ms, past its 49 ms life. Without the latency,
    # the one sent at 240 ms was read by 247 ms, alive.
    assert _run_with_a_trip(gap_ms=(200, 240), spec="latency=20")["unexplained_trips"] == 0
    assert _run_with_a_trip(gap_ms=(200, 240))["unexplained_trips"] == 1


def test_the_clock_error_shortens_the_life_of_each_command():
    # The command sent at 210 ms is the newest read by the trip at 250 ms, 40 ms on: past its life
    # of 50 ms less 12 ms of clock error and 1 ms of rounding, within its life with no error.
    assert _run_with_a_trip(gap_ms=(210, 260), error_ms=12.0)["unexplained_trips"] == 0
    assert _run_with_a_trip(gap_ms=(210, 260))["unexplained_trips"] == 1


def _host_stall_run(began_ms: int | None, trip_ms: int) -> dict:
    """Driving from 0 ms to 990 ms; the host's one stall of 500 ms began at began_ms, or never."""
    sent, history = _driven_then_tripped(list(range(0, 1000, 10)), trip_ms)
    host = HostRecord(epoch_ns=0, sent=sent)
    if began_ms is None:
        host.stalls_not_begun = 1
    else:
        host.stall_windows_ns.append((began_ms * MS, (began_ms + 500) * MS))
    counters = {**COUNTERS, "controller_late_rejected": 0}
    return evaluate(load_profile("spherical"), parse_fault_spec("host_stall=1+0.5"), host, history, counters)


def test_a_host_stall_followed_by_a_stop_in_time_passes():
    report = _host_stall_run(began_ms=1000, trip_ms=1050)
    assert report["checks"]["host_stall_stopped_the_plant"]
    assert report["host_stalls_s"] == [1.0]


def test_a_host_stall_without_a_stop_in_time_fails():
    assert not _host_stall_run(began_ms=1000, trip_ms=1300)["checks"]["host_stall_stopped_the_plant"]


def test_a_host_stall_that_never_began_tested_nothing_and_fails():
    report = _host_stall_run(began_ms=None, trip_ms=1050)
    assert not report["checks"]["host_stall_stopped_the_plant"]
    assert not report["ok"]


def test_a_host_stall_that_began_after_a_trip_fails():
    # The host read ARMED, but the controller had tripped already: that silence stopped nothing.
    assert not _host_stall_run(began_ms=1100, trip_ms=1050)["checks"]["host_stall_stopped_the_plant"]
