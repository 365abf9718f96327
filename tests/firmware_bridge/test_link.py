"""MotorLink over a real pty, with the controller end driven by hand and an injected clock."""

import socket
import time

import pytest
import serial

from firmware_bridge.clock_sync import SyncSample
from firmware_bridge.cobs import cobs_decode, cobs_encode
from firmware_bridge.errors import LinkClosed, LinkError, LinkTimeout
from firmware_bridge.link import DriveCommand, LinkConfig, MotorLink
from firmware_bridge.protocol import (
    NO_AGE,
    Arm,
    ControllerState,
    Disarm,
    Drive,
    Estop,
    Event,
    EventCode,
    StopReason,
    StreamDecoder,
    Telemetry,
    encode_frame,
)
from firmware_bridge.simulator.pty_port import PtyPort

MS = 1_000_000


class Clock:
    def __init__(self) -> None:
        self.now = 10_000 * MS

    def __call__(self) -> int:
        return self.now

    def advance(self, ms: float) -> None:
        self.now += round(ms * MS)


class Controller:
    """The far end of the pty: reads host frames, writes telemetry."""

    def __init__(self, port: PtyPort) -> None:
        self.port = port
        self.decoder = StreamDecoder()
        self.seq = 0
        self.said = 0

    def received(self):
        return [p.message for p in self.decoder.feed(self.port.read_available())]

    def say(self, message) -> None:
        self.port.write(encode_frame(message, self.seq))
        self.seq = (self.seq + 1) & 0xFF
        self.said += 1


def delivered(link, controller):
    """Poll until the link has decoded every frame the controller said, or fail after 2 s.
    Returns the newest telemetry."""
    deadline = time.monotonic() + 2.0
    newest = None
    while link.decode_stats.frames < controller.said and time.monotonic() < deadline:
        newest = link.poll() or newest
        time.sleep(0.0005)
    assert link.decode_stats.frames >= controller.said, "the pty never delivered the controller's frames"
    return newest


def telemetry(state=ControllerState.ARMED, last_seq=0, uptime_ms=1000, crc=0, gaps=0, rejected=0, age=NO_AGE, late=0):
    reason = StopReason.NONE if state == ControllerState.ARMED else StopReason.WATCHDOG
    return Telemetry(state, reason, last_seq, age, crc, gaps, rejected, late, 0, 0, 0, 0, uptime_ms)


def sync(link, controller, uptime_ms=1000, age=0):
    """One round trip: the link writes a frame, the controller acknowledges it in telemetry."""
    link.disarm()
    controller.received()
    controller.say(telemetry(last_seq=link.last_sent_seq, uptime_ms=uptime_ms, age=age))
    delivered(link, controller)
    assert link.synced


def setpoints(messages):
    """DRIVEs without their expiry, which depends on the clock estimate."""
    return [(m.steer_cdeg, m.speed_mm_s, m.ttl_ms) for m in messages if isinstance(m, Drive)]


@pytest.fixture
def pty(tmp_path):
    port = PtyPort(tmp_path / "tty")
    port.open()
    yield port
    port.close()


@pytest.fixture
def clock():
    return Clock()


@pytest.fixture
def link(pty, clock):
    config = LinkConfig(url=str(pty.link_path), max_steer_deg=5.0, max_speed_mps=2.0)
    with MotorLink(config, clock=clock) as motor_link:
        yield motor_link


def test_send_puts_one_drive_on_the_wire_and_returns_it(link, pty):
    controller = Controller(pty)
    sync(link, controller)
    sent = link.send(DriveCommand(steer_deg=-3.5, speed_mps=1.5, ttl_ms=150))
    assert sent == DriveCommand(-3.5, 1.5, 150)
    assert setpoints(controller.received()) == [(-350, 1500, 150)]
    assert link.stats.commands_sent == 1 and link.stats.commands_clipped == 0


def test_nothing_is_sent_before_there_is_a_clock_estimate(link, pty):
    controller = Controller(pty)
    controller.say(telemetry())  # telemetry, but acknowledging nothing this link sent
    delivered(link, controller)
    assert link.healthy and not link.synced
    assert link.send(DriveCommand(1.0, 1.0, 50)) is None
    assert controller.received() == [] and link.stats.unsynced_commands == 1


