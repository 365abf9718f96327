"""When the HIL host goes silent: the `host_stall` windows of a fault spec, begun only from driving."""

from firmware_bridge.faults import Window
from firmware_bridge.protocol import ControllerState, Telemetry

MS = 1_000_000


def drives_on_newest(telemetry: Telemetry | None, newest_seq: int, newest_age_ns: int, ttl_ms: int) -> bool:
    """Whether telemetry read this moment shows the controller driving on the newest frame sent,
    sent less than half a ttl ago: that command's expiry then lies ahead, so only a silence begun
    now can stop the controller. The state read last is not enough: on a lossy line it can be
    100 ms old and miss a trip of the controller's own in that time, and a stall begun after such
    a trip stops nothing."""
    return (
        telemetry is not None
        and telemetry.state == ControllerState.ARMED
        and telemetry.last_seq == newest_seq
        and newest_age_ns < ttl_ms * MS // 2
    )


class HostStalls:
    """Each stall begins at its time or, if the controller is not driving then, as soon as it is, and
    lasts its duration from when it began. A stall exists to show that silence stops a driving
    plant; a loaded machine can take longer than a stall's time to arm, or be re-arming after a
    trip of its own, and a silence that began then would test nothing."""

    def __init__(self, windows: tuple[Window, ...]) -> None:
        self._pending = sorted(windows, key=lambda window: window.start_s)
        self._since_ns: int | None = None
        self._until_ns = 0
        self.windows_ns: list[tuple[int, int]] = []  # (began, ended), CLOCK_MONOTONIC ns

    def active(self, now_ns: int) -> bool:
        """Whether a stall that began is still in force; one whose duration is up ends here."""
        if self._since_ns is not None and now_ns >= self._until_ns:
            self.windows_ns.append((self._since_ns, now_ns))
            self._since_ns = None
        return self._since_ns is not None

    def begin_if_due(self, now_ns: int, t_s: float, driving: bool) -> bool:
        """Whether the next stall begins now; t_s: seconds since the fault clock's epoch."""
        if self._since_ns is not None or not self._pending or t_s < self._pending[0].start_s or not driving:
            return False
        window = self._pending.pop(0)
        self._since_ns = now_ns
        self._until_ns = now_ns + round(window.duration_s * 1e9)
        return True

    def finish(self, now_ns: int) -> None:
        """The run ended: a stall still in force ends here."""
        if self._since_ns is not None:
            self.windows_ns.append((self._since_ns, now_ns))
            self._since_ns = None

    @property
    def not_begun(self) -> int:
        """Stalls whose time came, or not, without the controller ever ARMED after it."""
        return len(self._pending)
