"""The host's estimate of the controller's uptime clock, so that a DRIVE can carry its expiry in it.

One sample is one round trip (docs/protocol.md section 8): the host wrote frame `seq` at host_sent_ns
(stamped before the write); the controller's TELEMETRY, sent at its uptime_ms, says `seq` arrived
last_seq_age_ms earlier; the host read it at host_read_ns (stamped after the read). The offset
theta = host time - controller time then lies in an interval as wide as the round trip plus 1 ms of
quantisation, whatever the two directions' delays are. The estimate is the middle of the narrowest
interval seen, each interval widened by the drift bound for every nanosecond since it was measured.

Its error: ahead of the controller's clock by at most half the best round trip (the asymmetry of the
two delays; zero for a symmetric link), and behind it by at most that plus twice the drift allowance.
"""

from dataclasses import dataclass

MS = 1_000_000


@dataclass(frozen=True, slots=True)
class SyncSample:
    host_sent_ns: int
    host_read_ns: int
    uptime_ms: int
    age_ms: int


@dataclass(frozen=True, slots=True)
class _Interval:
    mid_ns: float  # host time minus controller time, the interval's middle
    half_ns: float  # its half-width: half the round trip, plus the quantisation
    at_ns: int  # when it was measured (host clock)


class ClockSync:
    def __init__(self, drift_ppm: float) -> None:
        self.drift = drift_ppm * 1e-6  # bound on |controller clock rate / host clock rate - 1|
        self._best: _Interval | None = None
        self.samples = 0
        self.rejected_samples = 0

    def reset(self) -> None:
        """Forget the estimate: after a reconnect (perhaps to another controller) or a reboot."""
        self._best = None

    @property
    def synced(self) -> bool:
        return self._best is not None

    def add(self, sample: SyncSample) -> None:
        # The controller's clock was at least uptime_ms when it sent the telemetry, and less than
        # uptime_ms + 1 - age_ms when the frame arrived; the frame left after host_sent_ns and the
        # telemetry was read before host_read_ns.
        hi = sample.host_read_ns - sample.uptime_ms * MS
        lo = sample.host_sent_ns - (sample.uptime_ms + 1 - sample.age_ms) * MS
        if hi < lo:  # inconsistent: the acknowledged seq was not the frame sent at host_sent_ns
            self.rejected_samples += 1
            return
        self.samples += 1
        candidate = _Interval((hi + lo) / 2, (hi - lo) / 2, sample.host_read_ns)
        if self._best is None or candidate.half_ns <= self._half_at(self._best, candidate.at_ns):
            self._best = candidate

    def _half_at(self, interval: _Interval, now_ns: int) -> float:
        return interval.half_ns + self.drift * abs(now_ns - interval.at_ns)

    def controller_ns(self, now_ns: int) -> float:
        """The controller's uptime at host time now_ns, in ns. Drift is allowed for on the late side:
        the estimate only ever falls behind for it, so an expiry never moves later."""
        best = self._require()
        return now_ns - best.mid_ns - self.drift * abs(now_ns - best.at_ns)

    def error_ms(self, now_ns: int) -> float:
        """Bound on |estimate - controller clock| at now_ns."""
        best = self._require()
        return (best.half_ns + 2 * self.drift * abs(now_ns - best.at_ns)) / MS

    @property
    def round_trip_ms(self) -> float:
        """The best round trip seen, with the 1 ms of quantisation taken out."""
        return max(0.0, 2 * self._require().half_ns / MS - 1.0)

    def summary(self) -> dict[str, float | int | None]:
        """For the run and HIL reports."""
        return {
            "round_trip_ms": round(self.round_trip_ms, 3) if self.synced else None,
            "samples": self.samples,
            "rejected_samples": self.rejected_samples,
        }

    def _require(self) -> _Interval:
        if self._best is None:
            raise RuntimeError("no clock sample yet: check synced first")
        return self._best
