"""A timestamped record of everything the simulated controller did, for tests and the HIL report."""

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass
class SimHistory:
    """Events are dicts with t_ns (CLOCK_MONOTONIC, shared by every process on the machine) and kind.

    Kinds: boot, apply (a DRIVE the firmware acted on), stop (outputs zeroed, with reason), state,
    fault (disconnect, reconnect, stall, stall_end, burst, burst_end, reset).
    """

    events: list[dict[str, Any]] = field(default_factory=list)

    def record(self, kind: str, t_ns: int, **fields: Any) -> None:
        self.events.append({"t_ns": t_ns, "kind": kind, **fields})

    def of_kind(self, kind: str) -> list[dict[str, Any]]:
        return [event for event in self.events if event["kind"] == kind]

    def save(self, path: Path) -> None:
        path.write_text(json.dumps({"events": self.events}), encoding="utf-8")

    @classmethod
    def load(cls, path: Path) -> "SimHistory":
        return cls(json.loads(path.read_text(encoding="utf-8"))["events"])