def test_a_drive_expires_ttl_ms_from_now_on_the_controllers_clock(link, pty, clock):
    controller = Controller(pty)
    sync(link, controller, uptime_ms=5000)  # the controller's clock is 5000 ms when ours is 10000
    clock.advance(30)
    link.send(DriveCommand(0.0, 1.0, 150))
    (drive,) = controller.received()
    # 5030 ms now, give or take the 0.5 ms of rounding the round trip leaves; rounded down.
    assert drive.expires_ms in (5030 + 150, 5029 + 150)


def test_send_clips_to_the_limits_and_says_so(link, pty):
    controller = Controller(pty)
    sync(link, controller)
    sent = link.send(DriveCommand(steer_deg=12.0, speed_mps=-9.0, ttl_ms=900))
    assert sent == DriveCommand(5.0, -2.0, 200)
    assert setpoints(controller.received()) == [(500, -2000, 200)]
    assert link.stats.commands_clipped == 1


def test_send_quantises_to_wire_units(link, pty):
    sync(link, Controller(pty))
    assert link.send(DriveCommand(1.234, 0.5556, 50)) == DriveCommand(1.23, 0.556, 50)


def test_poll_does_not_block_and_returns_none_when_nothing_arrived(link):
    assert link.poll() is None
    assert not link.healthy


def test_one_poll_right_after_the_controller_wrote_reads_what_it_wrote(link, pty):
    """In a pty, written bytes reach the reader's queue through a kernel worker; FIONREAD alone
    missed them about half the time right after the write. Lockstep runs rely on the one poll."""
    controller = Controller(pty)
    for uptime in range(1000, 1000 + 20 * 300, 20):
        controller.say(telemetry(uptime_ms=uptime))
        assert link.poll().uptime_ms == uptime
    assert link.stats.telemetry_received == 300


def test_telemetry_makes_the_link_healthy_until_it_goes_quiet(link, pty, clock):
    controller = Controller(pty)
    controller.say(telemetry())
    assert delivered(link, controller) == telemetry()
    assert link.healthy and link.controller_state is ControllerState.ARMED
    clock.advance(300)
    assert link.healthy
    clock.advance(1)
    assert not link.healthy


def test_poll_returns_the_newest_telemetry(link, pty):
    controller = Controller(pty)
    controller.say(telemetry(uptime_ms=1000))
    controller.say(telemetry(uptime_ms=1020))
    assert delivered(link, controller).uptime_ms == 1020
    assert link.stats.telemetry_received == 2


def test_arm_handshake_resends_until_armed(link, pty, clock):
    controller = Controller(pty)
    link.arm()
    assert controller.received() == [Arm()]
    controller.say(telemetry(ControllerState.FAILSAFE))
    delivered(link, controller)
    assert controller.received() == []  # too soon to retry
    clock.advance(100)
    controller.say(telemetry(ControllerState.FAILSAFE, uptime_ms=1100))
    delivered(link, controller)
    assert controller.received() == [Arm()]
    controller.say(telemetry(ControllerState.ARMING, uptime_ms=1120))
    delivered(link, controller)
    clock.advance(100)
    link.poll()
    assert controller.received() == []  # progressing: no resend
    controller.say(telemetry(ControllerState.ARMED, uptime_ms=1140))
    delivered(link, controller)
    assert not link.arming and not link.needs_arm


def test_a_trip_is_reported_and_never_rearmed_by_the_link(link, pty, clock):
    controller = Controller(pty)
    controller.say(telemetry(ControllerState.ARMED, uptime_ms=1000))
    delivered(link, controller)
    controller.say(telemetry(ControllerState.FAILSAFE, uptime_ms=1020))
    delivered(link, controller)
    assert link.needs_arm
    clock.advance(1000)
    controller.say(telemetry(ControllerState.FAILSAFE, uptime_ms=2020))
    delivered(link, controller)
    assert controller.received() == []


def test_controller_reset_is_detected_from_an_uptime_drop(link, pty):
    controller = Controller(pty)
    controller.say(telemetry(uptime_ms=50_000))
    delivered(link, controller)
    controller.say(Event(EventCode.BOOT, ControllerState.DISARMED, 0, 0))
    controller.say(telemetry(ControllerState.DISARMED, uptime_ms=20))
    delivered(link, controller)
    assert link.stats.controller_resets == 1
    assert link.needs_arm


