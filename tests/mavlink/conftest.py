"""ArduPilot's own Rover firmware (SITL) for the MAVLink tests: a fresh vehicle per test, and a ground
station beside navrun that watches it and plays the person with the RC transmitter."""

import itertools
import math
import os
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from firmware_bridge.mavlink.sitl import Sitl, sitl_folder

SITL = sitl_folder(Path(__file__).resolve().parents[3] / "shared" / "sitl")
_instances = itertools.count()
MODE_MANUAL, MODE_LOITER, MODE_GUIDED = 0, 5, 15


def _instance() -> int:
    """Ports of their own per xdist worker and per test: -I N moves every port by 10 N."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0").removeprefix("gw")
    return 1 + int(worker or 0) * 50 + next(_instances) % 50


class GroundStation:
    """A MAVLink client on the vehicle's second port: what the vehicle did, as it reports it."""

    def __init__(self, address: tuple[str, int]) -> None:
        from pymavlink import mavutil

        self.mavlink = mavutil.mavlink
        self.connection = mavutil.mavlink_connection(f"tcp:{address[0]}:{address[1]}", source_system=252)
        self.texts: list[str] = []
        self.mode = -1
        self.armed = False
        self.speed = 0.0
        self.position = (0.0, 0.0)
        self.connection.mav.command_long_send(
            1,
            1,
            self.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
            0,
            self.mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
            50_000,
            0,
            0,
            0,
            0,
            0,
        )

    def pump(self, seconds: float = 0.0) -> None:
        end = time.monotonic() + seconds
        while True:
            message = self.connection.recv_match(blocking=seconds > 0, timeout=0.05)
            if message is None:
                if time.monotonic() >= end:
                    return
                continue
            kind = message.get_type()
            if message.get_srcSystem() != 1 or message.get_srcComponent() != 1:
                continue
            if kind == "HEARTBEAT":
                self.mode, self.armed = message.custom_mode, bool(message.base_mode & 128)
            elif kind == "STATUSTEXT":
                self.texts.append(message.text)
            elif kind == "LOCAL_POSITION_NED":
                self.speed = math.hypot(message.vx, message.vy)
                self.position = (message.x, message.y)

    def wait_for(self, condition, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.pump(0.05)
            if condition():
                return True
        return False

    def set_mode(self, mode: int) -> None:
        self.connection.mav.command_long_send(1, 1, self.mavlink.MAV_CMD_DO_SET_MODE, 0, 1, mode, 0, 0, 0, 0, 0)

    def close(self) -> None:
        self.connection.close()


def _started(guard: bool, fast_start: bool = True) -> Iterator[Sitl]:
    if SITL is None:
        pytest.skip("ArduPilot's Rover SITL is not here (../shared/sitl or $NAVRUN_SITL)")
    sitl = Sitl(SITL, _instance(), guard=guard, fast_start=fast_start).start()
    try:
        yield sitl
    finally:
        sitl.stop()


@pytest.fixture
def rover() -> Iterator[Sitl]:
    """A fresh rover with navrun's guard script running on it."""
    yield from _started(guard=True)


@pytest.fixture
def rover_without_guard() -> Iterator[Sitl]:
    yield from _started(guard=False)


@pytest.fixture
def rover_not_ready() -> Iterator[Sitl]:
    """With its EKF and arming checks as on a real vehicle: GUIDED is refused for its first 25 s."""
    yield from _started(guard=True, fast_start=False)


@pytest.fixture
def ground_station(rover: Sitl) -> Iterator[GroundStation]:
    station = GroundStation(rover.operator_address)
    try:
        yield station
    finally:
        station.close()
