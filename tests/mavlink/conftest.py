"""ArduPilot's own Rover firmware (SITL) for the MAVLink tests: a fresh vehicle per test, and a ground
station beside navrun that watches it and plays the person with the RC transmitter."""

import itertools
import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from firmware_bridge.mavlink.sitl import GroundStation, Sitl, sitl_folder

SITL = sitl_folder(Path(__file__).resolve().parents[3] / "shared" / "sitl")
_instances = itertools.count()
MODE_MANUAL, MODE_LOITER, MODE_GUIDED = 0, 5, 15


def _instance() -> int:
    """Ports of their own per xdist worker and per test: -I N moves every port by 10 N."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0").removeprefix("gw")
    return 1 + int(worker or 0) * 50 + next(_instances) % 50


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
    """With its EKF and arming checks as on a real vehicle: arming is refused for its first 25 s."""
    yield from _started(guard=True, fast_start=False)


@pytest.fixture
def ground_station(rover: Sitl) -> Iterator[GroundStation]:
    station = GroundStation(rover.operator_address)
    try:
        yield station
    finally:
        station.close()
