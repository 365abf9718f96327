"""Absolute-deadline rate keeping for every fixed-rate loop: navrun's control loop, the simulated
controller, the world process, the HIL host and the cameras that pace a file.

Release n falls at t0 + n * period, so the rate never drifts. What a loop that falls behind does
is its own choice, made explicit:
- SKIP keeps the grid: a release less than a period late runs at once, and releases a whole
  period or more late are skipped and handed back, so their latency can still be recorded
  (coordinated omission). The control loop's choice: its releases stay on the camera's phase.
- REBASE moves the grid: a late release runs at once and the next falls a period after it, so a
  slow step never causes a burst. The choice of a simulated device, which keeps its own time.

The clock and the sleep are injected, so a loop can run on a fake clock or a lockstep world's.
Standard library only, so that every package may use it.
"""

import time
from collections.abc import Callable
from enum import Enum


class Overrun(Enum):
    SKIP = "skip"
    REBASE = "rebase"


class Ratekeeper:
    """With phase_ns, releases fall on phase_ns + k * period (see camera_phase_ns in runtime/drive.py).
    Sleeping ends spin_ns early and the rest is busy-waited: a CPU that slept runs the next
    microseconds of code several times slower, and wakes late."""

    def __init__(
        self,
        period_ns: int,
        clock: Callable[[], int] = time.monotonic_ns,
        sleep: Callable[[float], None] = time.sleep,
        overrun: Overrun = Overrun.SKIP,
        spin_ns: int = 0,
        phase_ns: int | None = None,
    ) -> None:
        if period_ns <= 0:
            raise ValueError(f"a rate keeper's period must be positive, got {period_ns} ns")
        self.period_ns = period_ns
        self.overrun = overrun
        self._clock = clock
        self._sleep = sleep
        self._spin_ns = spin_ns
        self._phase_ns = phase_ns
        self._last: int | None = None  # the release last taken
        self.lag_ns = 0

    def take(self, now_ns: int) -> tuple[int, list[int]]:
        """The next release, placed by the policy as seen at now_ns, for a loop that waits for it
        in its own way (the world process waits on navrun's requests): returns it and the
        releases skipped to reach it."""
        release, skipped = self._place(now_ns)
        self._last = release
        return release, skipped

    def wait(self) -> tuple[int, list[int]]:
        """Block until the next release; returns it and the releases skipped since the last one."""
        now = self._clock()
        release, skipped = self.take(now)
        remaining = release - now - self._spin_ns
        if remaining > 0:
            self._sleep(remaining / 1e9)
        while self._clock() < release:
            pass
        self.lag_ns = self._clock() - release
        return release, skipped

    def _place(self, now_ns: int) -> tuple[int, list[int]]:
        period = self.period_ns
        if self._last is None:
            # Releases fall on phase + k * period: aligned with the camera, a tick finds its frame new.
            phase = now_ns if self._phase_ns is None else self._phase_ns
            return phase + -(-(now_ns - phase) // period) * period, []
        release = self._last + period
        if self.overrun is Overrun.REBASE:
            return max(release, now_ns), []
        skipped = []
        while now_ns - release >= period:
            skipped.append(release)
            release += period
        return release, skipped
