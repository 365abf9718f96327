"""The notify protocol and the watchdog gate, against real datagram sockets; the gate on an injected clock."""

import socket
import threading
import uuid

import pytest

from runtime.drive import DriveOptions, RunHooks, _run
from runtime.events import EventLog
from runtime.service.notify import Notifier, Watchdog, watchdog_interval_ns
from runtime.sources.selection import Sources

from .fakes import FakeCamera, FakeClock, FakeLink, FakeRunner, fake_loop

MS = 1_000_000


def listener(address: str) -> socket.socket:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind("\0" + address[1:] if address.startswith("@") else address)
    sock.settimeout(10)
    return sock


@pytest.mark.parametrize("form", ["path", "abstract"])
def test_messages_arrive_as_one_datagram_each(tmp_path, form):
    address = str(tmp_path / "notify") if form == "path" else f"@navrun-{uuid.uuid4().hex}"
    sock = listener(address)
    notifier = Notifier(address)
    assert notifier.ready("driving") and notifier.status("99.9 fps") and notifier.stopping()
    assert sock.recv(4096) == b"READY=1\nSTATUS=driving"
    assert sock.recv(4096) == b"STATUS=99.9 fps"
    assert sock.recv(4096).split(b"\n")[0] == b"STOPPING=1"
    assert notifier.report() == {"socket": address, "sent": 3, "errors": 0, "last_error": ""}
    notifier.close()
    sock.close()


def test_without_notify_socket_everything_is_off_and_the_variable_is_not_inherited():
    environ = {"PATH": "/bin"}
    notifier = Notifier.from_environment(environ)
    assert not notifier.enabled and not notifier.ready("x") and notifier.sent == 0
    environ = {"NOTIFY_SOCKET": "@x"}
    assert Notifier.from_environment(environ).enabled and "NOTIFY_SOCKET" not in environ


def test_a_message_that_cannot_be_sent_is_counted_and_its_cause_kept(tmp_path, caplog):
    notifier = Notifier(str(tmp_path / "nobody-listens"))
    assert not notifier.send("WATCHDOG=1") and not notifier.send("WATCHDOG=1")
    assert notifier.errors == 2 and notifier.sent == 0
    assert notifier.last_error.startswith(("FileNotFoundError", "ConnectionRefusedError"))
    assert len([r for r in caplog.records if "cannot notify systemd" in r.getMessage()]) == 1  # logged once


def test_a_service_manager_that_does_not_read_never_blocks_the_sender(tmp_path):
    address = str(tmp_path / "notify")
    sock = listener(address)  # bound, and never read: its queue fills
    notifier = Notifier(address)
    results = [notifier.send("WATCHDOG=1") for _ in range(5000)]
    assert results[0] and not results[-1]  # the first went out; once the queue is full, they drop
    assert notifier.errors == results.count(False) > 0 and notifier.last_error.startswith("BlockingIOError")
    sock.close()


def test_the_watchdog_interval_is_half_of_watchdog_usec_for_this_process_only():
    environ = {"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": "42"}
    assert watchdog_interval_ns(environ, pid=42) == 1_000 * MS
    assert environ == {}  # children do not inherit it
    assert watchdog_interval_ns({"WATCHDOG_USEC": "2000000", "WATCHDOG_PID": "41"}, pid=42) is None
    assert watchdog_interval_ns({"WATCHDOG_USEC": "2000000"}, pid=42) == 1_000 * MS
    assert watchdog_interval_ns({}, pid=42) is None
    assert watchdog_interval_ns({"WATCHDOG_USEC": "soon"}, pid=42) is None


class CountingNotifier(Notifier):
    def __init__(self) -> None:
        super().__init__(None)
        self.messages: list[str] = []

    @property
    def enabled(self) -> bool:
        return True

    def send(self, *fields: str) -> bool:
        self.messages.append("\n".join(fields))
        return True


def test_the_watchdog_pings_at_most_once_per_interval():
    clock = FakeClock()
    notifier = CountingNotifier()
    watchdog = Watchdog(notifier, 100 * MS, clock)
    for _ in range(50):  # 50 ticks of 10 ms: the first, then one per 100 ms
        watchdog.tick_completed()
        clock.advance_ms(10)
    assert notifier.messages == ["WATCHDOG=1"] * 5 and watchdog.pings == 5


def test_no_watchdog_interval_means_no_pings():
    notifier = CountingNotifier()
    watchdog = Watchdog(notifier, None, FakeClock())
    watchdog.tick_completed()
    assert notifier.messages == []


class HangingCamera(FakeCamera):
    """Delivers frames until told to hang; then read_latest blocks, as a wedged driver would."""

    def __init__(self, clock: FakeClock) -> None:
        super().__init__(clock)
        self.hang = threading.Event()
        self.hanging = threading.Event()
        self.release = threading.Event()

    def read_latest(self):
        if self.hang.is_set():
            self.hanging.set()
            self.release.wait()
        return super().read_latest()


def test_a_hung_loop_sends_no_more_watchdog_while_other_threads_live(tmp_path):
    clock = FakeClock()
    camera = HangingCamera(clock)
    loop = fake_loop(clock, camera, FakeRunner(clock), FakeLink())
    address = str(tmp_path / "notify")
    sock = listener(address)
    notifier = Notifier(address)
    hooks = RunHooks(EventLog(loop), notifier, Watchdog(notifier, 1 * MS), [])  # as often as the loop allows
    driver = threading.Thread(
        target=_run, args=(loop, DriveOptions(profile="spherical", quiet=True), Sources(camera, "fake"), hooks)
    )
    driver.start()
    try:
        assert sock.recv(64) == b"WATCHDOG=1"  # a live loop pings
        camera.hang.set()
        assert camera.hanging.wait(10)
        sock.setblocking(False)
        while True:  # what was sent before the hang
            try:
                sock.recv(64)
            except BlockingIOError:
                break
        pings = hooks.watchdog.pings
        sock.settimeout(0.5)  # hundreds of intervals, with the driver thread alive and hung
        with pytest.raises(TimeoutError):
            sock.recv(64)
        assert driver.is_alive() and hooks.watchdog.pings == pings
    finally:
        loop.stop_requested = True
        camera.release.set()
        driver.join(10)
    assert not driver.is_alive()
    sock.settimeout(10)
    assert sock.recv(64) == b"WATCHDOG=1"  # once released, its next whole tick pings again
    sock.close()
