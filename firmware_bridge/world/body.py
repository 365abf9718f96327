"""The robot's pose in the world, moved only by the plant the simulated controller drives."""

import math

from firmware_bridge.simulator.plants import Plant


class Body:
    """A Plant that also integrates where it is: the firmware steps it, and the world reads the pose."""

    def __init__(self, plant: Plant, x: float, y: float, yaw_rad: float) -> None:
        self._plant = plant
        self._start_yaw = yaw_rad
        self.x = x
        self.y = y
        self.commanded_steer_deg = 0.0  # what the controller last asked of the plant

    @property
    def yaw_rad(self) -> float:
        return self._start_yaw + math.radians(self._plant.yaw_deg)

    @property
    def yaw_deg(self) -> float:
        return self._plant.yaw_deg

    def step(self, steer_target_deg: float, speed_target_mps: float, dt_s: float) -> None:
        self.commanded_steer_deg = steer_target_deg
        yaw_before, speed_before = self.yaw_rad, self._plant.speed_mps
        self._plant.step(steer_target_deg, speed_target_mps, dt_s)
        # The step's mean heading and speed: at 1 ms steps the error is far below a millimetre.
        heading = (yaw_before + self.yaw_rad) / 2
        distance = (speed_before + self._plant.speed_mps) / 2 * dt_s
        self.x += distance * math.cos(heading)
        self.y += distance * math.sin(heading)

    @property
    def steer_deg(self) -> float:
        return self._plant.steer_deg

    @property
    def speed_mps(self) -> float:
        return self._plant.speed_mps

    @property
    def encoder_counts(self) -> tuple[int, int]:
        return self._plant.encoder_counts
