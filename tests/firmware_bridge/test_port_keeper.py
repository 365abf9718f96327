"""A link's port over its life, on an injected timeline: opened on demand, reopened after a loss no
sooner than a backoff that doubles, and never again after close()."""

import pytest

from firmware_bridge.errors import LinkClosed
from firmware_bridge.link import LinkStats
from firmware_bridge.port_keeper import PortKeeper

MS = 1_000_000


class Device:
    """Fails to open while `absent`; counts the opens and the link's resets."""

    def __init__(self) -> None:
        self.absent = True
        self.attempts: list[int] = []
        self.opened = 0
        self.now = 0

    def open(self) -> object:
        self.attempts.append(self.now // MS)
        if self.absent:
            raise OSError("No such file or directory: '/dev/ttyUSB0'")
        return _Port()

    def reset(self) -> None:
        self.opened += 1


class _Port:
    closed = False

    def close(self) -> None:
        self.closed = True


def keeper(device: Device, stats: LinkStats) -> PortKeeper:
    return PortKeeper(device.open, device.reset, stats, "/dev/ttyUSB0", reconnect_min_ms=50, reconnect_max_ms=200)


def test_a_missing_device_is_retried_on_a_doubling_backoff_up_to_its_cap():
    device, stats = Device(), LinkStats()
    ports = keeper(device, stats)
    for now_ms in range(0, 800, 5):
        device.now = now_ms * MS
        assert not ports.ensure(device.now)
    # 0, then 50, 100, 200 ms apart, then the cap: 200 ms.
    assert device.attempts == [0, 50, 150, 350, 550, 750]
    assert stats.open_failures == 6 and ports.last_error.startswith("No such file")


def test_a_lost_port_is_reopened_after_the_backoff_and_the_link_told_each_time():
    device, stats = Device(), LinkStats()
    device.absent = False
    ports = keeper(device, stats)
    assert ports.ensure(0) and device.opened == 1
    first = ports.port
    device.now = 10 * MS
    ports.lose(device.now)
    assert first.closed and ports.port is None and stats.disconnects == 1
    assert not ports.ensure(40 * MS)  # the backoff is not up
    assert ports.ensure(60 * MS) and device.opened == 2 and stats.reconnects == 1


def test_after_close_the_port_is_never_reopened():
    device, stats = Device(), LinkStats()
    device.absent = False
    ports = keeper(device, stats)
    ports.ensure(0)
    ports.close()
    with pytest.raises(LinkClosed, match="used after close"):
        ports.ensure(10**9)
