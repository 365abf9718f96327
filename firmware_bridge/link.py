"""MotorLink: the host end of the serial link to the motor controller (docs/protocol.md).

Built for a control loop: send() is bounded by the write timeout, poll() never blocks, a port that
stops draining has its stale commands flushed rather than queued, and a vanished device is reopened
with backoff from inside send()/poll(), so the process never needs a restart. Every DRIVE carries an
expiry on the controller's clock, estimated from telemetry (clock_sync.py): until there is an
estimate, send() sends nothing.
"""

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from types import TracebackType
from typing import Any

import serial

from firmware_bridge.clock_sync import ClockSync, SyncSample
from firmware_bridge.errors import LinkError, LinkTimeout
from firmware_bridge.port_io import PortIO
from firmware_bridge.port_keeper import PortKeeper
from firmware_bridge.protocol import (
    MAX_TTL_MS,
    NO_AGE,
    PROTOCOL_VERSION,
    Arm,
    ControllerState,
    DecodeStats,
    Disarm,
    Drive,
    Estop,
    EstopReason,
    Event,
    Message,
    Packet,
    StopReason,
    StreamDecoder,
    Telemetry,
    encode_frame,
)
from profiles.schema import Profile

MS = 1_000_000
LATE_MEMORY_NS = 1_000_000_000  # how long a late refusal stays the news in late_cause()
_NOT_DRIVING = (ControllerState.DISARMED, ControllerState.FAILSAFE)
_STATES = frozenset(ControllerState)
_REASONS = frozenset(StopReason) - {StopReason.OVERRIDDEN}  # what navrun's own controllers may report


@dataclass(frozen=True, slots=True)
class DriveCommand:
    """Steering in degrees (REP 103: positive turns left), speed in m/s, lifetime at the controller
    in ms, and a holonomic base's sideways speed in m/s, positive to the left."""

    steer_deg: float
    speed_mps: float
    ttl_ms: int
    lateral_mps: float = 0.0


def within_limits(command: DriveCommand, config: "LinkConfig") -> DriveCommand:
    """The command clipped to the link's limits: steering, speeds, and a ttl of 1 to MAX_TTL_MS."""
    steer, speed = config.max_steer_deg, config.max_speed_mps
    return DriveCommand(
        min(steer, max(-steer, command.steer_deg)),
        min(speed, max(-speed, command.speed_mps)),
        min(MAX_TTL_MS, max(1, command.ttl_ms)),
        min(speed, max(-speed, command.lateral_mps)),
    )


@dataclass(frozen=True)
class LinkConfig:
    url: str
    baud: int = 115200
    telemetry_timeout_ms: int = 300
    write_timeout_ms: float = 2.0
    ack_timeout_ms: int = 100
    reconnect_min_ms: int = 50
    reconnect_max_ms: int = 1000
    arm_retry_ms: int = 100  # resend ARM if telemetry shows no progress after this long
    # Bound on how far the controller's clock rate may differ from the host's: a crystal is within
    # 50 ppm; an uncalibrated RC oscillator can be 1 % (10000 ppm) out and needs a larger bound.
    clock_drift_ppm: float = 1000.0
    max_steer_deg: float = 180.0
    max_speed_mps: float = 10.0
    mavlink_system_id: int = 245
    mavlink_component_id: int = 191
    mavlink_min_ttl_ms: int = 150

    @classmethod
    def from_profile(cls, profile: Profile, url: str | None = None) -> "LinkConfig":
        link = profile.link
        return cls(
            url=url or link.url,
            baud=link.baud,
            telemetry_timeout_ms=link.telemetry_timeout_ms,
            write_timeout_ms=link.write_timeout_ms,
            ack_timeout_ms=link.ack_timeout_ms,
            reconnect_min_ms=link.reconnect_min_ms,
            reconnect_max_ms=link.reconnect_max_ms,
            max_steer_deg=profile.actuation.max_steer_deg,
            max_speed_mps=profile.actuation.max_speed_mps,
            mavlink_system_id=link.mavlink_system_id,
            mavlink_component_id=link.mavlink_component_id,
            mavlink_min_ttl_ms=link.mavlink_min_ttl_ms,
        )


