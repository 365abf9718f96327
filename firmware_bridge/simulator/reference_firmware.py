"""The controller firmware of docs/protocol.md, as a pure state machine: bytes and time in, bytes out.

Safety rules it implements:
- DRIVE is acted on only while ARMED. A DRIVE that arrives at or after its expiry (expires_ms, on this
  controller's uptime clock) is refused as LATE. An accepted one is acted on until the earliest of its
  expiry, ttl_ms after it arrived, and the 200 ms watchdog; then the outputs are zeroed and FAILSAFE
  latches, in ARMING or ARMED.
- Leaving DISARMED or FAILSAFE takes ARM and then at least 0.5 s of valid DRIVE stream.
- A DRIVE with a sideways speed is refused as OUT_OF_RANGE by a base that cannot strafe.
"""

from firmware_bridge.protocol import (
    MAX_SPEED_MM_S,
    MAX_STEER_CDEG,
    MAX_TTL_MS,
    NO_AGE,
    PROTOCOL_VERSION,
    Arm,
    ControllerState,
    Disarm,
    Drive,
    Estop,
    Event,
    EventCode,
    Message,
    Packet,
    RejectReason,
    StopReason,
    StreamDecoder,
    Telemetry,
    encode_frame,
)
from firmware_bridge.simulator.history import SimHistory
from firmware_bridge.simulator.plants import Plant

MS = 1_000_000
WATCHDOG_NS = 200 * MS
ARM_STREAM_NS = 500 * MS
TELEMETRY_PERIOD_NS = 20 * MS


