"""`navrun hil --port`: a board's checks from its telemetry alone, on made-up telemetry and on the
simulated controller standing in for a board."""

import pytest

from firmware_bridge.board_checks import TelemetryLog, check_board_faults, evaluate_board, stop_trials
from firmware_bridge.errors import LinkError
from firmware_bridge.faults import FaultSpec, parse_fault_spec
from firmware_bridge.hil import run_hil
from firmware_bridge.hil_checks import HostRecord
from firmware_bridge.protocol import ControllerState, StopReason, Telemetry
from firmware_bridge.simulator.process import simulator_command, spawn_simulator
from profiles import load_profile

MS = 1_000_000
COUNTERS = {"controller_late_rejected": 0, "crc_errors": 0, "reconnects": 0, "controller_resets": 0}


def telemetry(state: ControllerState, reason: StopReason, age_ms: int, uptime_ms: int) -> Telemetry:
    return Telemetry(state, reason, 7, age_ms, 0, 0, 0, 0, 0, 0, 0, 0, uptime_ms)


def log_of(*entries: tuple[int, Telemetry]) -> TelemetryLog:
    log = TelemetryLog()
    for read_ms, t in entries:
        log.add(t, read_ms * MS)
    return log


def host_stalled(start_ms: int, end_ms: int) -> HostRecord:
    host = HostRecord(epoch_ns=0)
    host.stall_windows_ns.append((start_ms * MS, end_ms * MS))
    return host


STALL = parse_fault_spec("host_stall=1+0.5")
ARMED = (ControllerState.ARMED, StopReason.NONE)
TRIPPED = (ControllerState.FAILSAFE, StopReason.TTL_EXPIRED)


@pytest.mark.parametrize(("age_ms", "ok"), [(181, True), (220, True), (221, False)])
def test_the_first_telemetry_of_the_stop_bounds_its_latency(age_ms, ok):
    log = log_of((990, telemetry(*ARMED, 3, 5000)), (1200, telemetry(*TRIPPED, age_ms, 5200)),
                 (1600, telemetry(*ARMED, 2, 5600)))  # fmt: skip
    report = evaluate_board(load_profile("scooter"), STALL, host_stalled(1000, 1500), log, COUNTERS)
    assert report["stop_trials"] == [{"t_s": 1.0, "reason": "TTL_EXPIRED", "latency_bound_ms": age_ms}]
    assert report["checks"] == {"armed": True, "host_stall_stopped_the_plant": ok, "drove_after_last_fault": True}


def test_a_board_that_drives_on_through_the_silence_fails():
    log = log_of((990, telemetry(*ARMED, 3, 5000)), (1400, telemetry(*ARMED, 400, 5400)))
    report = evaluate_board(load_profile("scooter"), STALL, host_stalled(1000, 1500), log, COUNTERS)
    assert report["stop_trials"][0]["latency_bound_ms"] is None
    assert not report["checks"]["host_stall_stopped_the_plant"]
    assert not report["checks"]["drove_after_last_fault"]
    assert not report["ok"]


def test_a_stop_for_another_reason_is_not_a_stop_on_silence():
    log = log_of(
        (990, telemetry(*ARMED, 3, 5000)), (1010, telemetry(ControllerState.FAILSAFE, StopReason.ESTOP, 1, 5020))
    )
    assert stop_trials(host_stalled(1000, 1500), log)[0] == {"t_s": 1.0, "reason": "ESTOP", "latency_bound_ms": None}


def test_a_stall_while_not_driving_is_no_trial_and_tested_nothing():
    log = log_of((990, telemetry(ControllerState.DISARMED, StopReason.POWER_ON, 3, 5000)))
    assert stop_trials(host_stalled(1000, 1500), log) == []
    report = evaluate_board(load_profile("scooter"), STALL, host_stalled(1000, 1500), log, COUNTERS)
    assert not report["checks"]["host_stall_stopped_the_plant"]


def test_only_host_faults_go_with_a_board():
    check_board_faults(parse_fault_spec("host_stall=2+0.5,host_stall=5+1"))
    with pytest.raises(ValueError, match="--fault flip, reset: only the simulated controller injects these"):
        check_board_faults(parse_fault_spec("flip=0.01,reset=3,host_stall=1+1"))


@pytest.mark.parametrize(("controller_fault", "ok"), [("", True), ("latency=80", False)])
def test_the_simulated_controller_as_a_board(tmp_path, controller_fault, ok):
    """Reached by its pty only, as a board would be: a good one passes; one behind a line slower
    than the ttl refuses every command as late, never arms, and fails."""
    command = simulator_command("spherical", tmp_path, parse_fault_spec(controller_fault), 0, 0, firmware="c")
    with spawn_simulator(command, tmp_path) as pty:
        report = run_hil("spherical", parse_fault_spec("host_stall=1.5+0.4"), 3.0, port=pty)
    assert report["ok"] is ok
    assert report["checks"]["armed"] is ok
    if ok:
        assert report["checks"]["host_stall_stopped_the_plant"]
        # spherical's ttl is 50 ms: the stop shows in the next telemetry, at most 20 ms on
        assert report["max_stop_latency_bound_ms"] <= 50 + 1 + 20


def test_a_board_of_another_protocol_version_is_one_error_line(tmp_path):
    command = simulator_command("spherical", tmp_path, parse_fault_spec("version=2"), 0, 0)
    with spawn_simulator(command, tmp_path) as pty, pytest.raises(LinkError, match="speaks protocol v2"):
        run_hil("spherical", FaultSpec(), 2.0, port=pty)
