"""The navrun serial protocol (docs/protocol.md): messages, framing, and a streaming decoder.

Pure bytes in, bytes out: no I/O and no clock, so the controller firmware can be checked against it.
A frame on the wire is COBS(header | payload | crc16) followed by 0x00, where
header = version/flags, message id, sequence number, and the CRC also covers a per-message schema
byte that is never sent, so two ends that disagree on a layout reject each other's frames.
"""

import struct
from dataclasses import dataclass, fields
from enum import IntEnum
from typing import ClassVar

from firmware_bridge.cobs import cobs_decode, cobs_encode
from firmware_bridge.crc import crc16_ccitt_false
from firmware_bridge.errors import FramingError

PROTOCOL_VERSION = 3  # 3 added DRIVE.lateral_mm_s and TELEMETRY.lateral_mm_s, for a holonomic base
HEADER = struct.Struct("<BBB")
CRC = struct.Struct("<H")
DELIMITER = 0x00

# Limits of the DRIVE fields, enforced by the controller; the host clips to them before sending.
MAX_TTL_MS = 200
MAX_STEER_CDEG = 18000
MAX_SPEED_MM_S = 10000
# TELEMETRY.last_seq_age_ms before the controller has accepted any host frame; real ages saturate below it.
NO_AGE = 0xFFFF


class ControllerState(IntEnum):
    DISARMED = 0
    ARMING = 1
    ARMED = 2
    FAILSAFE = 3


class StopReason(IntEnum):
    """Why the controller is not driving; NONE while ARMED."""

    NONE = 0
    POWER_ON = 1
    WATCHDOG = 2
    TTL_EXPIRED = 3
    ESTOP = 4
    DISARM = 5
    DRIVER_FAULT = 6  # the controller's own protection: over-current, a motor driver fault, low voltage
    # Never on navrun's wire: an autopilot's controller (firmware_bridge.mavlink) taken out of navrun's
    # hands by somebody else, switched to another mode by the RC transmitter or a ground station.
    OVERRIDDEN = 7


class EventCode(IntEnum):
    BOOT = 1
    STATE_CHANGED = 2
    COMMAND_REJECTED = 3


class RejectReason(IntEnum):
    NOT_ARMED = 1
    OUT_OF_RANGE = 2
    STALE_SEQUENCE = 3
    LATE = 4  # a DRIVE that arrived at or after its expiry


class EstopReason(IntEnum):
    UNSPECIFIED = 0
    SUPERVISOR = 1
    SHUTDOWN = 2


@dataclass(frozen=True, slots=True)
class Drive:
    """Host to controller: a setpoint acted on until the earliest of expires_ms (the controller's
    uptime clock, as the host estimates it), ttl_ms after it arrives, and the 200 ms watchdog.
    lateral_mm_s is a holonomic base's sideways speed, positive to the left; a base that cannot
    strafe refuses any other value than 0."""

    MSG_ID: ClassVar[int] = 0x01
    FORMAT: ClassVar[str] = "<hhHIh"
    steer_cdeg: int
    speed_mm_s: int
    ttl_ms: int
    expires_ms: int
    lateral_mm_s: int = 0


@dataclass(frozen=True, slots=True)
class Arm:
    """Host to controller: leave DISARMED or FAILSAFE; driving starts after 0.5 s of valid DRIVE stream."""

    MSG_ID: ClassVar[int] = 0x02
    FORMAT: ClassVar[str] = "<"


@dataclass(frozen=True, slots=True)
class Disarm:
    MSG_ID: ClassVar[int] = 0x03
    FORMAT: ClassVar[str] = "<"


@dataclass(frozen=True, slots=True)
class Estop:
    """Host to controller: stop now and latch FAILSAFE until the next ARM."""

    MSG_ID: ClassVar[int] = 0x04
    FORMAT: ClassVar[str] = "<B"
    reason: int


@dataclass(frozen=True, slots=True)
class Telemetry:
    """Controller to host at 50 Hz. Counters are free-running u16 that wrap."""

    MSG_ID: ClassVar[int] = 0x81
    FORMAT: ClassVar[str] = "<BBBHHHHHhhiiIh"
    state: int
    reason: int
    last_seq: int
    last_seq_age_ms: int  # how long ago last_seq arrived, for the host's clock estimate; NO_AGE before any
    crc_errors: int
    seq_gaps: int
    rejected: int
    late_rejected: int
    steer_cdeg: int
    speed_mm_s: int
    enc_left: int
    enc_right: int
    uptime_ms: int
    lateral_mm_s: int = 0  # a holonomic base's measured sideways speed; 0 for one that cannot strafe


@dataclass(frozen=True, slots=True)
class Event:
    """Controller to host, sent once when something changes: boot, state change, rejected command."""

    MSG_ID: ClassVar[int] = 0x82
    FORMAT: ClassVar[str] = "<BBHI"
    code: int
    state: int
    detail: int
    uptime_ms: int


Message = Drive | Arm | Disarm | Estop | Telemetry | Event
MESSAGE_TYPES: tuple[type[Message], ...] = (Drive, Arm, Disarm, Estop, Telemetry, Event)


def schema_definition(cls: type[Message]) -> str:
    """The text the schema byte is derived from, e.g. 'DRIVE <hhH steer_cdeg ttl_ms ...'."""
    names = " ".join(f.name for f in fields(cls))
    return f"{cls.__name__.upper()} {cls.FORMAT} {names}".rstrip()


def schema_byte(cls: type[Message]) -> int:
    crc = crc16_ccitt_false(schema_definition(cls).encode("ascii"))
    return (crc ^ (crc >> 8)) & 0xFF


