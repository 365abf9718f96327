"""Frames and a shared clock between the simulated world and navrun, in one shared-memory file.

The world process writes rendered frames; navrun's camera reads the newest. Two slots, each
guarded by its own sequence number, so a reader copying one slot never sees it half written: the
writer marks a slot invalid before writing it and stamps it after, and a reader checks the stamp
again after its copy.

The file also holds the clock both processes read:
- running (the world in real time), it reads CLOCK_MONOTONIC plus an offset that only grows;
- held (`--lockstep`), it reads a fixed time, which only the world moves on.
In lockstep navrun, about to sleep until its next release, asks the world to advance to that time
instead. The world steps its controller and plant through the interval, renders the frames that
fall in it, and holds the clock at the requested time. A world that dies leaves navrun a running
clock. Aligned 8-byte stores are single instructions on x86-64 and AArch64; the generation counter
guards the clock's three fields against a reader between two of them. The world writes them on
every millisecond it lives through, so it can die between two of them, leaving the generation odd
for good: navrun's side, told how to check that the world lives, then takes the clock over rather
than waiting for a write that will never end.

Neither side polls for the other: a request and its answer each also write a byte to a named pipe
beside the file, and the waiting side blocks in select() on it. Polling processes on a loaded
two-core machine take the CPU the renderer needs, and slow everything down many times over.
"""

import contextlib
import mmap
import os
import select
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from runtime.capture.event_format import EVENT_DTYPE

MAGIC = 0x4E41565246524D31  # "NAVRFRM1"
HEADER_BYTES = 4096
DTYPES = {1: np.dtype(np.uint8), 2: np.dtype(np.uint16), 3: np.dtype(np.float32), 4: EVENT_DTYPE}
# A world that does not answer in this long has hung. A slow answer is only waited for: in lockstep
# no world time passes meanwhile, and a run that gave up sooner would go on in real time and
# drive another path (a cold start, a machine that stalls for seconds).
ADVANCE_TIMEOUT_S = 60.0
WORLD_CHECK_S = 0.05  # while waiting for the world, how often to check that it is still alive
WIRE_WAIT_S = 1.0  # in lockstep, the longest wait for bytes the other end has written to come through the pty
TORN_CHECK_NS = 1_000_000  # a clock write unfinished this long: check that its writer still lives


class Field:
    """Indices of the int64 header words."""

    MAGIC = 0
    HEIGHT, WIDTH, CHANNELS, DTYPE = 1, 2, 3, 4
    PUBLISHED = 5  # frames published so far; the newest is in slot (PUBLISHED - 1) % 2
    SLOT_SEQ = (6, 7)  # the frame number a slot holds, -1 while it is written
    SLOT_T = (8, 9)  # the slot's capture time on the shared clock
    CLOCK_GEN = 10  # odd while the clock's fields are written
    CLOCK_HELD, CLOCK_BASE, CLOCK_REAL = 11, 12, 13
    REQUEST_ID, REQUEST_T = 14, 15  # navrun's latest request to advance the clock
    ACK_ID = 16  # the request the world has finished
    FINISHED = 17  # the world's run is over: no more frames will come
    PROGRESS_PPM = 18  # how far along the course, in millionths
    DELIVERY_NS = 19  # how long after its capture time a frame is published (its render time)
    SLOT_ROWS = (20, 21)  # the rows a slot holds: the height for an image, the count for events
    # In lockstep, the controller's pty kept in step: each end's pty number and the bytes it had
    # written on it, navrun's set before each request and the world's before each answer.
    HOST_PTY, HOST_BYTES = 22, 23
    WORLD_PTY, WORLD_BYTES = 24, 25


_WIRE_FIELDS = {"host": (Field.HOST_PTY, Field.HOST_BYTES), "world": (Field.WORLD_PTY, Field.WORLD_BYTES)}


@dataclass(frozen=True)
class FrameShape:
    height: int
    width: int
    channels: int
    dtype: np.dtype

    @property
    def nbytes(self) -> int:
        return self.height * self.width * self.channels * self.dtype.itemsize

    @property
    def dims(self) -> tuple[int, ...]:
        """A slot's array shape. Records (events) are one per row, up to height of them."""
        if self.dtype.names:
            return (self.height,)
        return (self.height, self.width) + ((self.channels,) if self.channels > 1 else ())


