"""Plant models the simulated controller drives. Steering follows ROS REP 103: positive turns left."""

import math
from typing import Protocol

from firmware_bridge.kinematics import handlebar_yaw_rate_dps, heading_rate_target_dps
from profiles.schema import HolonomicPlant, StepperHandlebarPlant, UnicyclePlant


def _approach(value: float, target: float, max_step: float) -> float:
    return target if abs(target - value) <= max_step else value + math.copysign(max_step, target - value)


class Plant(Protocol):
    yaw_deg: float  # heading turned through since the start, counter-clockwise
    strafes: bool  # whether it moves sideways: a lateral setpoint other than 0 is refused if not

    def step(
        self, steer_target_deg: float, speed_target_mps: float, dt_s: float, lateral_target_mps: float = 0.0
    ) -> None: ...

    @property
    def steer_deg(self) -> float: ...

    @property
    def speed_mps(self) -> float: ...

    @property
    def lateral_mps(self) -> float: ...

    @property
    def encoder_counts(self) -> tuple[int, int]: ...


class _Wheels:
    """Differential encoder counts from forward speed and yaw rate."""

    def __init__(self, circumference_m: float, counts_per_rev: int, track_m: float) -> None:
        self._counts_per_m = counts_per_rev / circumference_m
        self._half_track = track_m / 2
        self.left = 0.0
        self.right = 0.0

    def advance(self, speed_mps: float, yaw_rate_dps: float, dt_s: float) -> None:
        differential = math.radians(yaw_rate_dps) * self._half_track
        self.left += (speed_mps - differential) * dt_s * self._counts_per_m
        self.right += (speed_mps + differential) * dt_s * self._counts_per_m

    @property
    def counts(self) -> tuple[int, int]:
        return int(self.left), int(self.right)


def _track_speed(speed: float, target: float, accel: float, brake: float, dt_s: float) -> float:
    slowing = abs(target) < abs(speed) or target * speed < 0
    return _approach(speed, target, (brake if slowing else accel) * dt_s)


class StepperHandlebar:
    """A stepper through a ball screw sets the handlebar angle; yaw has the paper's measured shape."""

    strafes = False
    lateral_mps = 0.0

    def __init__(self, config: StepperHandlebarPlant) -> None:
        self.config = config
        self._steps = 0.0
        self._speed = 0.0
        self.yaw_deg = 0.0
        self._wheels = _Wheels(config.wheel_circumference_m, config.counts_per_rev, config.track_m)

    def step(
        self, steer_target_deg: float, speed_target_mps: float, dt_s: float, lateral_target_mps: float = 0.0
    ) -> None:
        c = self.config
        target_deg = max(-c.travel_deg, min(c.travel_deg, steer_target_deg))
        # The driver emits whole steps, so the handlebar lands on the step grid.
        target_steps = round(target_deg * c.steps_per_deg)
        self._steps = _approach(self._steps, target_steps, c.max_step_rate_hz * dt_s)
        self._speed = _track_speed(self._speed, speed_target_mps, c.max_accel_mps2, c.brake_decel_mps2, dt_s)
        yaw_rate = handlebar_yaw_rate_dps(c, self.steer_deg, self._speed)
        self.yaw_deg += yaw_rate * dt_s
        self._wheels.advance(self._speed, yaw_rate, dt_s)

    @property
    def steer_deg(self) -> float:
        return self._steps / self.config.steps_per_deg

    @property
    def speed_mps(self) -> float:
        return self._speed

    @property
    def encoder_counts(self) -> tuple[int, int]:
        return self._wheels.counts


class Unicycle:
    """Turns a commanded heading offset into a yaw rate, limited in rate and acceleration."""

    strafes = False
    lateral_mps = 0.0

    def __init__(self, config: UnicyclePlant) -> None:
        self.config = config
        self._yaw_rate = 0.0
        self._speed = 0.0
        self.yaw_deg = 0.0
        self._wheels = _Wheels(config.wheel_circumference_m, config.counts_per_rev, config.track_m)

    def step(
        self, steer_target_deg: float, speed_target_mps: float, dt_s: float, lateral_target_mps: float = 0.0
    ) -> None:
        c = self.config
        rate_target = heading_rate_target_dps(c, steer_target_deg)
        self._yaw_rate = _approach(self._yaw_rate, rate_target, c.max_yaw_accel_dps2 * dt_s)
        self._speed = _track_speed(self._speed, speed_target_mps, c.max_accel_mps2, c.brake_decel_mps2, dt_s)
        self.yaw_deg += self._yaw_rate * dt_s
        self._wheels.advance(self._speed, self._yaw_rate, dt_s)

    @property
    def steer_deg(self) -> float:
        """The heading offset the current yaw rate realises."""
        return self._yaw_rate / self.config.heading_gain_per_s

    @property
    def speed_mps(self) -> float:
        return self._speed

    @property
    def encoder_counts(self) -> tuple[int, int]:
        return self._wheels.counts


class Holonomic(Unicycle):
    """A unicycle that also strafes; the encoders count the forward and turning motion only."""

    strafes = True

    def __init__(self, config: HolonomicPlant) -> None:
        super().__init__(config)
        self._lateral = 0.0

    def step(
        self, steer_target_deg: float, speed_target_mps: float, dt_s: float, lateral_target_mps: float = 0.0
    ) -> None:
        super().step(steer_target_deg, speed_target_mps, dt_s)
        c = self.config
        self._lateral = _track_speed(self._lateral, lateral_target_mps, c.max_accel_mps2, c.brake_decel_mps2, dt_s)

    @property
    def lateral_mps(self) -> float:  # type: ignore[override]
        return self._lateral


def plant_for(config: StepperHandlebarPlant | UnicyclePlant | HolonomicPlant) -> Plant:
    if isinstance(config, StepperHandlebarPlant):
        return StepperHandlebar(config)
    if isinstance(config, HolonomicPlant):
        return Holonomic(config)
    return Unicycle(config)