@dataclass(frozen=True, slots=True)
class _Layout:
    cls: type[Message]
    payload: struct.Struct
    schema: bytes
    field_names: tuple[str, ...]


_LAYOUTS: dict[int, _Layout] = {
    cls.MSG_ID: _Layout(cls, struct.Struct(cls.FORMAT), bytes([schema_byte(cls)]), tuple(f.name for f in fields(cls)))
    for cls in MESSAGE_TYPES
}
_LAYOUT_BY_TYPE: dict[type[Message], _Layout] = {layout.cls: layout for layout in _LAYOUTS.values()}

MAX_BODY = HEADER.size + max(layout.payload.size for layout in _LAYOUTS.values()) + CRC.size
# COBS adds one byte per 254; frames here are short, so one overhead byte suffices.
MAX_ENCODED_FRAME = MAX_BODY + 1


@dataclass(frozen=True, slots=True)
class Packet:
    seq: int
    message: Message


def encode_frame(message: Message, seq: int, version: int = PROTOCOL_VERSION) -> bytes:
    """The bytes to put on the wire for one message, trailing 0x00 included. Another version is
    for simulating a controller that speaks it (a host must refuse to arm with it)."""
    layout = _LAYOUT_BY_TYPE[type(message)]
    try:
        body = HEADER.pack(version << 4, layout.cls.MSG_ID, seq) + layout.payload.pack(
            *[getattr(message, name) for name in layout.field_names]
        )
    except struct.error as exc:
        raise FramingError(f"{type(message).__name__} field out of its wire range: {exc}") from exc
    crc = crc16_ccitt_false(layout.schema, crc16_ccitt_false(body))
    return cobs_encode(body + CRC.pack(crc)) + b"\x00"


# Why a frame was discarded; each is one counter in DecodeStats.
COBS, SHORT, VERSION, FLAGS, UNKNOWN_ID, LENGTH, BAD_CRC = (
    "cobs_errors",
    "short_frames",
    "bad_version",
    "unknown_flags",
    "unknown_ids",
    "bad_lengths",
    "crc_errors",
)


def _parse(encoded: bytes) -> Packet | str:
    try:
        body = cobs_decode(encoded)
    except FramingError:
        return COBS
    if len(body) < HEADER.size + CRC.size:
        return SHORT
    ver_flags, msg_id, seq = HEADER.unpack_from(body)
    if ver_flags >> 4 != PROTOCOL_VERSION:
        return VERSION
    if ver_flags & 0x0F:
        return FLAGS
    layout = _LAYOUTS.get(msg_id)
    if layout is None:
        return UNKNOWN_ID
    if len(body) != HEADER.size + layout.payload.size + CRC.size:
        return LENGTH
    covered = memoryview(body)[:-2]
    if crc16_ccitt_false(layout.schema, crc16_ccitt_false(covered)) != CRC.unpack_from(body, len(body) - 2)[0]:
        return BAD_CRC
    return Packet(seq, layout.cls(*layout.payload.unpack_from(body, HEADER.size)))


def decode_frame(encoded: bytes) -> Packet:
    """Decode one frame without its delimiter; raises FramingError saying why it was rejected."""
    result = _parse(encoded)
    if isinstance(result, str):
        raise FramingError(f"frame rejected: {result.replace('_', ' ')}")
    return result


@dataclass(slots=True)
class DecodeStats:
    frames: int = 0
    cobs_errors: int = 0
    short_frames: int = 0
    bad_version: int = 0
    unknown_flags: int = 0
    unknown_ids: int = 0
    bad_lengths: int = 0
    crc_errors: int = 0
    oversize: int = 0
    foreign_version: int = 0  # the version of the last frame discarded for its version, 0 if none

    @property
    def discarded(self) -> int:
        return (
            self.cobs_errors
            + self.short_frames
            + self.bad_version
            + self.unknown_flags
            + self.unknown_ids
            + self.bad_lengths
            + self.crc_errors
            + self.oversize
        )


class StreamDecoder:
    """Bytes in, packets out. Resynchronises on the next 0x00 after any garbage; holds at most one frame."""

    def __init__(self, max_frame: int = MAX_ENCODED_FRAME) -> None:
        self._max_frame = max_frame
        self._buf = bytearray()
        self._overflowed = False
        self.stats = DecodeStats()

    @property
    def buffered(self) -> int:
        return len(self._buf)

    def reset(self) -> None:
        """Forget a partial frame (after a reconnect); the counters stay."""
        self._buf.clear()
        self._overflowed = False

    def feed(self, data: bytes | bytearray) -> list[Packet]:
        packets: list[Packet] = []
        start = 0
        end = len(data)
        while start < end:
            stop = data.find(DELIMITER, start)
            piece_end = end if stop < 0 else stop
            if not self._overflowed:
                if len(self._buf) + piece_end - start > self._max_frame:
                    self._overflowed = True
                    self._buf.clear()
                else:
                    self._buf += data[start:piece_end]
            if stop < 0:
                break
            if self._overflowed:
                self.stats.oversize += 1
                self._overflowed = False
            elif self._buf:
                frame = bytes(self._buf)
                self._buf.clear()
                result = _parse(frame)
                if isinstance(result, str):
                    setattr(self.stats, result, getattr(self.stats, result) + 1)
                    if result == VERSION:  # the peer may speak another protocol version: say which
                        self.stats.foreign_version = cobs_decode(frame)[0] >> 4
                else:
                    self.stats.frames += 1
                    packets.append(result)
            start = stop + 1
        return packets
