"""Filtered class -> DriveCommand: the class's steering value and speeds, the profile's limits and slew."""

import math

from firmware_bridge.link import DriveCommand
from profiles.schema import Actuation, Steering


def nearest_class(steering: Steering, actuation: Actuation, steer_deg: float, speed_mps: float,
                  lateral_mps: float) -> int:  # fmt: skip
    """The class whose steering (as a share of the profile's hardest turn) and speeds (as shares of
    its speed_mps) lie nearest the command's; of two equally near, the one that turns less. The
    one rule for the class of a command: a dataset's label, a hand's steering in classes."""
    hardest = max(abs(v) for v in steering.classes_deg) or 1.0
    speed = actuation.speed_mps or 1.0
    forward, lateral = steering.speed_shares
    command = (steer_deg / hardest, speed_mps / speed, lateral_mps / speed)

    def distance(index: int) -> tuple[float, float]:
        point = (steering.classes_deg[index] / hardest, forward[index], lateral[index])
        return math.dist(point, command), abs(steering.classes_deg[index])

    return min(range(len(steering.classes_deg)), key=distance)


class Actuator:
    """Steering follows ROS REP 103 (positive turns left). Steering changes at most
    max_steer_rate_dps per second, on the way back to centre too: a hold is speed 0 with the
    steering ramped towards centre, so one stale tick never snaps the handlebar."""

    def __init__(self, steering: Steering, actuation: Actuation, period_s: float) -> None:
        self.steering = steering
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

    def by_hand(self, steer: float, throttle: float, strafe: float, in_classes: bool = False) -> DriveCommand:
        """The operator's shares (runtime/teleop/operator.py: Intent) as a command: steering of the
        profile's hardest turn, forward and sideways speed of its speed_mps, with the same limits and
        slew as the network's. in_classes: the command of the class nearest them instead, as the
        network would command it, while the hand asks to move (a stick at rest stays a stop)."""
        a = self.actuation
        hardest = min(a.max_steer_deg, max(abs(v) for v in self.steering_deg))
        speed = min(a.speed_mps, a.max_speed_mps)
        steer_deg, speed_mps, lateral_mps = steer * hardest, throttle * speed, strafe * speed
        if in_classes and (speed_mps > 0 or lateral_mps):
            return self.command(nearest_class(self.steering, a, steer_deg, speed_mps, lateral_mps))
        return DriveCommand(self._slew_to(steer_deg), speed_mps, a.ttl_ms, lateral_mps)

    def hold(self) -> DriveCommand:
        return DriveCommand(self._slew_to(0.0), 0.0, self.actuation.ttl_ms)

    def reset(self) -> None:
        """The controller zeroed its outputs (an ESTOP): the steering is centred already."""
        self._steer = 0.0

    def _slew_to(self, target_deg: float) -> float:
        self._steer += max(-self._max_step, min(self._max_step, target_deg - self._steer))
        return self._steer