@dataclass(frozen=True)
class Wire:
    """The current port's tty and its byte counts since it was opened."""

    tty: str
    written: int
    arrived: int  # read, and waiting to be read in the tty's queue


@dataclass(slots=True)
class LinkStats:
    commands_sent: int = 0
    commands_clipped: int = 0
    frames_sent: int = 0
    bytes_written: int = 0
    write_timeouts: int = 0
    stale_flushes: int = 0
    unsynced_commands: int = 0  # DRIVEs not sent because there was no estimate of the controller's clock
    telemetry_received: int = 0
    events_received: int = 0
    telemetry_seq_gaps: int = 0
    invalid_states: int = 0
    open_failures: int = 0
    disconnects: int = 0
    reconnects: int = 0
    controller_resets: int = 0
    arm_requests: int = 0
    estops_sent: int = 0
    # Accumulated from the controller's wrapping u16 counters in telemetry.
    controller_crc_errors: int = 0
    controller_seq_gaps: int = 0
    controller_rejected: int = 0
    controller_late_rejected: int = 0


class MotorLink:
    def __init__(
        self,
        config: LinkConfig,
        clock: Callable[[], int] = time.monotonic_ns,
        opener: Callable[..., Any] = serial.serial_for_url,
        on_telemetry: Callable[[Telemetry, int], None] | None = None,
    ) -> None:
        """on_telemetry: called with every TELEMETRY accepted and the time it was read, in order,
        including those a poll() found several of; poll() itself returns only the newest."""
        self.config = config
        self._on_telemetry = on_telemetry
        self.stats = LinkStats()
        self._clock = clock
        self._opener = opener
        self._ports = PortKeeper(
            self._open_port,
            self._on_port_opened,
            self.stats,
            config.url,
            config.reconnect_min_ms,
            config.reconnect_max_ms,
        )
        self._decoder = StreamDecoder()
        self._seq = 0
        self._sent_ns = [0] * 256
        self._acked_seq: int | None = None
        self._flush_hold_until_ns = 0
        self._keeps_output = False  # keep_output()
        self._rx_seq: int | None = None
        self._uptime_ms: int | None = None
        self._counters: tuple[int, int, int, int] | None = None
        self._sync = ClockSync(config.clock_drift_ppm)
        self._late_seen_ns: int | None = None
        self._last_ttl_ms = 0
        self._telemetry: Telemetry | None = None
        self._telemetry_ns: int | None = None
        self._handshake = False
        self._arm_sent_ns = 0

    # -- lifetime ------------------------------------------------------------------------------------
    def open(self) -> "MotorLink":
        """The first connection must succeed; later losses are retried from send() and poll()."""
        if not self._ports.open(self._clock()):
            raise LinkError(f"cannot open serial port {self.config.url!r}: {self._ports.last_error}")
        return self

    def close(self) -> None:
        self._ports.close()

    def __enter__(self) -> "MotorLink":
        return self.open()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # -- state ---------------------------------------------------------------------------------------
    @property
    def connected(self) -> bool:
        return self._ports.port is not None

    @property
    def healthy(self) -> bool:
        """Connected, and telemetry arrived within telemetry_timeout_ms."""
        return (
            self._ports.port is not None
            and self._telemetry_ns is not None
            and self._clock() - self._telemetry_ns <= self.config.telemetry_timeout_ms * MS
        )

    @property
    def telemetry(self) -> Telemetry | None:
        return self._telemetry

    @property
    def controller_state(self) -> ControllerState | None:
        return None if self._telemetry is None else ControllerState(self._telemetry.state)

    @property
    def last_sent_seq(self) -> int:
        """Sequence number of the newest frame handed to the port."""
        return (self._seq - 1) & 0xFF

    @property
    def last_sent_ns(self) -> int:
        """When the newest frame was handed to the port: stamped just before the write."""
        return self._sent_ns[self.last_sent_seq]

    @property
    def synced(self) -> bool:
        """There is an estimate of the controller's clock, so DRIVEs can carry an expiry."""
        return self._sync.synced

    @property
    def clock_sync(self) -> ClockSync:
        return self._sync

    @property
    def arming(self) -> bool:
        return self._handshake

    @property
    def needs_arm(self) -> bool:
        """The controller answers but will not drive until someone calls arm()."""
        return self.healthy and not self._handshake and self.controller_state in _NOT_DRIVING

    @property
    def decode_stats(self) -> DecodeStats:
        return self._decoder.stats

    @property
    def wire(self) -> Wire | None:
        """The port's byte counts, for a lockstep world that keeps the pty in step; None: no port."""
        port = self._ports.port
        if port is None:
            return None
        try:
            return Wire(port.tty_name, port.bytes_written, port.arrived())
        except OSError:  # the device is gone: the next poll finds it so
            return None

    @property
    def crc_errors(self) -> int:
        """CRC failures on both ends: frames this host discarded plus those the controller reported."""
        return self._decoder.stats.crc_errors + self.stats.controller_crc_errors

    def late_cause(self) -> str:
        """One line on why the controller has lately refused DRIVEs as late, or '' if it has not."""
        if self._late_seen_ns is None or self._clock() - self._late_seen_ns > LATE_MEMORY_NS:
            return ""
        if not self._sync.synced:
            return "the controller refuses commands as late, and there is no estimate of its clock"
        one_way = self._sync.round_trip_ms / 2
        if one_way >= self._last_ttl_ms:
            return f"link latency ~{one_way:.0f} ms exceeds ttl {self._last_ttl_ms} ms"
        return (
            f"link delay varies: commands arrive after their expiry "
            f"(best latency ~{one_way:.0f} ms, ttl {self._last_ttl_ms} ms)"
        )

    def vehicle_section(self) -> None:
        """An autopilot's link reports its vehicle here; navrun's own controller is all in its telemetry."""
        return None

    def counters(self) -> dict[str, int]:
        return {
            **asdict(self.stats),
            **{f"rx_{k}": v for k, v in asdict(self._decoder.stats).items()},
            "crc_errors": self.crc_errors,
        }

    def wait_for_controller(self, timeout_s: float = 1.0, sleep: Callable[[float], None] = time.sleep) -> Telemetry:
        """Block until the first telemetry, for start-up only; raises LinkTimeout naming likely causes.
        sleep: how to wait between polls; a lockstep world's, which lives through the time."""
        deadline = time.monotonic() + timeout_s
        while True:
            self.poll()
            if self.healthy and self._telemetry is not None:
                return self._telemetry
            if time.monotonic() > deadline:
                foreign = self._decoder.stats.foreign_version
                if foreign:
                    raise LinkError(
                        f"the controller on {self.config.url!r} speaks protocol v{foreign} and this navrun "
                        f"speaks v{PROTOCOL_VERSION}: they never arm together; update the firmware (docs/protocol.md)"
                    )
                raise LinkTimeout(
                    f"no telemetry from a controller on {self.config.url!r} within {timeout_s:g} s "
                    f"(wrong port, baud {self.config.baud}, or firmware not speaking protocol v{PROTOCOL_VERSION}?)"
                )
            sleep(0.002)

    # -- commands ------------------------------------------------------------------------------------
    def send(self, command: DriveCommand) -> DriveCommand | None:
        """Clip, quantise and send one DRIVE that expires ttl_ms from now on the controller's clock.
        Returns what went on the wire, or None if nothing did (no clock estimate yet, or no port)."""
        self._ports.check_not_closed()
        if not self._sync.synced:
            self.stats.unsynced_commands += 1
            return None
        limited = within_limits(command, self.config)
        self.stats.commands_clipped += limited != command
        steer, speed, ttl, lateral = limited.steer_deg, limited.speed_mps, limited.ttl_ms, limited.lateral_mps
        # Rounded down to the controller's millisecond, so quantisation never makes it later.
        expires_ms = int(self._sync.controller_ns(self._clock()) // MS + ttl) & 0xFFFFFFFF
        drive = Drive(round(steer * 100), round(speed * 1000), ttl, expires_ms, round(lateral * 1000))
        self._last_ttl_ms = ttl
        if not self._write(drive):
            return None
        self.stats.commands_sent += 1
        return DriveCommand(drive.steer_cdeg / 100, drive.speed_mm_s / 1000, drive.ttl_ms, drive.lateral_mm_s / 1000)

    def arm(self) -> None:
        """Start the arm handshake: ARM now, resent until telemetry shows ARMED.

        The caller must keep streaming DRIVE: the controller drives only after 0.5 s of valid stream.
        """
        self._handshake = True
        self._send_arm(self._clock())

    def safe_stop(self, reason: EstopReason = EstopReason.SUPERVISOR) -> bool:
        """ESTOP: the controller zeroes its outputs and latches FAILSAFE until the next arm()."""
        self._handshake = False
        sent = self._write(Estop(reason))
        self.stats.estops_sent += sent
        return sent

    def disarm(self) -> bool:
        self._handshake = False
        return self._write(Disarm())

    def _send_arm(self, now_ns: int) -> None:
        self._arm_sent_ns = now_ns
        self.stats.arm_requests += 1
        self._write(Arm())

    # -- receiving -----------------------------------------------------------------------------------
    def poll(self) -> Telemetry | None:
        """Read what has arrived without blocking; returns the newest telemetry in it, if any."""
        now = self._clock()
        if not self._ports.ensure(now):
            return None
        try:
            data = self._ports.port.read_available()
        except (serial.SerialException, OSError):
            self._lose_port(now)
            return None
        now = self._clock()  # after the read: telemetry is never stamped earlier than it arrived
        latest = None
        for packet in self._decoder.feed(data):
            telemetry = self._on_packet(packet, now)
            latest = telemetry or latest
        if (
            self._handshake
            and self.controller_state in (None, *_NOT_DRIVING)
            and now - self._arm_sent_ns >= self.config.arm_retry_ms * MS
        ):
            self._send_arm(now)
        return latest

    def _on_packet(self, packet: Packet, now_ns: int) -> Telemetry | None:
        message = packet.message
        if not isinstance(message, Telemetry | Event):
            return None  # host-to-controller messages, e.g. our own on loop://
        if message.state not in _STATES or (isinstance(message, Telemetry) and message.reason not in _REASONS):
            self.stats.invalid_states += 1  # a well-formed frame from firmware newer than this host
            return None
        if self._note_uptime(message.uptime_ms):
            self._rx_seq = None  # its sequence counter restarted with it
        if self._rx_seq is not None:
            ahead = (packet.seq - self._rx_seq) & 0xFF
            if 1 < ahead < 128:
                self.stats.telemetry_seq_gaps += ahead - 1
        self._rx_seq = packet.seq
        if isinstance(message, Event):
            self.stats.events_received += 1
            return None
        self.stats.telemetry_received += 1
        self._accumulate_counters(message, now_ns)
        self._telemetry = message
        self._telemetry_ns = now_ns
        self._acked_seq = message.last_seq
        self._sample_clock(message, now_ns)
        if self._on_telemetry is not None:
            self._on_telemetry(message, now_ns)
        if message.state == ControllerState.ARMED:
            # Handshake done. If the controller trips later, re-arming is the caller's decision.
            self._handshake = False
        return message

    def _sample_clock(self, t: Telemetry, now_ns: int) -> None:
        """A round trip for the clock estimate, if the acknowledged frame is one this link sent lately."""
        sent_ns = self._sent_ns[t.last_seq]
        recent = (self._seq - 1 - t.last_seq) & 0xFF < 128  # seq wraps: an older one is ambiguous
        if t.last_seq_age_ms != NO_AGE and sent_ns and recent:
            self._sync.add(SyncSample(sent_ns, now_ns, t.uptime_ms, t.last_seq_age_ms))

    def _note_uptime(self, uptime_ms: int) -> bool:
        """True when uptime fell: the controller rebooted (a fall of over 2**31 is the u32 wrap)."""
        rebooted = self._uptime_ms is not None and 0 < self._uptime_ms - uptime_ms < 2**31
        if rebooted:
            self.stats.controller_resets += 1
            self._counters = None
            self._acked_seq = None
            self._handshake = False
            self._telemetry = None
            self._telemetry_ns = None
            self._sync.reset()  # a new clock, from zero
        self._uptime_ms = uptime_ms
        return rebooted

    def _accumulate_counters(self, t: Telemetry, now_ns: int) -> None:
        now = (t.crc_errors, t.seq_gaps, t.rejected, t.late_rejected)
        before = self._counters or (0, 0, 0, 0)
        crc, gaps, rejected, late = ((a - b) & 0xFFFF for a, b in zip(now, before, strict=True))
        self.stats.controller_crc_errors += crc
        self.stats.controller_seq_gaps += gaps
        self.stats.controller_rejected += rejected
        self.stats.controller_late_rejected += late
        if late:
            self._late_seen_ns = now_ns
        self._counters = now

    # -- the port ------------------------------------------------------------------------------------
    def _write(self, message: Message) -> bool:
        now = self._clock()
        if not self._ports.ensure(now):
            return False
        self._flush_if_stale(now)
        if self._ports.port is None:  # the flush found the device gone
            return False
        # The leading 0x00 ends any partial frame that an aborted write left on the wire.
        frame = b"\x00" + encode_frame(message, self._seq)
        # Stamped last thing before the write, so the frame cannot reach the far end before its stamp.
        self._sent_ns[self._seq] = self._clock()
        self._seq = (self._seq + 1) & 0xFF
        try:
            self._ports.port.write(frame)
        except serial.SerialTimeoutException:
            self.stats.write_timeouts += 1
            self._flush_output()
            return False
        except (serial.SerialException, OSError):
            self._lose_port(now)
            return False
        self.stats.frames_sent += 1
        self.stats.bytes_written += len(frame)
        return True

    def _flush_if_stale(self, now_ns: int) -> None:
        """Commands the controller has not acknowledged within ack_timeout are dropped, not queued."""
        if self._acked_seq is None or now_ns < self._flush_hold_until_ns:
            return
        oldest = (self._acked_seq + 1) & 0xFF
        in_flight = (self._seq - oldest) & 0xFF
        if 0 < in_flight < 128 and now_ns - self._sent_ns[oldest] > self.config.ack_timeout_ms * MS:
            self._flush_output()
            self._flush_hold_until_ns = now_ns + self.config.ack_timeout_ms * MS

    def keep_output(self) -> None:
        """Never discard what was written: for a lockstep world, which reads all of it before its
        time goes on, and counts the bytes to know that it has. A discarded byte would make every
        later count fall short, and each advance wait out its limit."""
        self._keeps_output = True

    def _flush_output(self) -> None:
        if self._keeps_output:
            return
        self.stats.stale_flushes += 1
        try:
            self._ports.port.discard_output()
        except (serial.SerialException, OSError):
            self._lose_port(self._clock())

    def _open_port(self) -> PortIO:
        c = self.config
        port = self._opener(c.url, baudrate=c.baud, timeout=0, write_timeout=c.write_timeout_ms / 1000)
        port.reset_input_buffer()  # telemetry from before this connection is stale
        return PortIO(port, c.write_timeout_ms / 1000)

    def _on_port_opened(self) -> None:
        self._decoder.reset()
        self._acked_seq = None
        self._rx_seq = None
        self._sync.reset()  # the device behind the port may be another one now

    def _lose_port(self, now_ns: int) -> None:
        self._ports.lose(now_ns)
        self._handshake = False
