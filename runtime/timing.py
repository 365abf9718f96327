"""Nanosecond latency records for the control loop (its rate keeper is firmware_bridge/ratekeeper.py)."""

import numpy as np


class LatencyRecord:
    """Latency per series as a histogram of whole microseconds, so percentiles are exact to the
    microsecond over a whole run of any length, and cost the same after a minute or a month.

    A sample is one counter increment: no allocation in the loop. Samples of LIMIT_US or more are
    kept one by one, in full: there are few of them, and each is worth its exact value. On the
    2-core development VM a sample costs about 0.4 us, and a summary of one series about
    0.24 ms, however long the run.
    """

    LIMIT_US = 100_000  # 100 ms: ten periods of the fastest profile

    def __init__(self, series: tuple[str, ...]) -> None:
        # Written, not just allocated: np.zeros' pages would be committed one by one as new
        # latencies first land in them, and that would look like a leak for hours.
        self._bins = {name: np.full(self.LIMIT_US, 0, np.int64) for name in series}
        self._beyond: dict[str, list[int]] = {name: [] for name in series}  # ns, at or past the limit
        self._count = dict.fromkeys(series, 0)
        self._max_ns = dict.fromkeys(series, 0)

    def add(self, series: str, value_ns: int) -> None:
        us = max(value_ns, 0) // 1000
        if us < self.LIMIT_US:
            self._bins[series][us] += 1
        else:
            self._beyond[series].append(value_ns)
        self._count[series] += 1
        if value_ns > self._max_ns[series]:
            self._max_ns[series] = value_ns

    def count(self, series: str) -> int:
        return self._count[series]

    def merge(self, other: "LatencyRecord") -> None:
        """Add another record's samples, series by series (navrun bench's interleaved blocks)."""
        for series, bins in self._bins.items():
            bins += other._bins[series]
            self._beyond[series].extend(other._beyond[series])
            self._count[series] += other._count[series]
            self._max_ns[series] = max(self._max_ns[series], other._max_ns[series])

    def summary_ms(self, series: str) -> dict[str, float | None]:
        """p50, p99, p99.9 as the microsecond at or below each (nearest rank), and the exact max."""
        count = self._count[series]
        if count == 0:
            return {"p50": None, "p99": None, "p999": None, "max": None}
        cumulative = np.cumsum(self._bins[series])
        beyond = sorted(self._beyond[series])
        values = []
        for per_mille in (500, 990, 999):
            rank = max(1, -(-per_mille * count // 1000))  # ceil(q * count), in integers
            if rank <= cumulative[-1]:
                values.append(int(np.searchsorted(cumulative, rank)) / 1000)
            else:
                values.append(beyond[rank - int(cumulative[-1]) - 1] / 1e6)
        p50, p99, p999 = values
        return {"p50": round(p50, 4), "p99": round(p99, 4), "p999": round(p999, 4),
                "max": round(self._max_ns[series] / 1e6, 4)}  # fmt: skip
