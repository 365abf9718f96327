"""The controller state machine of docs/protocol.md section 7, on an injected clock."""

from firmware_bridge.cobs import cobs_decode, cobs_encode
from firmware_bridge.protocol import (
    NO_AGE,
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
    encode_frame,
)
from firmware_bridge.simulator.reference_firmware import TELEMETRY_PERIOD_NS

from .conftest import MS, FirmwareHarness

DRIVE = Drive(steer_cdeg=300, speed_mm_s=1500, ttl_ms=150, expires_ms=0)  # stamped on sending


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


def test_arming_completes_at_500ms_and_not_a_microsecond_sooner(harness):
    harness.send(Arm())
    harness.stream(DRIVE, 450, 50)  # DRIVEs 0 to 400 ms after the first
    harness.advance(49.999)
    harness.send(DRIVE)
    assert harness.fw.state is ControllerState.ARMING
    harness.advance(0.001)
    harness.send(DRIVE)
    assert harness.fw.state is ControllerState.ARMED


def _armed(harness):
    harness.send(Arm())
    harness.stream(DRIVE, 562.5, 62.5)
    assert harness.fw.state is ControllerState.ARMED


def test_ttl_expiry_stops_within_a_tick_and_latches_failsafe(harness):
    _armed(harness)
    harness.send(Drive(500, 1500, 150, 0))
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
    harness.send(Drive(0, 1000, 200, 0))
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
    for bad in (Drive(0, 0, 0, 0), Drive(0, 0, 201, 0), Drive(18001, 0, 50, 0), Drive(0, -10001, 50, 0)):
        harness.send(bad, stamp=False)
    harness.advance(1)
    assert len(harness.applies()) == before
    events = [m for m in _decoded(harness) if isinstance(m, Event) and m.code == EventCode.COMMAND_REJECTED]
    assert [e.detail for e in events] == [RejectReason.OUT_OF_RANGE] * 4


def test_the_limits_themselves_are_in_range(harness):
    _armed(harness)
    for edge in (Drive(18000, 10000, 200, 0), Drive(-18000, -10000, 1, 0)):
        harness.send(edge)
        assert harness.applies()[-1]["steer_cdeg"] == edge.steer_cdeg
    harness.send(Drive(-32768, -32768, 50, 0))  # the most negative i16, whose magnitude an i16 cannot hold
    assert harness.history.of_kind("reject")[-1]["reason"] == "OUT_OF_RANGE"
    assert harness.history.of_kind("reject")[-1]["seq"] == harness.seq - 1


def test_a_base_that_cannot_strafe_refuses_a_sideways_speed(harness):
    _armed(harness)
    before = len(harness.applies())
    harness.send(Drive(0, 500, 150, 0, lateral_mm_s=1))
    assert len(harness.applies()) == before
    assert harness.history.of_kind("reject")[-1]["reason"] == "OUT_OF_RANGE"


def test_a_holonomic_base_strafes_at_the_commanded_speed(firmware):
    harness = FirmwareHarness("goal", firmware)
    _armed(harness)
    harness.stream(Drive(0, 0, 150, 0, lateral_mm_s=-200), 2000, 100)
    assert harness.applies()[-1]["lateral_mm_s"] == -200
    telemetry = [m for m in _decoded(harness) if isinstance(m, Telemetry)][-1]
    assert (telemetry.speed_mm_s, telemetry.lateral_mm_s) == (0, -200)  # to the right, REP 103
    harness.send(Drive(0, 0, 150, 0, lateral_mm_s=10000))
    assert harness.applies()[-1]["lateral_mm_s"] == 10000
    harness.send(Drive(0, 0, 150, 0, lateral_mm_s=-10001))
    assert harness.history.of_kind("reject")[-1]["reason"] == "OUT_OF_RANGE"


def test_repeated_or_old_sequence_numbers_are_rejected(harness):
    _armed(harness)
    harness.send(Drive(100, 0, 150, 0), seq=100)
    harness.send(Drive(200, 0, 150, 0), seq=100)  # duplicate
    harness.send(Drive(300, 0, 150, 0), seq=90)  # older
    assert [a["steer_cdeg"] for a in harness.applies()][-1] == 100
    assert harness.history.of_kind("reject")[-1]["reason"] == "STALE_SEQUENCE"