class ControllerFirmware:
    def __init__(self, plant: Plant, history: SimHistory, boot_ns: int, version: int = PROTOCOL_VERSION) -> None:
        """version: the protocol version it sends; another than the host's simulates foreign firmware."""
        self.plant = plant
        self.version = version
        self.history = history
        self.boot_ns = boot_ns
        self.decoder = StreamDecoder()
        self.state = ControllerState.DISARMED
        self.reason = StopReason.POWER_ON
        self.seq_gaps = 0
        self.commands_rejected = 0
        self.late_rejected = 0
        self._tx_seq = 0
        self._rx_seq: int | None = None
        self._rx_ns = boot_ns  # when the frame _rx_seq names arrived
        self._target = (0.0, 0.0, 0.0)  # steering deg, speed and lateral speed m/s
        self._expires_ns = 0
        self._expiry_reason = StopReason.WATCHDOG  # what a stop at _expires_ns is reported as
        self._last_valid_ns = boot_ns
        self._stream_start_ns: int | None = None
        self._last_tick_ns = boot_ns
        self._next_telemetry_ns = boot_ns
        self._encoder_base = plant.encoder_counts
        self._outbox = bytearray()
        history.record("boot", boot_ns)
        self._emit(Event(EventCode.BOOT, self.state, 0, 0))

    # -- input ---------------------------------------------------------------------------------------
    def feed(self, data: bytes, now_ns: int) -> None:
        for packet in self.decoder.feed(data):
            self._handle(packet, now_ns)

    def _handle(self, packet: Packet, now_ns: int) -> None:
        message = packet.message
        if isinstance(message, Arm):
            self._rx_seq, self._rx_ns = packet.seq, now_ns
            self._arm(now_ns)
            return
        if not self._sequence_ok(packet.seq):
            self._reject(RejectReason.STALE_SEQUENCE, now_ns, packet.seq)
            return
        self._rx_ns = now_ns
        if isinstance(message, Drive):
            self._drive(message, packet.seq, now_ns)
        elif isinstance(message, Estop):
            self._stop(StopReason.ESTOP, now_ns, ControllerState.FAILSAFE)
        elif isinstance(message, Disarm):
            self._stop(StopReason.DISARM, now_ns, ControllerState.DISARMED)
        # Telemetry and Event are controller-to-host; a looped-back one is ignored.

    def _sequence_ok(self, seq: int) -> bool:
        """Sequence numbers must advance (mod 256, by less than half the range); gaps are counted."""
        if self._rx_seq is not None:
            ahead = (seq - self._rx_seq) % 256
            if ahead == 0 or ahead >= 128:
                return False
            self.seq_gaps += ahead - 1
        self._rx_seq = seq
        return True

    def _arm(self, now_ns: int) -> None:
        if self.state in (ControllerState.DISARMED, ControllerState.FAILSAFE):
            self._stream_start_ns = None
            self._last_valid_ns = now_ns
            self._expires_ns = now_ns + WATCHDOG_NS
            self._expiry_reason = StopReason.WATCHDOG
            self._set_state(ControllerState.ARMING, StopReason.NONE, now_ns)

    def _drive(self, drive: Drive, seq: int, now_ns: int) -> None:
        if not (
            0 < drive.ttl_ms <= MAX_TTL_MS
            and abs(drive.steer_cdeg) <= MAX_STEER_CDEG
            and abs(drive.speed_mm_s) <= MAX_SPEED_MM_S
            and abs(drive.lateral_mm_s) <= (MAX_SPEED_MM_S if self.plant.strafes else 0)
        ):
            self._reject(RejectReason.OUT_OF_RANGE, now_ns, seq)
            return
        expiry_ns = self._expiry_ns(drive.expires_ms, now_ns)
        if now_ns >= expiry_ns:
            # Counted without an event: on a slow link every command is late, and events would crowd
            # out the telemetry that lets the host see why.
            self.late_rejected += 1
            self.history.record("reject", now_ns, reason=RejectReason.LATE.name, seq=seq)
            return
        if self.state not in (ControllerState.ARMING, ControllerState.ARMED):
            self.commands_rejected += 1  # routine while disarmed, so counted without an event
            return
        self._last_valid_ns = now_ns
        self._expires_ns = min(now_ns + min(drive.ttl_ms * MS, WATCHDOG_NS), expiry_ns)
        self._expiry_reason = StopReason.WATCHDOG if drive.ttl_ms * MS >= WATCHDOG_NS else StopReason.TTL_EXPIRED
        if self.state is ControllerState.ARMING:
            if self._stream_start_ns is None:
                self._stream_start_ns = now_ns
            if now_ns - self._stream_start_ns < ARM_STREAM_NS:
                return
            self._set_state(ControllerState.ARMED, StopReason.NONE, now_ns)
        self._target = (drive.steer_cdeg / 100.0, drive.speed_mm_s / 1000.0, drive.lateral_mm_s / 1000.0)
        self.history.record(
            "apply",
            now_ns,
            seq=seq,
            steer_cdeg=drive.steer_cdeg,
            speed_mm_s=drive.speed_mm_s,
            lateral_mm_s=drive.lateral_mm_s,
            ttl_ms=drive.ttl_ms,
        )

    def _expiry_ns(self, expires_ms: int, now_ns: int) -> int:
        """expires_ms on this clock, as a time; the u32 wraps, so it counts as at most 2**31 ms away."""
        uptime_ms = (now_ns - self.boot_ns) // MS
        ahead_ms = (expires_ms - uptime_ms + 2**31) % 2**32 - 2**31
        return self.boot_ns + (uptime_ms + ahead_ms) * MS

    def _reject(self, reason: RejectReason, now_ns: int, seq: int) -> None:
        self.commands_rejected += 1
        self._emit(Event(EventCode.COMMAND_REJECTED, self.state, reason, self.uptime_ms(now_ns)))
        self.history.record("reject", now_ns, reason=reason.name, seq=seq)

    # -- time ----------------------------------------------------------------------------------------
    def tick(self, now_ns: int) -> bytes:
        """Advance to now_ns; returns the bytes to transmit (events and telemetry that fell due)."""
        if self.state in (ControllerState.ARMING, ControllerState.ARMED) and now_ns >= self._expires_ns:
            self._stop(self._expiry_reason, now_ns, ControllerState.FAILSAFE)
        dt_s = max(0, now_ns - self._last_tick_ns) / 1e9
        self._last_tick_ns = now_ns
        steer, speed, lateral = self._target
        self.plant.step(steer, speed, dt_s, lateral)
        if now_ns >= self._next_telemetry_ns:
            # Absolute schedule, skipping missed slots rather than bursting to catch up.
            missed = (now_ns - self._next_telemetry_ns) // TELEMETRY_PERIOD_NS
            self._next_telemetry_ns += (missed + 1) * TELEMETRY_PERIOD_NS
            self._emit(self.telemetry(now_ns))
        out = bytes(self._outbox)
        self._outbox.clear()
        return out

    def trip(self, now_ns: int) -> None:
        """Its own protection (over-current, a driver fault) cuts the outputs: FAILSAFE, DRIVER_FAULT."""
        if self.state in (ControllerState.ARMING, ControllerState.ARMED):
            self._stop(StopReason.DRIVER_FAULT, now_ns, ControllerState.FAILSAFE)

    def power_off(self, now_ns: int) -> None:
        """A reset cuts the outputs at once; the firmware that boots next starts with them off."""
        if self.state is ControllerState.ARMED:
            self.history.record("stop", now_ns, reason="RESET", was_driving=True, last_valid_ns=self._last_valid_ns)

    def _stop(self, reason: StopReason, now_ns: int, state: ControllerState) -> None:
        was_driving = self.state is ControllerState.ARMED
        self._target = (0.0, 0.0, 0.0)
        self._stream_start_ns = None
        if was_driving or reason in (StopReason.ESTOP, StopReason.DISARM):
            self.history.record(
                "stop",
                now_ns,
                reason=reason.name,
                was_driving=was_driving,
                last_valid_ns=self._last_valid_ns,
            )
        self._set_state(state, reason, now_ns)

    def _set_state(self, state: ControllerState, reason: StopReason, now_ns: int) -> None:
        if (state, reason) == (self.state, self.reason):
            return
        self.state = state
        self.reason = reason
        self.history.record("state", now_ns, state=state.name, reason=reason.name)
        self._emit(Event(EventCode.STATE_CHANGED, state, reason, self.uptime_ms(now_ns)))

    # -- output --------------------------------------------------------------------------------------
    def uptime_ms(self, now_ns: int) -> int:
        return ((now_ns - self.boot_ns) // MS) & 0xFFFFFFFF

    def telemetry(self, now_ns: int) -> Telemetry:
        stats = self.decoder.stats
        age_ms = NO_AGE if self._rx_seq is None else min(NO_AGE - 1, (now_ns - self._rx_ns) // MS)
        return Telemetry(
            state=self.state,
            reason=self.reason,
            last_seq=self._rx_seq or 0,
            last_seq_age_ms=age_ms,
            crc_errors=stats.crc_errors & 0xFFFF,
            seq_gaps=self.seq_gaps & 0xFFFF,
            rejected=(stats.discarded - stats.crc_errors + self.commands_rejected) & 0xFFFF,
            late_rejected=self.late_rejected & 0xFFFF,
            uptime_ms=self.uptime_ms(now_ns),
            **measurements(self.plant, self._encoder_base),
        )

    def _emit(self, message: Message) -> None:
        self._outbox += encode_frame(message, self._tx_seq, self.version)
        self._tx_seq = (self._tx_seq + 1) & 0xFF


def measurements(plant: Plant, encoder_base: tuple[int, int]) -> dict[str, int]:
    """What the controller's sensors read, in TELEMETRY's units; encoders count from its boot."""
    left, right = plant.encoder_counts
    return {
        "steer_cdeg": round(plant.steer_deg * 100),
        "speed_mm_s": round(plant.speed_mps * 1000),
        "lateral_mm_s": round(plant.lateral_mps * 1000),
        "enc_left": _wrap_i32(left - encoder_base[0]),
        "enc_right": _wrap_i32(right - encoder_base[1]),
    }


def _wrap_i32(value: int) -> int:
    return (value + 2**31) % 2**32 - 2**31
