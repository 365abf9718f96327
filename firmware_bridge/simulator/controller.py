"""Runs the emulated firmware on a pty at 1 kHz, with the faults of a FaultSpec applied on the wire."""

import random
import time
from collections.abc import Callable
from pathlib import Path

from firmware_bridge.faults import ByteCorruptor, DelayLine, FaultSpec, Window
from firmware_bridge.protocol import PROTOCOL_VERSION
from firmware_bridge.ratekeeper import Overrun, Ratekeeper
from firmware_bridge.simulator.firmwares import Firmware, FirmwareFactory
from firmware_bridge.simulator.history import SimHistory
from firmware_bridge.simulator.plants import Plant, plant_for
from firmware_bridge.simulator.pty_port import PtyPort
from firmware_bridge.simulator.reference_firmware import MS, ControllerFirmware
from profiles.schema import Profile

TICK_NS = 1 * MS
STALL_NOTED_NS = 5 * TICK_NS  # a gap between ticks this long goes into the history
BOOT_DELAY_NS = 50 * MS  # after a reset the controller is silent and deaf while it boots


class SimulatedController:
    def __init__(
        self,
        profile: Profile,
        link_path: Path,
        faults: FaultSpec | None = None,
        seed: int = 0,
        epoch_ns: int | None = None,
        clock: Callable[[], int] = time.monotonic_ns,
        plant: Plant | None = None,
        history: SimHistory | None = None,
        firmware: FirmwareFactory = ControllerFirmware,
    ) -> None:
        """plant: what the firmware drives; by default the profile's, standing still.
        history: where its events go; by default kept in memory, which only a short run can afford.
        firmware: which implementation of the controller runs; each reset boots a new one of it."""
        self.faults = faults or FaultSpec()
        self.clock = clock
        self.epoch_ns = clock() if epoch_ns is None else epoch_ns
        self.history = SimHistory() if history is None else history
        self.plant = plant or plant_for(profile.plant)
        self.port = PtyPort(link_path)
        rng = random.Random(seed)
        f = self.faults
        # Duplicates and replays are of the host's frames: they are what could drive the plant.
        self.rx_noise = ByteCorruptor(
            f.flip, f.drop, f.garbage, random.Random(rng.getrandbits(64)), f.duplicate, f.replay
        )
        self.tx_noise = ByteCorruptor(f.flip, f.drop, f.garbage, random.Random(rng.getrandbits(64)))
        jitter_ns = round(f.jitter_ms * MS)
        self.rx_delay = DelayLine(round(f.latency_ms * MS), jitter_ns, random.Random(rng.getrandbits(64)))
        self.tx_delay = DelayLine(round(f.latency_ms * MS), jitter_ns, random.Random(rng.getrandbits(64)))
        self._version = f.version or PROTOCOL_VERSION
        self._firmware_factory = firmware
        self.firmware: Firmware | None = self._boot(self.clock())
        self._boot_at_ns = 0
        self._pending_resets = sorted(f.reset)
        self._pending_trips = sorted(f.trip)
        self._stopping = False
        self._active_windows: set[str] = set()  # the stall and burst windows in force

    @property
    def link_path(self) -> Path:
        return self.port.link_path

    def start(self) -> None:
        self.port.open()

    def stop(self) -> None:
        self._stopping = True

    def close(self) -> None:
        self.port.close()

    def run(self, duration_s: float | None = None) -> None:
        """Tick until stop() or duration_s after the epoch; absolute deadlines, so no drift.

        Like firmware polling a UART DMA buffer, input is read on the tick rather than woken by:
        waking this process on every host write would bill the host for the wake-up.
        """
        # Rebased when it overran: a device keeps its own time, and a burst of late ticks would
        # read the pty several times in a row for nothing.
        keeper = Ratekeeper(TICK_NS, clock=self.clock, overrun=Overrun.REBASE)
        release, _ = keeper.wait()
        last_step_ns = release
        end_ns = None if duration_s is None else self.epoch_ns + round(duration_s * 1e9)
        while not self._stopping and (end_ns is None or release < end_ns):
            step_ns = self.clock()
            if step_ns - last_step_ns >= STALL_NOTED_NS:
                # The process was not scheduled: what it then does late is the machine's doing.
                self.history.record("stall_seen", step_ns, since_ns=last_step_ns)
            last_step_ns = step_ns
            self.step()
            release, _ = keeper.wait()

    def step(self) -> None:
        """One tick. What is read is stamped with a time taken after the read returned, so nothing
        the host wrote can be recorded as arriving before the host's own (pre-write) send time."""
        scheduled_ns = self.clock()
        self._apply_schedule(scheduled_ns, (scheduled_ns - self.epoch_ns) / 1e9)
        received = b""
        if self.port.is_open and not self._stalled(scheduled_ns):
            received = self.port.read_available()
        now_ns = self.clock()
        # In a burst the line holds everything, both ways, and lets it all go when the burst ends.
        holding = self._in(self.faults.burst, now_ns)
        self.rx_delay.push(now_ns, self.rx_noise.apply(received))
        incoming = b"" if holding else self.rx_delay.pop_ready(now_ns)
        if self.firmware is None and now_ns >= self._boot_at_ns:
            self.firmware = self._boot(now_ns)
        if self.firmware is not None:
            if self._version == PROTOCOL_VERSION:  # firmware of another version discards every frame of this one
                self.firmware.feed(incoming, now_ns)
            self.tx_delay.push(now_ns, self.tx_noise.apply(self.firmware.tick(now_ns)))
        if not holding:
            self.port.write(self.tx_delay.pop_ready(now_ns))

    def _boot(self, now_ns: int) -> Firmware:
        return self._firmware_factory(self.plant, self.history, now_ns, self._version)

    def _stalled(self, now_ns: int) -> bool:
        return self._in(self.faults.stall, now_ns)

    def _in(self, windows: tuple[Window, ...], now_ns: int) -> bool:
        t_s = (now_ns - self.epoch_ns) / 1e9
        return any(window.contains(t_s) for window in windows)

    def _apply_schedule(self, now_ns: int, t_s: float) -> None:
        unplugged = self._in(self.faults.disconnect, now_ns)
        if unplugged and self.port.is_open:
            self.port.close()
            self.rx_delay.clear()
            self.tx_delay.clear()
            self.history.record("fault", now_ns, fault="disconnect")
        elif not unplugged and not self.port.is_open:
            self.port.open()
            self.history.record("fault", now_ns, fault="reconnect")
        if self._pending_resets and t_s >= self._pending_resets[0]:
            self._pending_resets.pop(0)
            if self.firmware is not None:
                self.firmware.power_off(now_ns)
            self.history.record("fault", now_ns, fault="reset")
            self.firmware = None
            self._boot_at_ns = now_ns + BOOT_DELAY_NS
        if self._pending_trips and t_s >= self._pending_trips[0]:
            self._pending_trips.pop(0)
            self.history.record("fault", now_ns, fault="trip")
            if self.firmware is not None:
                self.firmware.trip(now_ns)
        for kind in ("stall", "burst"):
            active = self._in(getattr(self.faults, kind), now_ns)
            if active != (kind in self._active_windows):
                self.history.record("fault", now_ns, fault=kind if active else f"{kind}_end")
                self._active_windows ^= {kind}