def test_a_sequence_number_half_the_range_ahead_counts_as_old(harness):
    harness.send(Drive(0, 0, 50, 0), seq=250)
    harness.send(Drive(0, 0, 50, 0), seq=(250 + 128) % 256)
    assert harness.history.of_kind("reject")[-1] == {
        "t_ns": harness.now,
        "kind": "reject",
        "reason": "STALE_SEQUENCE",
        "seq": 122,
    }
    harness.send(Drive(0, 0, 50, 0), seq=(250 + 127) % 256)  # across the wrap, 127 ahead: new
    assert len(harness.history.of_kind("reject")) == 1
    assert harness.fw.seq_gaps == 126


def test_sequence_gaps_are_counted(harness):
    harness.send(Drive(0, 0, 50, 0), seq=10)
    harness.send(Drive(0, 0, 50, 0), seq=14)
    assert harness.fw.seq_gaps == 3


def test_arm_accepts_any_sequence_number(harness):
    harness.send(Drive(0, 0, 50, 0), seq=200)
    harness.send(Arm(), seq=3)  # a restarted host
    assert harness.fw.state is ControllerState.ARMING
    harness.send(Drive(0, 0, 50, 0), seq=4)
    assert harness.history.of_kind("reject") == []


def test_estop_latches_failsafe_from_armed(harness):
    _armed(harness)
    harness.send(Estop(1))
    assert (harness.fw.state, harness.fw.reason) == (ControllerState.FAILSAFE, StopReason.ESTOP)
    harness.send(DRIVE)
    assert harness.history.of_kind("apply")[-1]["t_ns"] < harness.now


def test_a_trip_of_its_own_protection_stops_and_latches_failsafe_until_rearmed(harness):
    _armed(harness)
    harness.fw.trip(harness.now)
    assert (harness.fw.state, harness.fw.reason) == (ControllerState.FAILSAFE, StopReason.DRIVER_FAULT)
    assert harness.history.of_kind("stop")[-1]["reason"] == "DRIVER_FAULT"
    applied = len(harness.applies())
    harness.stream(DRIVE, 100, 62.5)  # the host keeps streaming: refused until ARM and 0.5 s of stream
    assert len(harness.applies()) == applied
    harness.advance(2000)
    assert (harness.fw.plant.speed_mps, harness.fw.plant.steer_deg) == (0.0, 0.0)


def test_a_trip_while_disarmed_changes_nothing(harness):
    harness.fw.trip(harness.now)
    assert (harness.fw.state, harness.fw.reason) == (ControllerState.DISARMED, StopReason.POWER_ON)


def test_firmware_of_another_version_sends_frames_a_host_refuses(harness):
    foreign = harness.firmware(harness.fw.plant, harness.history, harness.now, version=1)
    decoder = StreamDecoder()
    assert list(decoder.feed(foreign.tick(harness.now))) == []
    assert decoder.stats.foreign_version == 1 and decoder.stats.bad_version == 2  # the boot event and telemetry


def test_disarm(harness):
    _armed(harness)
    harness.send(Disarm())
    assert (harness.fw.state, harness.fw.reason) == (ControllerState.DISARMED, StopReason.DISARM)


def test_telemetry_is_sent_at_50hz_on_an_absolute_schedule(harness):
    harness.advance(999, step_ms=0.7)
    telemetry = [m for m in _decoded(harness) if isinstance(m, Telemetry)]
    assert len(telemetry) == 1000 * MS // TELEMETRY_PERIOD_NS
    assert [t.uptime_ms for t in telemetry[:3]] == [0, 20, 40]


def test_missed_telemetry_slots_are_skipped_not_sent_in_a_burst(harness):
    harness.advance(1)
    harness.advance(65, step_ms=65)  # the controller was busy: the slots at 20, 40 and 60 ms pass
    harness.advance(40)
    telemetry = [m for m in _decoded(harness) if isinstance(m, Telemetry)]
    assert [t.uptime_ms for t in telemetry] == [1, 66, 80, 100]


def test_the_age_of_the_acknowledged_frame_saturates_below_no_age(harness):
    harness.send(Arm())
    harness.advance(65_534, step_ms=5000)
    assert harness.fw.telemetry(harness.now).last_seq_age_ms == NO_AGE - 1
    harness.advance(1)
    assert harness.fw.telemetry(harness.now).last_seq_age_ms == NO_AGE - 1
    harness.advance(10_000, step_ms=5000)
    assert harness.fw.telemetry(harness.now).last_seq_age_ms == NO_AGE - 1


