"""The world placed where an autopilot reports itself: its first pose at the scene's start, its
motion from there turned onto the start's heading."""

import math
import socket
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.vehicle_pose import VehiclePose


class Autopilot:
    """The far end of the world's MAVLink connection: sends what a rover would report."""

    def __init__(self) -> None:
        self.server = socket.create_server(("127.0.0.1", 0))
        self.encoder = mavlink.MAVLink(None, 1, 1)
        self.peer: socket.socket | None = None

    @property
    def address(self) -> tuple[str, int]:
        return self.server.getsockname()

    def accept(self) -> None:
        self.peer, _ = self.server.accept()

    def report(self, north: float, east: float, yaw: float, v_north: float = 0.0, v_east: float = 0.0) -> None:
        assert self.peer is not None
        attitude = self.encoder.attitude_encode(0, 0.0, 0.0, yaw, 0.0, 0.0, 0.0)
        position = self.encoder.local_position_ned_encode(0, north, east, 0.0, v_north, v_east, 0.0)
        self.peer.sendall(attitude.pack(self.encoder) + position.pack(self.encoder))


def polled(pose: VehiclePose, until: callable) -> None:
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        pose.poll()
        if until():
            return
        time.sleep(0.001)
    raise AssertionError("the reports did not arrive")


def test_the_first_report_is_the_start_and_motion_is_turned_onto_its_heading():
    autopilot = Autopilot()
    start = (10.0, 5.0, math.pi / 2)  # the world's start: facing +y
    pose = VehiclePose(autopilot.address, start)
    autopilot.accept()
    try:
        # The vehicle starts at north 3, east 4, heading east (NED yaw pi/2).
        autopilot.report(3.0, 4.0, math.pi / 2)
        polled(pose, lambda: pose.placed)
        assert (pose.x, pose.y, pose.yaw_rad) == pytest.approx(start, abs=1e-6)
        # 2 m east, its heading: 2 m along the start's heading, +y in the world.
        autopilot.report(3.0, 6.0, math.pi / 2)
        polled(pose, lambda: pose.reports == 2)
        assert (pose.x, pose.y) == pytest.approx((10.0, 7.0), abs=1e-6)
        # It turns 90 degrees clockwise (NED yaw pi): in the world, the yaw falls by pi/2.
        autopilot.report(3.0, 6.0, math.pi)
        polled(pose, lambda: pose.reports == 3)
        assert pose.yaw_rad == pytest.approx(0.0, abs=1e-6)  # MAVLink carries float32
    finally:
        pose.close()


def test_between_reports_the_pose_is_carried_on_by_the_velocity_for_a_while():
    autopilot, now = Autopilot(), [100.0]
    pose = VehiclePose(autopilot.address, (0.0, 0.0, 0.0), clock=lambda: now[0])
    autopilot.accept()
    try:
        autopilot.report(0.0, 0.0, math.pi / 2, v_east=1.0)  # heading east at 1 m/s: +x in this world
        polled(pose, lambda: pose.placed)
        now[0] += 0.05
        pose.poll()
        assert pose.x == pytest.approx(0.05)
        now[0] += 0.2
        pose.poll()
        assert pose.x == pytest.approx(0.1)  # a silent vehicle is not carried on past 0.1 s
    finally:
        pose.close()
