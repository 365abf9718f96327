"""Fault SPEC parsing and byte-level fault injection for the simulated controller and the HIL harness.

SPEC is comma-separated key=value items, e.g. 'flip=0.01,drop=0.01,disconnect=2+1,reset=5'.
Window keys (T+D: at T seconds for D seconds), reset and trip may repeat.
"""

import difflib
import random
from collections import deque
from dataclasses import dataclass, field

from firmware_bridge.errors import FaultSpecError
from firmware_bridge.protocol import PROTOCOL_VERSION


@dataclass(frozen=True, slots=True)
class Window:
    start_s: float
    duration_s: float

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    def contains(self, t_s: float) -> bool:
        return self.start_s <= t_s < self.end_s


@dataclass(frozen=True)
class FaultSpec:
    flip: float = 0.0  # probability per byte of one flipped bit, both directions
    drop: float = 0.0  # probability per byte of losing it, both directions
    garbage: float = 0.0  # probability per frame of a burst of random bytes after it
    duplicate: float = 0.0  # probability per host frame of its arriving twice
    replay: float = 0.0  # probability per host frame of an earlier one (up to 32 back) arriving again after it
    latency_ms: float = 0.0  # added one-way delay, both directions
    jitter_ms: float = 0.0  # a further random delay per frame, 0..jitter_ms, both directions, order kept
    disconnect: tuple[Window, ...] = ()  # the serial device vanishes, as on a USB unplug
    reset: tuple[float, ...] = ()  # the controller reboots: state, counters and uptime restart
    trip: tuple[float, ...] = ()  # the controller's own protection trips: outputs off, FAILSAFE, DRIVER_FAULT
    version: int = 0  # the controller speaks this protocol version instead (0: the host's)
    stall: tuple[Window, ...] = ()  # the controller stops reading its port
    burst: tuple[Window, ...] = ()  # the line holds every byte, both directions, then releases them at once
    host_stall: tuple[Window, ...] = ()  # the host stops sending, as if hung


_PROBABILITIES = ("flip", "drop", "garbage", "duplicate", "replay")
_WINDOWS = ("disconnect", "stall", "burst", "host_stall")
_DELAYS = ("latency", "jitter")
_INSTANTS = ("reset", "trip")
_KEYS = (*_PROBABILITIES, *_DELAYS, *_INSTANTS, "version", *_WINDOWS)


def parse_fault_spec(spec: str) -> FaultSpec:
    """Raises FaultSpecError with one line naming the bad item."""
    scalars: dict[str, float] = {}
    instants: dict[str, list[float]] = {key: [] for key in _INSTANTS}
    windows: dict[str, list[Window]] = {key: [] for key in _WINDOWS}
    for item in (part.strip() for part in spec.split(",")):
        if not item:
            continue
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep:
            raise FaultSpecError(f"fault item {item!r} is not key=value")
        if key not in _KEYS:
            near = difflib.get_close_matches(key, _KEYS, n=1)
            hint = f"; did you mean {near[0]!r}?" if near else f"; valid keys: {', '.join(_KEYS)}"
            raise FaultSpecError(f"unknown fault key {key!r}{hint}")
        if key in _WINDOWS:
            windows[key].append(_parse_window(key, value))
        elif key in _INSTANTS:
            instants[key].append(_parse_number(key, value, minimum=0.0))
        elif key in scalars:
            raise FaultSpecError(f"fault key {key!r} given twice")
        elif key == "version":
            scalars[key] = _parse_version(value)
        elif key in _DELAYS:
            scalars[key] = _parse_number(key, value, minimum=0.0)
        else:
            probability = _parse_number(key, value, minimum=0.0)
            if probability > 1.0:
                raise FaultSpecError(f"{key}={value}: a probability must be in 0..1")
            scalars[key] = probability
    return FaultSpec(
        flip=scalars.get("flip", 0.0),
        drop=scalars.get("drop", 0.0),
        garbage=scalars.get("garbage", 0.0),
        duplicate=scalars.get("duplicate", 0.0),
        replay=scalars.get("replay", 0.0),
        latency_ms=scalars.get("latency", 0.0),
        jitter_ms=scalars.get("jitter", 0.0),
        disconnect=tuple(windows["disconnect"]),
        reset=tuple(instants["reset"]),
        trip=tuple(instants["trip"]),
        version=int(scalars.get("version", 0)),
        stall=tuple(windows["stall"]),
        burst=tuple(windows["burst"]),
        host_stall=tuple(windows["host_stall"]),
    )


def format_fault_spec(faults: FaultSpec) -> str:
    """The inverse of parse_fault_spec, so the simulator can be handed the same faults."""
    items = [f"{key}={getattr(faults, key)}" for key in _PROBABILITIES if getattr(faults, key)]
    items += [f"{key}={getattr(faults, f'{key}_ms')}" for key in _DELAYS if getattr(faults, f"{key}_ms")]
    items += [f"{key}={t}" for key in _INSTANTS for t in getattr(faults, key)]
    items += [f"version={faults.version}"] if faults.version else []
    for key in _WINDOWS:
        items += [f"{key}={w.start_s}+{w.duration_s}" for w in getattr(faults, key)]
    return ",".join(items)


