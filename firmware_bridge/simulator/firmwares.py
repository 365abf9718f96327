"""The controller firmwares the simulator can run, chosen with `--firmware`: the Python reference
(simulator/reference_firmware.py) or the C library (firmware/), both behind one interface."""

from typing import Protocol

from firmware_bridge.protocol import ControllerState
from firmware_bridge.simulator.c_firmware import CFirmware
from firmware_bridge.simulator.history import SimHistory
from firmware_bridge.simulator.plants import Plant
from firmware_bridge.simulator.reference_firmware import ControllerFirmware


class Firmware(Protocol):
    state: ControllerState

    def feed(self, data: bytes, now_ns: int) -> None: ...

    def tick(self, now_ns: int) -> bytes: ...

    def trip(self, now_ns: int) -> None: ...

    def power_off(self, now_ns: int) -> None: ...


class FirmwareFactory(Protocol):
    def __call__(self, plant: Plant, history: SimHistory, boot_ns: int, version: int) -> Firmware: ...


FIRMWARES: dict[str, FirmwareFactory] = {"python": ControllerFirmware, "c": CFirmware}
DEFAULT_FIRMWARE = "python"
