"""The profile schema: frozen dataclasses the TOML is validated into. Standard library only.

Steering follows ROS REP 103: positive is counter-clockwise (a left turn), in degrees.
"""

from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class Steering:
    # Steering value of each class index, in degrees; index order is the network's output order.
    classes_deg: tuple[float, ...]


@dataclass(frozen=True)
class Actuation:
    speed_mps: float  # speed commanded while the network drives
    max_speed_mps: float  # the host never commands more than this
    max_steer_deg: float  # the host clips steering to +-this before sending
    ttl_ms: int  # how long the controller may act on one DRIVE; <= 200 by protocol, > one period


@dataclass(frozen=True)
class Link:
    url: str = "sim://"  # pyserial URL: /dev/ttyUSB0, a pty path, loop://, socket://host:port
    baud: int = 115200
    telemetry_timeout_ms: int = 300  # link is down after this much telemetry silence
    write_timeout_ms: float = 2.0  # a write never blocks the loop longer than this
    ack_timeout_ms: int = 100  # unacknowledged commands older than this are flushed, not queued
    reconnect_min_ms: int = 50  # first reconnect backoff; doubles up to reconnect_max_ms
    reconnect_max_ms: int = 1000


@dataclass(frozen=True)
class StepperHandlebarPlant:
    """Ball-screw stepper on the handlebar of a self-balancing scooter (002_e03da93321323334.txt)."""

    kind: Literal["stepper_handlebar"]
    steps_per_deg: float  # stepper steps per degree of handlebar angle through the ball screw
    max_step_rate_hz: float  # the stepper driver's top pulse rate
    travel_deg: float  # mechanical end stops at +-this
    deadband_deg: float  # no yaw within +-this handlebar angle
    linear_limit_deg: float  # yaw rate proportional to angle up to here, flattening beyond
    yaw_gain_dps_per_deg: float  # yaw rate per degree past the dead band, at nominal_speed_mps
    saturated_gain_ratio: float  # slope beyond linear_limit_deg relative to the linear slope
    nominal_speed_mps: float  # speed at which yaw_gain_dps_per_deg was measured
    max_accel_mps2: float
    brake_decel_mps2: float
    wheel_circumference_m: float
    counts_per_rev: int
    track_m: float


@dataclass(frozen=True)
class UnicyclePlant:
    """A wheeled robot that turns on the spot or while driving (000_f9af2950c2ee09f5.txt)."""

    kind: Literal["unicycle"]
    heading_gain_per_s: float  # yaw rate setpoint = gain * commanded heading offset
    max_yaw_rate_dps: float
    max_yaw_accel_dps2: float
    max_accel_mps2: float
    brake_decel_mps2: float
    wheel_circumference_m: float
    counts_per_rev: int
    track_m: float


@dataclass(frozen=True)
class Profile:
    name: str
    description: str
    rate_hz: float  # control loop rate
    steering: Steering
    actuation: Actuation
    plant: StepperHandlebarPlant | UnicyclePlant  # what the simulated controller emulates
    link: Link = Link()

    @property
    def period_ns(self) -> int:
        return round(1e9 / self.rate_hz)
