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