def test_a_reboot_forgets_the_clock_estimate(link, pty):
    controller = Controller(pty)
    sync(link, controller, uptime_ms=50_000)
    controller.say(telemetry(ControllerState.DISARMED, uptime_ms=20))
    delivered(link, controller)
    assert not link.synced and link.send(DriveCommand(0, 0, 50)) is None


def test_late_refusals_are_explained_in_one_line(link, pty, clock):
    controller = Controller(pty)
    link.disarm()
    clock.advance(160)  # an 80 ms link each way
    controller.received()
    controller.say(telemetry(last_seq=link.last_sent_seq, age=0))
    delivered(link, controller)
    link.send(DriveCommand(0, 0, 50))
    controller.say(telemetry(uptime_ms=1020, late=3))
    delivered(link, controller)
    assert link.stats.controller_late_rejected == 3
    assert link.late_cause() == "link latency ~80 ms exceeds ttl 50 ms"
    clock.advance(1001)
    assert link.late_cause() == ""  # old news


def test_uptime_wrap_is_not_a_reset(link, pty):
    controller = Controller(pty)
    controller.say(telemetry(uptime_ms=2**32 - 10))
    controller.say(telemetry(uptime_ms=10))
    delivered(link, controller)
    assert link.stats.controller_resets == 0


def test_controller_counters_accumulate_across_wraps_and_reboots(link, pty):
    controller = Controller(pty)
    controller.say(telemetry(crc=65530, uptime_ms=1000))
    controller.say(telemetry(crc=4, uptime_ms=1020))  # wrapped: +10
    delivered(link, controller)
    assert link.stats.controller_crc_errors == 65540
    controller.say(telemetry(crc=3, uptime_ms=5))  # rebooted: counts from zero again
    delivered(link, controller)
    assert link.stats.controller_crc_errors == 65543


def test_telemetry_sequence_gaps_are_counted(link, pty):
    controller = Controller(pty)
    controller.say(telemetry(uptime_ms=1000))
    controller.seq += 3
    controller.say(telemetry(uptime_ms=1020))
    delivered(link, controller)
    assert link.stats.telemetry_seq_gaps == 3


def test_corrupt_input_is_counted_not_raised(link, pty):
    pty.write(b"\x00\x13\x37garbage\x00")
    controller = Controller(pty)
    controller.say(telemetry())
    assert delivered(link, controller) is not None
    assert link.decode_stats.discarded == 1


class _CountingFlushes:
    """A real pyserial port that counts output flushes (on a pty the kernel has usually already moved
    the bytes to the other side, so what a flush discards cannot be observed there)."""

    def __init__(self, port) -> None:
        self._port = port
        self.flushes = 0

    def reset_output_buffer(self) -> None:
        self.flushes += 1
        self._port.reset_output_buffer()

    def __getattr__(self, name):
        return getattr(self._port, name)


def _counting_opener():
    """An opener for MotorLink whose ports count their output flushes, and the ports it opened."""
    ports: list[_CountingFlushes] = []

    def opener(url, **kwargs):
        ports.append(_CountingFlushes(serial.serial_for_url(url, **kwargs)))
        return ports[-1]

    return opener, ports


def test_unacknowledged_commands_are_flushed_not_queued(pty, clock):
    """A controller that stops consuming never gets a backlog of stale commands."""
    opener, ports = _counting_opener()
    controller = Controller(pty)
    with MotorLink(LinkConfig(url=str(pty.link_path)), clock=clock, opener=opener) as link:
        sync(link, controller)
        for _ in range(5):
            link.send(DriveCommand(0.0, 0.0, 50))
            clock.advance(10)
        assert ports[0].flushes == 0
        clock.advance(100)  # the oldest unacknowledged command is now 140 ms old
        link.send(DriveCommand(1.0, 0.0, 50))
        assert ports[0].flushes == link.stats.stale_flushes == 1
        clock.advance(50)
        link.send(DriveCommand(1.0, 0.0, 50))
        assert ports[0].flushes == 1  # at most one flush per ack timeout