class FrameChannel:
    def __init__(
        self, path: Path, create_with: FrameShape | None = None, writer_alive: Callable[[], bool] | None = None
    ) -> None:
        """create_with: the world's side, which makes the file. writer_alive: navrun's side, whether
        the world, which writes the clock, still runs."""
        self._writer_alive = writer_alive
        self._last_read_ns = 0
        if create_with is not None:
            size = HEADER_BYTES + 2 * create_with.nbytes
            with path.open("wb") as f:
                f.truncate(size)
            for pipe in (_pipe(path, "request"), _pipe(path, "answer")):
                pipe.unlink(missing_ok=True)
                os.mkfifo(pipe)
        fd = os.open(path, os.O_RDWR)
        try:
            self._map = mmap.mmap(fd, 0)
        finally:
            os.close(fd)
        self._header = np.frombuffer(self._map, np.int64, HEADER_BYTES // 8)
        if create_with is not None:
            h = self._header
            h[Field.HEIGHT], h[Field.WIDTH], h[Field.CHANNELS] = (
                create_with.height,
                create_with.width,
                create_with.channels,
            )
            h[Field.DTYPE] = next(code for code, dtype in DTYPES.items() if dtype == create_with.dtype)
            h[list(Field.SLOT_SEQ)] = -1
            h[[Field.HOST_PTY, Field.WORLD_PTY]] = -1
            now = time.monotonic_ns()
            h[Field.CLOCK_BASE], h[Field.CLOCK_REAL] = now, now
            h[Field.MAGIC] = MAGIC
        if self._header[Field.MAGIC] != MAGIC:
            raise ValueError(f"{path} is not a navrun frame channel")
        # Read-write, so opening never blocks for want of the other end, and the pipe never reads EOF.
        self._request = os.open(_pipe(path, "request"), os.O_RDWR | os.O_NONBLOCK)
        self._answer = os.open(_pipe(path, "answer"), os.O_RDWR | os.O_NONBLOCK)
        h = self._header
        self.shape = FrameShape(
            int(h[Field.HEIGHT]), int(h[Field.WIDTH]), int(h[Field.CHANNELS]), DTYPES[int(h[Field.DTYPE])]
        )
        self._slots = [
            np.frombuffer(self._map, self.shape.dtype, self.shape.nbytes // self.shape.dtype.itemsize,
                          HEADER_BYTES + i * self.shape.nbytes).reshape(self.shape.dims)
            for i in range(2)
        ]  # fmt: skip

    def close(self) -> None:
        del self._slots, self._header
        self._map.close()
        os.close(self._request)
        os.close(self._answer)

    # -- frames ------------------------------------------------------------------------------------
    def publish(self, pixels: np.ndarray, t_capture_ns: int) -> None:
        """An image of the channel's shape, or up to its height of records (events)."""
        h = self._header
        rows = len(pixels)
        if rows > self.shape.height:
            raise ValueError(f"{rows} rows do not fit a frame channel of {self.shape.height}")
        seq = int(h[Field.PUBLISHED])
        slot = seq % 2
        h[Field.SLOT_SEQ[slot]] = -1
        self._slots[slot][:rows] = pixels
        h[Field.SLOT_ROWS[slot]] = rows
        h[Field.SLOT_T[slot]] = t_capture_ns
        h[Field.SLOT_SEQ[slot]] = seq
        h[Field.PUBLISHED] = seq + 1

    def newest(self, after_seq: int) -> tuple[np.ndarray, int, int] | None:
        """(a copy of the pixels, t_capture_ns, seq) of the newest frame if its seq > after_seq."""
        h = self._header
        while True:
            seq = int(h[Field.PUBLISHED]) - 1
            if seq <= after_seq:
                return None
            slot = seq % 2
            if h[Field.SLOT_SEQ[slot]] != seq:
                continue  # the writer has moved on to this slot again: take the newer frame
            pixels = self._slots[slot][: h[Field.SLOT_ROWS[slot]]].copy()
            t_capture = int(h[Field.SLOT_T[slot]])
            if h[Field.SLOT_SEQ[slot]] == seq:
                return pixels, t_capture, seq

    # -- the run's state ---------------------------------------------------------------------------
    @property
    def finished(self) -> bool:
        return bool(self._header[Field.FINISHED])

    def finish(self) -> None:
        self._header[Field.FINISHED] = 1

    @property
    def progress(self) -> float:
        return int(self._header[Field.PROGRESS_PPM]) / 1e6

    @progress.setter
    def progress(self, fraction: float) -> None:
        self._header[Field.PROGRESS_PPM] = round(min(1.0, max(0.0, fraction)) * 1e6)

    @property
    def delivery_ns(self) -> int:
        return int(self._header[Field.DELIVERY_NS])

    @delivery_ns.setter
    def delivery_ns(self, value: int) -> None:
        self._header[Field.DELIVERY_NS] = value

    # -- the pty, in lockstep ------------------------------------------------------------------------
    def say_written(self, side: str, pty: int, written: int) -> None:
        """side: "host" or "world"; pty: the number of the pty written on (-1: none)."""
        pty_field, bytes_field = _WIRE_FIELDS[side]
        self._header[pty_field], self._header[bytes_field] = pty, written

    def written(self, side: str) -> tuple[int, int]:
        """The pty number and the bytes that side said it had written on it."""
        pty_field, bytes_field = _WIRE_FIELDS[side]
        return int(self._header[pty_field]), int(self._header[bytes_field])

    # -- the clock ---------------------------------------------------------------------------------
    def now_ns(self) -> int:
        h = self._header
        torn_since: int | None = None
        while True:
            generation = int(h[Field.CLOCK_GEN])
            held, base, real = int(h[Field.CLOCK_HELD]), int(h[Field.CLOCK_BASE]), int(h[Field.CLOCK_REAL])
            if generation % 2 == 0 and int(h[Field.CLOCK_GEN]) == generation:
                break
            torn_since = torn_since or time.monotonic_ns()
            if time.monotonic_ns() - torn_since >= TORN_CHECK_NS and self._writer_dead():
                return self._take_over_torn_clock()
        self._last_read_ns = base if held else base + time.monotonic_ns() - real
        return self._last_read_ns

    def _writer_dead(self) -> bool:
        return self._writer_alive is not None and not self._writer_alive()

    def _take_over_torn_clock(self) -> int:
        """The world died in the middle of a clock write: run the clock on from the later of the last
        time read here and the base it was writing (its fields only move forward), never earlier."""
        resumed = max(self._last_read_ns, int(self._header[Field.CLOCK_BASE]))
        self._set_clock(False, resumed)
        self._last_read_ns = resumed
        return resumed

    def _set_clock(self, held: bool, base_ns: int) -> None:
        h = self._header
        # Odd while writing; `| 1` also holds for a generation a dead writer left odd, which a
        # second increment would leave odd for ever.
        h[Field.CLOCK_GEN] = int(h[Field.CLOCK_GEN]) | 1
        h[Field.CLOCK_HELD], h[Field.CLOCK_BASE], h[Field.CLOCK_REAL] = held, base_ns, time.monotonic_ns()
        h[Field.CLOCK_GEN] += 1

    def hold_at(self, t_ns: int) -> None:
        """Stop the clock at t_ns (never earlier than it reads now)."""
        self._set_clock(True, max(t_ns, self.now_ns()))

    def pending_advance(self) -> int | None:
        """The time navrun asked the clock to advance to, if it waits for an answer."""
        h = self._header
        return int(h[Field.REQUEST_T]) if h[Field.REQUEST_ID] != h[Field.ACK_ID] else None

    def acknowledge(self) -> None:
        self._header[Field.ACK_ID] = self._header[Field.REQUEST_ID]
        _signal(self._answer)

    def wait_for_request(self, timeout_s: float) -> None:
        """The world's side: sleep until navrun asks to advance, or timeout_s."""
        _wait(self._request, timeout_s)

    def advance(self, t_ns: int, world_alive: Callable[[], bool], timeout_s: float = ADVANCE_TIMEOUT_S) -> bool:
        """navrun's side: ask the world to skip ahead to t_ns and wait until it has, however long
        it takes. If the world dies, or has hung (no answer in timeout_s), take the clock back,
        running, and return False."""
        h = self._header
        h[Field.REQUEST_T] = t_ns
        request = int(h[Field.REQUEST_ID]) + 1
        h[Field.REQUEST_ID] = request
        _signal(self._request)
        deadline = time.monotonic() + timeout_s
        while h[Field.ACK_ID] != request:
            if time.monotonic() > deadline or not world_alive():
                self._set_clock(False, self.now_ns())
                return False
            _wait(self._answer, WORLD_CHECK_S)
        return True


def _pipe(path: Path, name: str) -> Path:
    return path.with_name(f"{path.name}.{name}")


def _signal(fd: int) -> None:
    # A full pipe holds earlier signals: the reader wakes up all the same.
    with contextlib.suppress(BlockingIOError):
        os.write(fd, b"!")


def _wait(fd: int, timeout_s: float) -> None:
    """Block until fd is readable or timeout_s, then drain it: the header says what happened."""
    if select.select([fd], [], [], max(0.0, timeout_s))[0]:
        with contextlib.suppress(BlockingIOError):
            while os.read(fd, 4096):
                pass


def shape_of(pixels: np.ndarray) -> FrameShape:
    channels = pixels.shape[2] if pixels.ndim == 3 else 1
    return FrameShape(pixels.shape[0], pixels.shape[1], channels, pixels.dtype)


def event_shape(capacity: int) -> FrameShape:
    """A channel for event arrays (runtime/capture/event_format.py) of up to capacity events each."""
    return FrameShape(capacity, 1, 1, EVENT_DTYPE)
