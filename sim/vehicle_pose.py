"""The robot's pose from an autopilot (ArduPilot's SITL) instead of navrun's own plant: with
`navrun --sim --port mavlink:...` the world renders where the vehicle says it is, so that ArduPilot's
own steering and speed controllers are in the loop.

The vehicle is read on a MAVLink port of the world's own, beside navrun's (SITL's second port, its
TCP port + 2). Its first pose is placed at the scene's start; its motion from there is the world's,
turned by the start's heading. Between two reports (50 Hz) the pose is carried on by the velocity and
yaw rate last reported, so that a frame rendered between them is not up to 20 ms stale.
"""

import math
import socket
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

REPORT_HZ = 50  # the most a rover at its default SCHED_LOOP_RATE sends
MAX_EXTRAPOLATION_S = 0.1  # past this, a silent vehicle's pose stays where it was last reported
WORLD_SYSTEM_ID = 253  # the world's own id on the vehicle's bus


class VehiclePose:
    """x, y (m) and yaw_rad (CCW) in the world, as the body the world renders and referees."""

    strafes = False

    def __init__(
        self, address: tuple[str, int], start: tuple[float, float, float], clock: Callable[[], float] = time.monotonic
    ) -> None:
        self._clock = clock
        self._sock = socket.create_connection(address, timeout=5.0)
        self._sock.setblocking(False)
        self._mav = mavlink.MAVLink(self, WORLD_SYSTEM_ID, 190)
        self._mav.robust_parsing = True
        self._start = start
        self._anchor: tuple[float, float, float] | None = None  # the vehicle's first (north, east, yaw)
        self._ned = (0.0, 0.0, 0.0)  # north, east, yaw (NED: clockwise)
        self._rates = (0.0, 0.0, 0.0)  # their rates
        self._reported = 0.0  # when the position was last reported, on clock
        self._attitude_seen = False
        self.x, self.y, self.yaw_rad = start
        # Not known on an autopilot, whose controllers are its own: the map shows the path as held.
        self.commanded_steer_deg = 0.0
        self.commanded_speed_mps = 0.0
        self.commanded_lateral_mps = 0.0
        self.reports = 0
        for message_id in (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_ATTITUDE):
            self._mav.command_long_send(
                1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, message_id, 1e6 / REPORT_HZ, 0, 0, 0, 0, 0
            )

    def write(self, data: bytes) -> None:
        """pymavlink's writer: the interval requests."""
        self._sock.sendall(data)

    @property
    def placed(self) -> bool:
        """Whether the vehicle has reported where it is."""
        return self._anchor is not None

    def poll(self) -> None:
        """Read what the vehicle reported, and carry the pose on to now."""
        while True:
            try:
                data = self._sock.recv(65536)
            except BlockingIOError:
                break
            if not data:
                raise ConnectionError("the vehicle closed the world's MAVLink connection")
            for message in self._mav.parse_buffer(data) or []:
                self._on_message(message)
        self._place(min(self._clock() - self._reported, MAX_EXTRAPOLATION_S) if self.placed else 0.0)

    def _on_message(self, message: object) -> None:
        kind = message.get_type()  # type: ignore[attr-defined]
        north, east, yaw = self._ned
        d_north, d_east, d_yaw = self._rates
        if kind == "LOCAL_POSITION_NED":
            north, east, d_north, d_east = message.x, message.y, message.vx, message.vy  # type: ignore[attr-defined]
            self._reported = self._clock()
            self.reports += 1
        elif kind == "ATTITUDE":
            yaw, d_yaw = message.yaw, message.yawspeed  # type: ignore[attr-defined]
            self._attitude_seen = True
        else:
            return
        self._ned, self._rates = (north, east, yaw), (d_north, d_east, d_yaw)
        if self._anchor is None and kind == "LOCAL_POSITION_NED" and self._attitude_seen:
            self._anchor = self._ned

    def _place(self, ahead_s: float) -> None:
        if self._anchor is None:
            return
        (north, east, yaw), (d_north, d_east, d_yaw) = self._ned, self._rates
        north, east, yaw = north + d_north * ahead_s, east + d_east * ahead_s, yaw + d_yaw * ahead_s
        north0, east0, yaw0 = self._anchor
        sx, sy, syaw = self._start
        # NED to the world's x-y with counter-clockwise yaw: east is x and north y, before the turn
        # that puts the vehicle's first heading on the start's.
        turn = syaw - (math.pi / 2 - yaw0)
        dx, dy = east - east0, north - north0
        self.x = sx + math.cos(turn) * dx - math.sin(turn) * dy
        self.y = sy + math.sin(turn) * dx + math.cos(turn) * dy
        self.yaw_rad = syaw - (yaw - yaw0)

    def close(self) -> None:
        self._sock.close()