def test_telemetry_reports_state_seq_counters_and_measurements(harness):
    _armed(harness)
    harness.send(Drive(300, 1500, 150, 0), seq=harness.seq + 1)  # skips one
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
    harness.stream(Drive(900, 1000, 150, 0), 1000, 62.5)
    assert harness.fw.plant.steer_deg == 5.0


def test_a_drive_that_arrives_after_its_expiry_is_refused_as_late(harness):
    _armed(harness)
    applied = len(harness.applies())
    harness.send(Drive(400, 1500, 150, harness.uptime_ms), stamp=False)  # expires the moment it lands
    harness.send(Drive(400, 1500, 150, harness.uptime_ms - 30), stamp=False)  # sat 30 ms too long on the way
    assert len(harness.applies()) == applied
    assert harness.fw.late_rejected == 2
    assert harness.fw.telemetry(harness.now).late_rejected == 2
    assert harness.history.of_kind("reject")[-1]["reason"] == "LATE"


def test_a_drive_that_arrives_exactly_at_its_expiry_is_late(harness):
    harness.advance(7)  # on a whole millisecond of the firmware's clock
    harness.send(Drive(0, 0, 50, harness.uptime_ms), stamp=False)
    harness.send(Drive(0, 0, 50, harness.uptime_ms + 1), stamp=False)
    assert harness.fw.late_rejected == 1


def test_a_late_drive_is_refused_even_before_arming(harness):
    harness.advance(10)
    harness.send(Drive(0, 0, 50, harness.uptime_ms - 1), stamp=False)
    assert (harness.fw.late_rejected, harness.fw.commands_rejected) == (1, 0)


def test_an_accepted_drive_stops_at_its_expiry_when_that_comes_before_its_ttl(harness):
    _armed(harness)
    harness.send(Drive(500, 1500, 150, harness.uptime_ms + 40), stamp=False)  # 110 ms already spent on the way
    sent_at = harness.now
    harness.advance(39)
    assert harness.fw.state is ControllerState.ARMED
    harness.advance(1)
    assert (harness.fw.state, harness.fw.reason) == (ControllerState.FAILSAFE, StopReason.TTL_EXPIRED)
    assert harness.history.of_kind("stop")[-1]["t_ns"] - sent_at == 40 * MS


def test_the_ttl_still_caps_an_expiry_far_in_the_future(harness):
    _armed(harness)
    harness.send(Drive(500, 1500, 150, harness.uptime_ms + 10_000), stamp=False)  # a host clock gone wrong
    harness.advance(150)
    assert (harness.fw.state, harness.fw.reason) == (ControllerState.FAILSAFE, StopReason.TTL_EXPIRED)


def test_the_expiry_compares_across_the_uptime_wrap(harness):
    # A firmware 5 ms short of its 49-day uptime wrap: expiries just past the wrap are in the future.
    harness.fw = harness.firmware(harness.fw.plant, harness.history, harness.now - (2**32 - 5) * MS)
    harness.send(Arm())
    assert harness.uptime_ms % 2**32 == 2**32 - 5
    harness.send(Drive(0, 0, 150, (harness.uptime_ms + 20) % 2**32), stamp=False)
    harness.send(Drive(0, 0, 150, (harness.uptime_ms - 1) % 2**32), stamp=False)
    assert harness.fw.late_rejected == 1
    assert harness.history.of_kind("reject")[-1]["seq"] == 2


def test_telemetry_says_how_long_ago_the_acknowledged_frame_arrived(harness):
    assert harness.fw.telemetry(harness.now).last_seq_age_ms == NO_AGE
    harness.send(Arm())
    harness.advance(7)
    t = harness.fw.telemetry(harness.now)
    assert (t.last_seq, t.last_seq_age_ms) == (0, 7)


def test_frames_of_another_protocol_version_never_arm(harness):
    body = bytearray(cobs_decode(encode_frame(Arm(), 0)[:-1]))
    body[0] = 0x10  # version 1
    harness.fw.feed(cobs_encode(bytes(body)) + b"\x00", harness.now)
    assert harness.fw.state is ControllerState.DISARMED
    assert harness.fw.decoder.stats.bad_version == 1
