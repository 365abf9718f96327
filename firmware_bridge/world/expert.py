"""The expert that labels training frames: the steering class a robot at a pose should command.

Both experts aim at a point LOOKAHEAD_M ahead along the centreline (pure pursuit), so the label
depends on where the robot stands relative to the course, which its camera sees:
- spherical: the class nearest the heading offset to that point, the quantity 000_f9af2950c2ee09f5.txt
  labels, which is why rotating the image by k classes shifts the label by k;
- scooter: the handlebar angle whose yaw rate, through the plant's measured shape, follows the
  pure-pursuit arc to that point, as the class nearest it.
"""

import math

import numpy as np

from firmware_bridge.world.course import Track, wrap_rad
from profiles import Profile
from profiles.schema import StepperHandlebarPlant

LOOKAHEAD_M = {"trail": 1.5, "corridor": 2.5, "maze": 1.0}


class Expert:
    def __init__(self, profile: Profile, track: Track) -> None:
        self.profile = profile
        self.track = track
        self.classes_deg = np.array(profile.steering.classes_deg)
        self.lookahead_m = LOOKAHEAD_M[profile.world.kind]

    def class_at(self, x: float, y: float, yaw: float) -> int:
        place = self.track.locate(x, y)
        tx, ty = self.track.point_at(place.s_m + self.lookahead_m)
        bearing = wrap_rad(math.atan2(ty - y, tx - x) - yaw)
        plant = self.profile.plant
        if isinstance(plant, StepperHandlebarPlant):
            target_deg = self._handlebar_deg(plant, bearing)
        else:
            target_deg = math.degrees(bearing)
        return int(np.abs(self.classes_deg - target_deg).argmin())

    def _handlebar_deg(self, plant: StepperHandlebarPlant, bearing: float) -> float:
        """Invert the plant's yaw-rate shape for the pure-pursuit turn rate 2 v sin(bearing) / L."""
        speed = self.profile.actuation.speed_mps
        rate_dps = math.degrees(2 * speed * math.sin(bearing) / self.lookahead_m)
        per_deg = plant.yaw_gain_dps_per_deg * speed / plant.nominal_speed_mps
        needed = abs(rate_dps) / per_deg  # degrees past the dead band, at the linear slope
        linear_span = plant.linear_limit_deg - plant.deadband_deg
        if needed <= linear_span:
            angle = plant.deadband_deg + needed if needed > 0 else 0.0
        else:
            angle = plant.linear_limit_deg + (needed - linear_span) / plant.saturated_gain_ratio
        return math.copysign(min(angle, plant.travel_deg), rate_dps)
