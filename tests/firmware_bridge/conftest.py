import ctypes
import shutil
from dataclasses import replace

import pytest

from firmware_bridge import c_library
from firmware_bridge.protocol import Drive, encode_frame
from firmware_bridge.simulator.firmwares import FIRMWARES, FirmwareFactory
from firmware_bridge.simulator.history import SimHistory
from firmware_bridge.simulator.plants import plant_for
from profiles import load_profile

MS = 1_000_000


class FirmwareHarness:
    """Drives a firmware (the Python reference or the C library) with an explicit clock and a
    host-side sequence counter."""

    def __init__(self, profile_name: str = "scooter", firmware: FirmwareFactory = FIRMWARES["python"]) -> None:
        self.profile = load_profile(profile_name)
        self.history = SimHistory()
        self.now = 1_000 * MS
        self.firmware = firmware
        self.fw = firmware(plant_for(self.profile.plant), self.history, self.now)
        self.seq = 0
        self.out = bytearray()

    @property
    def uptime_ms(self) -> int:
        return (self.now - self.fw.boot_ns) // MS

    def send(self, message, seq: int | None = None, stamp: bool = True) -> None:
        """A DRIVE is stamped to expire ttl_ms from now on the firmware's clock, as a synced host
        would, unless stamp=False keeps the expiry it was given."""
        if stamp and isinstance(message, Drive):
            message = replace(message, expires_ms=self.uptime_ms + message.ttl_ms)
        if seq is None:
            seq, self.seq = self.seq, (self.seq + 1) & 0xFF
        self.fw.feed(encode_frame(message, seq), self.now)

    def advance(self, ms: float, step_ms: float = 1.0) -> None:
        end = self.now + round(ms * MS)
        while self.now < end:
            self.now = min(end, self.now + round(step_ms * MS))
            self.out += self.fw.tick(self.now)

    def stream(self, drive, ms: float, period_ms: float) -> None:
        """Send `drive` every period_ms for ms, ticking the firmware at 1 kHz in between."""
        elapsed = 0.0
        while elapsed < ms:
            self.send(drive)
            self.advance(period_ms)
            elapsed += period_ms

    def applies(self):
        return self.history.of_kind("apply")


@pytest.fixture(params=sorted(FIRMWARES))
def firmware(request) -> FirmwareFactory:
    """Every safety rule is checked against each implementation of the controller."""
    return FIRMWARES[request.param]


@pytest.fixture
def harness(firmware) -> FirmwareHarness:
    return FirmwareHarness(firmware=firmware)


@pytest.fixture(scope="session", params=[cc for cc in ("gcc", "clang") if shutil.which(cc)] or [None])
def c_lib(request, tmp_path_factory) -> ctypes.CDLL:
    """The C firmware library, built with -Werror by each compiler installed (a warning fails it)."""
    if request.param is None:
        pytest.skip("no C compiler here (gcc or clang)")
    library = ctypes.CDLL(str(c_library.build(request.param, tmp_path_factory.mktemp(request.param))))
    c_library.declare(library)
    return library