def test_a_link_kept_in_step_never_discards_what_it_wrote(pty, clock):
    """A lockstep world counts the bytes written: a flush would leave every later count short."""
    opener, ports = _counting_opener()
    controller = Controller(pty)
    with MotorLink(LinkConfig(url=str(pty.link_path)), clock=clock, opener=opener) as link:
        link.keep_output()
        sync(link, controller)
        for _ in range(5):
            link.send(DriveCommand(0.0, 0.0, 50))
            clock.advance(10)
        clock.advance(100)  # stale, as in the test above
        link.send(DriveCommand(1.0, 0.0, 50))
        assert ports[0].flushes == link.stats.stale_flushes == 0


def test_acknowledged_commands_are_not_flushed(link, pty, clock):
    controller = Controller(pty)
    sync(link, controller)
    for _ in range(30):
        link.send(DriveCommand(0.0, 0.0, 50))
        controller.received()
        controller.say(telemetry(last_seq=link.last_sent_seq))
        delivered(link, controller)
        clock.advance(10)
    assert link.stats.stale_flushes == 0


def test_safe_stop_sends_estop_and_cancels_a_handshake(link, pty):
    controller = Controller(pty)
    link.arm()
    assert link.safe_stop()
    assert controller.received() == [Arm(), Estop(1)]
    assert not link.arming and link.stats.estops_sent == 1


def test_disarm_sends_disarm(link, pty):
    assert link.disarm()
    assert Controller(pty).received() == [Disarm()]


def test_unplug_is_detected_and_replug_reconnects_with_backoff(link, pty, clock):
    controller = Controller(pty)
    sync(link, controller)
    pty.close()
    assert link.poll() is None
    assert not link.connected and link.stats.disconnects == 1
    assert link.send(DriveCommand(0, 0, 50)) is None  # nothing goes out while unplugged
    clock.advance(50)
    link.poll()
    assert link.stats.open_failures == 1  # still unplugged; next try in 100 ms
    pty.open()
    clock.advance(99)
    link.poll()
    assert not link.connected
    clock.advance(1)
    link.poll()
    assert link.connected and link.stats.reconnects == 1
    assert not link.synced  # the device behind the port may be another controller now
    sync(link, controller)
    assert link.send(DriveCommand(1.0, 0.0, 50)) is not None
    assert setpoints(controller.received()) == [(100, 0, 50)]


def test_a_port_that_hangs_up_under_a_stale_flush_is_a_lost_port(link, pty, clock):
    """tcflush on a hung-up tty raises termios.error, not OSError: it must still count as an unplug,
    not escape from send() or safe_stop() and end the loop."""
    controller = Controller(pty)
    sync(link, controller)
    link.send(DriveCommand(0.0, 0.0, 50))
    pty.close()  # the controller's side goes away with a command unacknowledged
    clock.advance(200)  # past the ack timeout: the next write flushes first
    assert link.safe_stop() is False
    assert not link.connected and link.stats.disconnects == 1


def test_backoff_is_capped(link, pty, clock):
    pty.close()
    link.poll()
    for _ in range(12):
        clock.advance(1000)
        link.poll()
    assert link.stats.open_failures == 12  # one try per second once the backoff reached its cap


class _StuckPort:
    """A port whose writes always time out, as a controller that stopped reading with a full buffer."""

    fd = None

    def __init__(self) -> None:
        self.flushes = 0

    def reset_input_buffer(self) -> None:
        pass

    def reset_output_buffer(self) -> None:
        self.flushes += 1

    def write(self, data: bytes) -> int:
        raise serial.SerialTimeoutException("Write timeout")

    def read(self, size: int) -> bytes:
        return b""

    def close(self) -> None:
        pass


def test_a_write_timeout_drops_the_frame_and_flushes(clock):
    port = _StuckPort()
    with MotorLink(LinkConfig(url="stuck://"), clock=clock, opener=lambda url, **kw: port) as link:
        link.clock_sync.add(SyncSample(clock.now, clock.now, 1000, 0))
        assert link.send(DriveCommand(0, 0, 50)) is None
        assert link.stats.write_timeouts == 1 and port.flushes == 1
        assert link.connected


