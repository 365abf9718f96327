"""Filtered class -> DriveCommand: the class's steering value and speeds, the profile's limits and slew."""

from firmware_bridge.link import DriveCommand
from profiles.schema import Actuation, Steering


class Actuator:
    """Steering follows ROS REP 103 (positive turns left). Steering changes at most
    max_steer_rate_dps per second, on the way back to centre too: a hold is speed 0 with the
    steering ramped towards centre, so one stale tick never snaps the handlebar."""

    def __init__(self, steering: Steering, actuation: Actuation, period_s: float) -> None:
        self.steering_deg = steering.classes_deg
        speed = min(actuation.speed_mps, actuation.max_speed_mps)
        forward, lateral = steering.speed_shares
        self._speeds = [(speed * f, speed * s) for f, s in zip(forward, lateral, strict=True)]
        self.actuation = actuation
        self._max_step = actuation.max_steer_rate_dps * period_s
        self._steer = 0.0

    def command(self, class_index: int) -> DriveCommand:
        a = self.actuation
        target = max(-a.max_steer_deg, min(a.max_steer_deg, self.steering_deg[class_index]))
        speed, lateral = self._speeds[class_index]
        return DriveCommand(self._slew_to(target), speed, a.ttl_ms, lateral)

    def by_hand(self, steer: float, throttle: float, strafe: float) -> DriveCommand:
        """The operator's shares (runtime/teleop/operator.py: Intent) as a command: steering of the
        profile's hardest turn, forward and sideways speed of its speed_mps, with the same limits and
        slew as the network's."""
        a = self.actuation
        hardest = min(a.max_steer_deg, max(abs(v) for v in self.steering_deg))
        speed = min(a.speed_mps, a.max_speed_mps)
        return DriveCommand(self._slew_to(steer * hardest), throttle * speed, a.ttl_ms, strafe * speed)

    def hold(self) -> DriveCommand:
        return DriveCommand(self._slew_to(0.0), 0.0, self.actuation.ttl_ms)

    def reset(self) -> None:
        """The controller zeroed its outputs (an ESTOP): the steering is centred already."""
        self._steer = 0.0

    def _slew_to(self, target_deg: float) -> float:
        self._steer += max(-self._max_step, min(self._max_step, target_deg - self._steer))
        return self._steer
