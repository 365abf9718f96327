"""The simulated controller's fault schedule, stepped by hand on an injected clock over a real pty."""

import itertools
import os
import time

import pytest

from firmware_bridge.faults import parse_fault_spec
from firmware_bridge.protocol import Arm, StreamDecoder, Telemetry, encode_frame
from firmware_bridge.simulator.controller import BOOT_DELAY_NS, SimulatedController
from profiles import load_profile

MS = 1_000_000
EPOCH = 5_000 * MS


class Clock:
    def __init__(self) -> None:
        self.now = EPOCH

    def __call__(self) -> int:
        return self.now


@pytest.fixture
def make(tmp_path):
    made = []

    def build(spec: str) -> SimulatedController:
        faults = parse_fault_spec(spec)
        profile = load_profile("scooter")
        sim = SimulatedController(profile, tmp_path / "tty", faults, epoch_ns=EPOCH, clock=Clock())
        sim.start()
        made.append(sim)
        return sim

    yield build
    for sim in made:
        sim.close()


def run(sim: SimulatedController, until_ms: float, start_ms: float = 0.0) -> None:
    t = start_ms
    while t <= until_ms:
        sim.clock.now = EPOCH + round(t * MS)
        sim.step()
        t += 1.0


def test_disconnect_removes_the_port_and_reconnect_restores_it(make):
    sim = make("disconnect=0.1+0.2")
    run(sim, 50)
    assert sim.link_path.is_symlink()
    run(sim, 150, start_ms=51)
    assert not sim.link_path.exists()
    run(sim, 320, start_ms=151)
    assert sim.link_path.is_symlink() and os.readlink(sim.link_path).startswith("/dev/pts/")
    assert [e["fault"] for e in sim.history.of_kind("fault")] == ["disconnect", "reconnect"]


def test_reset_boots_a_new_firmware_after_the_boot_delay(make):
    sim = make("reset=0.1")
    run(sim, 99)
    first = sim.firmware
    run(sim, 100, start_ms=100)
    assert sim.firmware is None  # booting: deaf and silent
    run(sim, 100 + BOOT_DELAY_NS / MS, start_ms=101)
    assert sim.firmware is not None and sim.firmware is not first
    assert sim.firmware.boot_ns == EPOCH + 100 * MS + BOOT_DELAY_NS
    boots = sim.history.of_kind("boot")
    assert len(boots) == 2 and boots[1]["t_ns"] > sim.history.of_kind("fault")[0]["t_ns"]


def test_a_stalled_controller_does_not_read_but_keeps_talking(make, tmp_path):
    sim = make("stall=0.05+0.1")
    host = os.open(sim.link_path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        run(sim, 60)
        os.write(host, encode_frame(Arm(), 0))
        time.sleep(0.05)  # the kernel moves pty bytes asynchronously; this is not a timing assertion
        run(sim, 140, start_ms=61)
        assert sim.firmware.state.name == "DISARMED"  # the ARM is still unread
        run(sim, 160, start_ms=141)
        assert sim.firmware.state.name == "ARMING"  # read once the stall ended
        time.sleep(0.05)
        telemetry = [p.message for p in StreamDecoder().feed(os.read(host, 65536))]
        assert sum(isinstance(m, Telemetry) for m in telemetry) >= 7  # kept sending at 50 Hz
    finally:
        os.close(host)
    assert [e["fault"] for e in sim.history.of_kind("fault")] == ["stall", "stall_end"]


def test_what_is_read_is_stamped_after_the_read(make):
    """The HIL check compares the controller's stamps with the host's pre-write stamps. A stamp taken
    before the read would let a frame the host wrote in between look older than its send."""
    sim = make("")
    calls = itertools.count()
    sim.clock = lambda: EPOCH + next(calls) * MS  # each step asks twice: before its read, then after
    host = os.open(sim.link_path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        os.write(host, encode_frame(Arm(), 0))
        deadline = time.monotonic() + 5  # the kernel moves pty bytes asynchronously: wait for them
        while not sim.history.of_kind("state") and time.monotonic() < deadline:
            sim.step()
            time.sleep(0.001)
    finally:
        os.close(host)
    (arming,) = sim.history.of_kind("state")
    assert arming["state"] == "ARMING"
    assert (arming["t_ns"] - EPOCH) // MS % 2 == 1  # the second stamp of its step: after the read


def test_a_history_to_a_file_keeps_nothing_in_memory_and_loads_whole(tmp_path):
    from firmware_bridge.simulator.history import SimHistory

    path = tmp_path / "history.jsonl"
    history = SimHistory.to_file(path)
    for i in range(1000):
        history.record("apply", i, seq=i % 256)
    history.record("stop", 1000, reason="WATCHDOG")
    history.close()
    assert history.events == [] and history.counts == {"apply": 1000, "stop": 1}
    loaded = SimHistory.load(path)
    assert len(loaded.of_kind("apply")) == 1000 and loaded.of_kind("stop")[0]["reason"] == "WATCHDOG"


def test_a_history_cut_off_mid_line_loads_up_to_the_cut(tmp_path):
    from firmware_bridge.simulator.history import SimHistory

    path = tmp_path / "history.jsonl"
    path.write_text('{"t_ns": 1, "kind": "boot"}\n{"t_ns": 2, "ki')  # a controller killed mid-write
    assert [e["kind"] for e in SimHistory.load(path).events] == ["boot"]