def test_wait_for_controller_times_out_with_a_hint(link):
    with pytest.raises(LinkTimeout, match="no telemetry from a controller") as info:
        link.wait_for_controller(timeout_s=0.05)
    assert "\n" not in str(info.value)


def test_a_controller_of_another_protocol_version_is_named_in_one_line(link, pty):
    for uptime in (1000, 1020):
        body = bytearray(cobs_decode(encode_frame(telemetry(uptime_ms=uptime), 0)[:-1]))
        body[0] = 0x10  # a version 1 controller
        pty.write(cobs_encode(bytes(body)) + b"\x00")
    deadline = time.monotonic() + 2.0
    while link.decode_stats.bad_version < 2 and time.monotonic() < deadline:
        link.poll()
        time.sleep(0.0005)
    with pytest.raises(LinkError, match="speaks protocol v1 and this navrun speaks v3") as info:
        link.wait_for_controller(timeout_s=0.05)
    assert "\n" not in str(info.value)


def test_wait_for_controller_returns_the_first_telemetry(link, pty):
    Controller(pty).say(telemetry(uptime_ms=1234))
    assert link.wait_for_controller().uptime_ms == 1234


def test_wait_for_controller_waits_with_the_sleep_it_is_given(link, pty):
    """A lockstep world's time passes only when navrun sleeps through it, so the wait must too."""
    controller, slept = Controller(pty), []

    def sleep(seconds: float) -> None:
        slept.append(seconds)
        if len(slept) == 3:
            controller.say(telemetry(uptime_ms=1234))

    assert link.wait_for_controller(sleep=sleep).uptime_ms == 1234
    assert len(slept) == 3


def test_an_unknown_state_from_newer_firmware_is_discarded(link, pty):
    controller = Controller(pty)
    controller.say(Telemetry(9, 0, 0, NO_AGE, 0, 0, 0, 0, 0, 0, 0, 0, 1000))
    controller.say(Telemetry(3, 42, 0, NO_AGE, 0, 0, 0, 0, 0, 0, 0, 0, 1010))  # a stop reason unknown here
    controller.say(telemetry(uptime_ms=1020))
    delivered(link, controller)
    assert link.stats.invalid_states == 2
    assert link.telemetry.uptime_ms == 1020


def test_open_failure_is_one_clear_error(tmp_path):
    link = MotorLink(LinkConfig(url=str(tmp_path / "missing")))
    with pytest.raises(LinkError, match="cannot open serial port") as info:
        link.open()
    assert "\n" not in str(info.value)


def test_use_after_close_is_an_error(pty):
    link = MotorLink(LinkConfig(url=str(pty.link_path))).open()
    link.close()
    with pytest.raises(LinkClosed):
        link.send(DriveCommand(0, 0, 50))


def test_loop_url_works_too(clock):
    with MotorLink(LinkConfig(url="loop://"), clock=clock) as link:
        link.clock_sync.add(SyncSample(clock.now, clock.now, 1000, 0))
        assert link.send(DriveCommand(0.5, 0.2, 50)) is not None
        assert link.poll() is None  # our own DRIVE comes back and is ignored
        assert link.decode_stats.frames == 1


def test_socket_url_works_too():
    """socket:// goes through pyserial's own handler rather than a raw tty descriptor."""
    with socket.create_server(("127.0.0.1", 0)) as server:
        port = server.getsockname()[1]
        with MotorLink(LinkConfig(url=f"socket://127.0.0.1:{port}")) as link:
            peer, _ = server.accept()
            with peer:
                link.disarm()
                peer.sendall(encode_frame(telemetry(uptime_ms=777, last_seq=link.last_sent_seq, age=0), 0))
                assert link.wait_for_controller().uptime_ms == 777
                assert link.send(DriveCommand(1.5, 0.25, 100)) is not None
                peer.settimeout(2.0)
                received = b""
                while len(StreamDecoder().feed(received)) < 2:
                    received += peer.recv(100)
                assert setpoints(p.message for p in StreamDecoder().feed(received)) == [(150, 250, 100)]


def test_errors_mix_in_builtins():
    assert issubclass(LinkTimeout, TimeoutError) and issubclass(LinkTimeout, LinkError)
    assert issubclass(LinkError, ConnectionError)
