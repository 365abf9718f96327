"""The controller state machine of docs/protocol.md section 7, on an injected clock."""

from firmware_bridge.protocol import (
    Arm,
    ControllerState,
    Disarm,
    Drive,
    Estop,
    Event,
    EventCode,
    RejectReason,
    StopReason,
    StreamDecoder,
    Telemetry,
)
from firmware_bridge.simulator.firmware import TELEMETRY_PERIOD_NS

from .conftest import MS

DRIVE = Drive(steer_cdeg=300, speed_mm_s=1500, ttl_ms=150)


def _decoded(harness):
    return [p.message for p in StreamDecoder().feed(bytes(harness.out))]


def test_boots_disarmed_and_announces_it(harness):
    harness.advance(1)
    assert harness.fw.state is ControllerState.DISARMED
    assert harness.fw.reason is StopReason.POWER_ON
    assert _decoded(harness)[0] == Event(EventCode.BOOT, ControllerState.DISARMED, 0, 0)


def test_drive_is_refused_until_armed(harness):
    harness.stream(DRIVE, 300, 62.5)
    assert harness.applies() == []
    assert harness.fw.commands_rejected == 5


def test_arming_needs_half_a_second_of_valid_stream(harness):
    harness.send(Arm())
    assert harness.fw.state is ControllerState.ARMING
    harness.stream(DRIVE, 500, 62.5)  # 8 DRIVEs, the last 437.5 ms after the first: not yet
    assert harness.fw.state is ControllerState.ARMING
    assert harness.applies() == []
    harness.send(DRIVE)  # the 9th arrives 500 ms after the first
    assert harness.fw.state is ControllerState.ARMED
    assert len(harness.applies()) == 1
    assert harness.applies()[0]["steer_cdeg"] == 300


def _armed(harness):
    harness.send(Arm())
    harness.stream(DRIVE, 562.5, 62.5)
    assert harness.fw.state is ControllerState.ARMED


def test_ttl_expiry_stops_within_a_tick_and_latches_failsafe(harness):
    _armed(harness)
    harness.send(Drive(500, 1500, 150))
    sent_at = harness.now
    harness.advance(149)
    assert harness.fw.state is ControllerState.ARMED
    harness.advance(1)
    assert harness.fw.state is ControllerState.FAILSAFE
    assert harness.fw.reason is StopReason.TTL_EXPIRED
    stop = harness.history.of_kind("stop")[-1]
    assert stop["t_ns"] - sent_at == 150 * MS
    assert stop["was_driving"] is True
    # Latched: a fresh stream alone does not bring it back.
    harness.stream(DRIVE, 1000, 62.5)
    assert harness.fw.state is ControllerState.FAILSAFE
    assert harness.history.of_kind("apply")[-1]["steer_cdeg"] == 500


def test_watchdog_caps_a_200ms_ttl(harness):
    _armed(harness)
    harness.send(Drive(0, 1000, 200))
    harness.advance(200)
    assert (harness.fw.state, harness.fw.reason) == (ControllerState.FAILSAFE, StopReason.WATCHDOG)


def test_outputs_are_zeroed_on_stop(harness):
    _armed(harness)
    harness.advance(2000)
    assert harness.fw.plant.speed_mps == 0.0
    assert harness.fw.plant.steer_deg == 0.0


def test_rearm_after_failsafe_takes_arm_plus_stream(harness):
    _armed(harness)
    harness.advance(300)
    assert harness.fw.state is ControllerState.FAILSAFE
    harness.send(Arm())
    harness.stream(DRIVE, 562.5, 62.5)
    assert harness.fw.state is ControllerState.ARMED


def test_arming_without_a_stream_times_out(harness):
    harness.send(Arm())
    harness.advance(200)
    assert (harness.fw.state, harness.fw.reason) == (ControllerState.FAILSAFE, StopReason.WATCHDOG)


def test_a_gap_longer_than_the_ttl_breaks_arming(harness):
    harness.send(Arm())
    harness.stream(DRIVE, 250, 62.5)
    harness.advance(150)
    assert (harness.fw.state, harness.fw.reason) == (ControllerState.FAILSAFE, StopReason.TTL_EXPIRED)


