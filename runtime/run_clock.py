"""The clock a run lives on: real time, or a lockstep world's, which passes only when navrun sleeps."""

import time
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class RunClock:
    now_ns: Callable[[], int]
    sleep: Callable[[float], None]
    # What time within a tick is measured on, if not now_ns: a lockstep world's clock stands still
    # while navrun computes, and the tick's latencies are still real.
    tick_clock: Callable[[], int] | None = None

    @property
    def lockstep(self) -> bool:
        """The world's time passes only when navrun sleeps: its clock is held while a tick computes."""
        return self.tick_clock is not None


REAL_TIME = RunClock(time.monotonic_ns, time.sleep)
