"""What a profile's steering means as a yaw rate: the one model that the simulated plants and the
MAVLink backend share, so that a model drives alike on navrun's own plant and on an autopilot.
Steering follows ROS REP 103: positive turns left."""

import math

from profiles.schema import HolonomicPlant, StepperHandlebarPlant, UnicyclePlant

PlantConfig = StepperHandlebarPlant | UnicyclePlant | HolonomicPlant


def handlebar_yaw_rate_dps(config: StepperHandlebarPlant, handlebar_deg: float, speed_mps: float) -> float:
    """The scooter's measured shape ("Self-Balancing Steering"): no yaw within the dead band,
    proportional to the angle up to the linear limit, flatter beyond; in proportion to speed."""
    past_deadband = max(0.0, min(abs(handlebar_deg), config.linear_limit_deg) - config.deadband_deg)
    beyond_linear = max(0.0, abs(handlebar_deg) - config.linear_limit_deg)
    magnitude = config.yaw_gain_dps_per_deg * (past_deadband + config.saturated_gain_ratio * beyond_linear)
    return math.copysign(magnitude, handlebar_deg) * speed_mps / config.nominal_speed_mps


def heading_rate_target_dps(config: UnicyclePlant, heading_offset_deg: float) -> float:
    """A heading offset's yaw-rate setpoint: gain times the offset, within the plant's limit."""
    rate = config.heading_gain_per_s * heading_offset_deg
    return max(-config.max_yaw_rate_dps, min(config.max_yaw_rate_dps, rate))


def yaw_rate_target_dps(config: PlantConfig, steer_deg: float, speed_mps: float) -> float:
    """The yaw rate a steering command asks for, once the plant has settled at speed_mps."""
    if isinstance(config, StepperHandlebarPlant):
        handlebar = max(-config.travel_deg, min(config.travel_deg, steer_deg))
        return handlebar_yaw_rate_dps(config, handlebar, speed_mps)
    return heading_rate_target_dps(config, steer_deg)