def test_a_backlog_burst_cannot_arm(harness):
    """Frames released all at once (a drained stall) span no time, so they never complete arming."""
    harness.send(Arm())
    for _ in range(50):
        harness.send(DRIVE)
    assert harness.fw.state is ControllerState.ARMING
    assert harness.applies() == []


def test_out_of_range_drive_is_rejected_with_an_event(harness):
    _armed(harness)
    before = len(harness.applies())
    harness.out.clear()
    for bad in (Drive(0, 0, 0), Drive(0, 0, 201), Drive(18001, 0, 50), Drive(0, -10001, 50)):
        harness.send(bad)
    harness.advance(1)
    assert len(harness.applies()) == before
    events = [m for m in _decoded(harness) if isinstance(m, Event) and m.code == EventCode.COMMAND_REJECTED]
    assert [e.detail for e in events] == [RejectReason.OUT_OF_RANGE] * 4


def test_repeated_or_old_sequence_numbers_are_rejected(harness):
    _armed(harness)
    harness.send(Drive(100, 0, 150), seq=100)
    harness.send(Drive(200, 0, 150), seq=100)  # duplicate
    harness.send(Drive(300, 0, 150), seq=90)  # older
    assert [a["steer_cdeg"] for a in harness.applies()][-1] == 100
    assert harness.history.of_kind("reject")[-1]["reason"] == "STALE_SEQUENCE"


def test_sequence_gaps_are_counted(harness):
    harness.send(Drive(0, 0, 50), seq=10)
    harness.send(Drive(0, 0, 50), seq=14)
    assert harness.fw.seq_gaps == 3


def test_arm_accepts_any_sequence_number(harness):
    harness.send(Drive(0, 0, 50), seq=200)
    harness.send(Arm(), seq=3)  # a restarted host
    assert harness.fw.state is ControllerState.ARMING
    harness.send(Drive(0, 0, 50), seq=4)
    assert harness.history.of_kind("reject") == []


def test_estop_latches_failsafe_from_armed(harness):
    _armed(harness)
    harness.send(Estop(1))
    assert (harness.fw.state, harness.fw.reason) == (ControllerState.FAILSAFE, StopReason.ESTOP)
    harness.send(DRIVE)
    assert harness.history.of_kind("apply")[-1]["t_ns"] < harness.now


def test_disarm(harness):
    _armed(harness)
    harness.send(Disarm())
    assert (harness.fw.state, harness.fw.reason) == (ControllerState.DISARMED, StopReason.DISARM)


def test_telemetry_is_sent_at_50hz_on_an_absolute_schedule(harness):
    harness.advance(999, step_ms=0.7)
    telemetry = [m for m in _decoded(harness) if isinstance(m, Telemetry)]
    assert len(telemetry) == 1000 * MS // TELEMETRY_PERIOD_NS
    assert [t.uptime_ms for t in telemetry[:3]] == [0, 20, 40]


def test_telemetry_reports_state_seq_counters_and_measurements(harness):
    _armed(harness)
    harness.send(Drive(300, 1500, 150), seq=harness.seq + 1)  # skips one
    harness.fw.feed(b"\x05\x10\x01\x02\x03\x00", harness.now)  # a corrupt frame
    harness.advance(100)
    t = harness.fw.telemetry(harness.now)
    assert t.state == ControllerState.ARMED
    assert t.last_seq == harness.seq + 1
    assert t.seq_gaps == 1
    assert t.crc_errors + t.rejected >= 1
    assert t.steer_cdeg == 300  # the stepper reached 3 degrees
    assert 0 < t.speed_mm_s <= 1500
    assert t.enc_left > 0 and t.enc_right > t.enc_left  # turning left: the right wheel runs faster
    assert t.uptime_ms == (harness.now - harness.fw.boot_ns) // MS


def test_steering_is_clipped_to_the_plant_travel(harness):
    _armed(harness)
    harness.stream(Drive(900, 1000, 150), 1000, 62.5)
    assert harness.fw.plant.steer_deg == 5.0
