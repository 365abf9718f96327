"""A timestamped record of everything the simulated controller did, for tests and the HIL report.

A controller that runs for hours applies a DRIVE 100 times a second, so its process never holds the
record: with a file, each event is written to it as a JSON line when it happens (the HIL checks
read the file afterwards, every event in it); without one, events are only counted. Only an
in-memory history, for tests of the firmware itself, keeps events in the process.
"""

import json
from collections import Counter
from pathlib import Path
from typing import Any, TextIO


class SimHistory:
    """Events are dicts with t_ns (CLOCK_MONOTONIC, shared by every process on the machine) and kind.

    Kinds: boot, apply (a DRIVE the firmware acted on), reject, stop (outputs zeroed, with reason),
    state, fault (disconnect, reconnect, stall, stall_end, burst, burst_end, reset, trip), stall_seen
    (the simulator's own process went unscheduled from since_ns).
    """

    def __init__(self, events: list[dict[str, Any]] | None = None) -> None:
        self.events: list[dict[str, Any]] = [] if events is None else events
        self.counts: Counter[str] = Counter(event["kind"] for event in self.events)
        self._sink: TextIO | None = None
        self._keep = True

    @classmethod
    def to_file(cls, path: Path) -> "SimHistory":
        """Each event goes to path as it happens; none is kept in memory."""
        history = cls()
        history._sink = path.open("w", encoding="utf-8")
        history._keep = False
        return history

    @classmethod
    def counting(cls) -> "SimHistory":
        """Events are counted and not kept: nobody will read them."""
        history = cls()
        history._keep = False
        return history

    def record(self, kind: str, t_ns: int, **fields: Any) -> None:
        event = {"t_ns": t_ns, "kind": kind, **fields}
        self.counts[kind] += 1
        if self._sink is not None:
            self._sink.write(json.dumps(event) + "\n")
        if self._keep:
            self.events.append(event)

    def of_kind(self, kind: str) -> list[dict[str, Any]]:
        assert self._keep, "this history went to a file: load() it"
        return [event for event in self.events if event["kind"] == kind]

    def close(self) -> None:
        """Flush the file, if there is one; a history that went to a file is complete from then on."""
        if self._sink is not None:
            self._sink.close()
            self._sink = None

    @classmethod
    def load(cls, path: Path) -> "SimHistory":
        events = []
        with path.open(encoding="utf-8") as f:
            for line in f:
                try:
                    events.append(json.loads(line))
                except json.JSONDecodeError:
                    break  # the last line of a controller that was killed mid-write
        return cls(events)
