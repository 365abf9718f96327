"""What the vehicle says in STATUSTEXT: its long texts joined from their chunks, and why it refused to
arm or to change mode, in its own words.

A STATUSTEXT carries at most 50 characters. ArduPilot sends a longer text as chunks that share a
nonzero id, numbered by chunk_seq; a chunk shorter than 50 characters ends it. The autopilot queues a
text and sends its COMMAND_ACK at once, so the reason for a refusal can come after the refusal.
"""

import logging
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

log = logging.getLogger("navrun.mavlink")

MS = 1_000_000
CHUNK_CHARS = 50
MAX_CHUNKS = 8  # bounded: a sender that never ends its text cannot grow the buffer
CHUNK_WAIT_NS = 500 * MS  # a text whose last chunk was lost is said as it stands after this
REASON_WAIT_NS = 300 * MS  # a refusal waits this long for the text that says why
HEARD_KEPT = 8  # the latest texts, among which a reason said before its refusal is looked for


@dataclass(frozen=True, slots=True)
class StatusText:
    severity: int
    text: str


class ChunkJoiner:
    """One text from the chunks of it, in the order they come; a chunk lost is marked, never waited on."""

    def __init__(self) -> None:
        self._id = 0
        self._severity = 0
        self._chunks: list[str] = []
        self._next_seq = 0
        self._started_ns = 0

    def feed(self, severity: int, text: str, text_id: int, chunk_seq: int, now_ns: int) -> list[StatusText]:
        """The texts that this chunk completes: none, one, or an unfinished one and this one."""
        text = text.rstrip("\x00")
        done: list[StatusText] = []
        if self._chunks and (text_id != self._id or chunk_seq != self._next_seq):
            done += self.flush()
        if text_id == 0:
            return [*done, StatusText(severity, text.strip())]
        if not self._chunks:
            if chunk_seq != 0:
                text = "…" + text  # its start was lost
            self._id, self._severity, self._started_ns = text_id, severity, now_ns
        self._chunks.append(text)
        self._next_seq = chunk_seq + 1
        if len(text) < CHUNK_CHARS or len(self._chunks) >= MAX_CHUNKS:
            done += self.flush()
        return done

    def stale(self, now_ns: int) -> list[StatusText]:
        """An unfinished text, once its next chunk is CHUNK_WAIT_NS late."""
        if self._chunks and now_ns - self._started_ns >= CHUNK_WAIT_NS:
            return self.flush()
        return []

    def flush(self) -> list[StatusText]:
        if not self._chunks:
            return []
        joined = "".join(self._chunks)
        complete = len(self._chunks[-1]) < CHUNK_CHARS
        self._chunks = []
        return [StatusText(self._severity, (joined if complete else joined + "…").strip())]


def says_why_arming_failed(text: str) -> bool:
    return text.startswith(("Arm", "PreArm"))


def says_why_mode_failed(text: str) -> bool:
    return "mode" in text.lower()


@dataclass(slots=True)
class _Pending:
    line: str  # the refusal without its reason
    explains: Callable[[str], bool]
    since_ns: int


class Refusals:
    """Why the vehicle refused, one line per refusal: the result of its COMMAND_ACK and the text that
    explains it, heard just before the ack or within REASON_WAIT_NS after. Each line is logged once
    per arming, as the failing checks can alternate from one attempt to the next."""

    def __init__(self) -> None:
        self.latest = ""
        self._said: set[str] = set()
        self._heard: deque[tuple[str, int]] = deque(maxlen=HEARD_KEPT)  # (text, when), for a reason said first
        self._pending: _Pending | None = None

    def clear(self) -> None:
        """A new arming: each reason may be said again."""
        self.latest = ""
        self._said.clear()
        self._pending = None

    def note(self, line: str) -> None:
        if line not in self._said:
            self._said.add(line)
            log.warning("%s", line)
        self.latest = line

    def withdraw(self, line: str) -> None:
        """A reason that no longer holds (the guard spoke up) may be said again when it does."""
        self._said.discard(line)

    def refused(self, line: str, explains: Callable[[str], bool], now_ns: int) -> None:
        """The vehicle refused (line: what and its result). Said with the reason once it is known."""
        self._settle(now_ns)
        for text, heard_ns in reversed(self._heard):
            if now_ns - heard_ns <= REASON_WAIT_NS and explains(text):
                self.note(f"{line}: {text}")
                return
        self._pending = _Pending(line, explains, now_ns)

    def heard(self, text: str, now_ns: int) -> None:
        self._heard.append((text, now_ns))
        pending = self._pending
        if pending is not None and pending.explains(text):
            self._pending = None
            self.note(f"{pending.line}: {text}")

    def expire(self, now_ns: int) -> None:
        """A refusal whose reason has not come within REASON_WAIT_NS is said without it."""
        self._settle(now_ns)

    def _settle(self, now_ns: int) -> None:
        pending = self._pending
        if pending is not None and now_ns - pending.since_ns > REASON_WAIT_NS:
            self._pending = None
            self.note(pending.line)
