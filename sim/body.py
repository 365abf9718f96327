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
        # What the controller last asked of the plant
        self.commanded_steer_deg = 0.0
        self.commanded_speed_mps = 0.0
        self.commanded_lateral_mps = 0.0
        self.strafes = plant.strafes

    @property
    def yaw_rad(self) -> float:
        return self._start_yaw + math.radians(self._plant.yaw_deg)

    @property
    def yaw_deg(self) -> float:
        return self._plant.yaw_deg

    def step(
        self, steer_target_deg: float, speed_target_mps: float, dt_s: float, lateral_target_mps: float = 0.0
    ) -> None:
        self.commanded_steer_deg = steer_target_deg
        self.commanded_speed_mps = speed_target_mps
        self.commanded_lateral_mps = lateral_target_mps
        plant = self._plant
        yaw_before, speed_before, lateral_before = self.yaw_rad, plant.speed_mps, plant.lateral_mps
        plant.step(steer_target_deg, speed_target_mps, dt_s, lateral_target_mps)
        # The step's mean heading and speeds: at 1 ms steps the error is far below a millimetre.
        heading = (yaw_before + self.yaw_rad) / 2
        forward = (speed_before + plant.speed_mps) / 2 * dt_s
        sideways = (lateral_before + plant.lateral_mps) / 2 * dt_s
        self.x += forward * math.cos(heading) - sideways * math.sin(heading)
        self.y += forward * math.sin(heading) + sideways * math.cos(heading)

    @property
    def steer_deg(self) -> float:
        return self._plant.steer_deg

    @property
    def speed_mps(self) -> float:
        return self._plant.speed_mps

    @property
    def lateral_mps(self) -> float:
        return self._plant.lateral_mps

    @property
    def encoder_counts(self) -> tuple[int, int]:
        return self._plant.encoder_counts