def _parse_number(key: str, value: str, minimum: float) -> float:
    try:
        number = float(value)
    except ValueError:
        raise FaultSpecError(f"{key}={value}: not a number") from None
    if not number >= minimum or number != number or number == float("inf"):
        raise FaultSpecError(f"{key}={value}: must be a finite number >= {minimum:g}")
    return number


def _parse_version(value: str) -> int:
    if not value.isdigit() or not 1 <= int(value) <= 15 or int(value) == PROTOCOL_VERSION:
        raise FaultSpecError(f"version={value}: a protocol version 1..15 other than {PROTOCOL_VERSION}, the host's")
    return int(value)


def _parse_window(key: str, value: str) -> Window:
    start, plus, duration = value.partition("+")
    if not plus:
        raise FaultSpecError(f"{key}={value}: expected T+D (start and duration in seconds)")
    window = Window(_parse_number(key, start, 0.0), _parse_number(key, duration, 0.0))
    if window.duration_s <= 0:
        raise FaultSpecError(f"{key}={value}: the duration must be positive")
    return window


@dataclass
class ByteCorruptor:
    """One direction of a noisy line: drops bytes, flips bits, inserts garbage after frames, and
    (when duplicate or replay are set) delivers whole frames twice or again later."""

    flip: float
    drop: float
    garbage: float
    rng: random.Random
    duplicate: float = 0.0
    replay: float = 0.0
    counts: dict[str, int] = field(
        default_factory=lambda: {"flipped": 0, "dropped": 0, "garbage_bursts": 0, "duplicated": 0, "replayed": 0}
    )
    _frame: bytearray = field(default_factory=bytearray)
    _recent: deque[bytes] = field(default_factory=lambda: deque(maxlen=32))

    def apply(self, data: bytes) -> bytes:
        if not data or not (self.flip or self.drop or self.garbage or self.duplicate or self.replay):
            return data
        rng = self.rng
        out = bytearray()
        for byte in data:
            if self.drop and rng.random() < self.drop:
                self.counts["dropped"] += 1
                continue
            if self.flip and rng.random() < self.flip:
                byte ^= 1 << rng.randrange(8)
                self.counts["flipped"] += 1
            out.append(byte)
            self._frame.append(byte)
            if byte == 0:
                out += self._after_frame(bytes(self._frame))
                self._frame.clear()
        return bytes(out)

    def _after_frame(self, frame: bytes) -> bytes:
        rng, extra = self.rng, bytearray()
        if self.garbage and rng.random() < self.garbage:
            extra += rng.randbytes(rng.randint(1, 32))
            self.counts["garbage_bursts"] += 1
        if self.duplicate and rng.random() < self.duplicate:
            extra += frame
            self.counts["duplicated"] += 1
        if self.replay and len(self._recent) > 1 and rng.random() < self.replay:
            extra += self._recent[rng.randrange(len(self._recent) - 1)]  # any but the newest
            self.counts["replayed"] += 1
        self._recent.append(frame)
        return bytes(extra)


class DelayLine:
    """Holds bytes for a fixed delay plus, per frame, a random one of up to jitter_ns.

    Order is kept, as on a real line: a frame is never released before the one ahead of it.
    """

    def __init__(self, delay_ns: int, jitter_ns: int = 0, rng: random.Random | None = None) -> None:
        self.delay_ns = delay_ns
        self.jitter_ns = jitter_ns
        self._rng = rng or random.Random(0)
        self._queue: deque[tuple[int, bytes]] = deque()
        self._last_release_ns = 0

    def push(self, now_ns: int, data: bytes) -> None:
        for piece in _frames(data):
            jitter_ns = self._rng.randint(0, self.jitter_ns) if self.jitter_ns else 0
            self._last_release_ns = max(now_ns + self.delay_ns + jitter_ns, self._last_release_ns)
            self._queue.append((self._last_release_ns, piece))

    def pop_ready(self, now_ns: int) -> bytes:
        if not self._queue:
            return b""
        ready = bytearray()
        while self._queue and self._queue[0][0] <= now_ns:
            ready += self._queue.popleft()[1]
        return bytes(ready)

    def clear(self) -> None:
        self._queue.clear()


def _frames(data: bytes) -> list[bytes]:
    """data cut after each 0x00 delimiter; a partial frame at the end is a piece of its own."""
    pieces = []
    start = 0
    while start < len(data):
        stop = data.find(0, start)
        end = len(data) if stop < 0 else stop + 1
        pieces.append(data[start:end])
        start = end
    return pieces
