"""The expert that labels training frames: the steering class a robot at a pose should command.

Both experts aim at a point LOOKAHEAD_M ahead along the centreline (pure pursuit), so the label
depends on where the robot stands relative to the course, which its camera sees. In a corridor
the aim is the farthest centreline point within that distance that the robot can see past the
walls (`Expert.aim_s_m`):
- spherical: the class nearest the heading offset to that point, the quantity "Uncalibrated Spherical Images"
  labels, which is why rotating the image by k classes shifts the label by k;
- scooter: the handlebar angle whose yaw rate, through the plant's measured shape, follows the
  pure-pursuit arc to that point, as the class nearest it.

The goal profile's expert has no course to follow: GoalExpert moves a holonomic base towards a
pose, one of its moves at a time, turning by what its view shows of the goal's.
"""

import math

import numpy as np

from profiles import Profile
from profiles.schema import StepperHandlebarPlant
from sim.course import SAMPLE_M, wrap_rad
from sim.rays import cast
from sim.room import pose_error
from sim.scene import Scene

LOOKAHEAD_M = {"trail": 1.5, "corridor": 3.5, "maze": 1.0}
# How near a wall the line of sight to a corridor's aim point may pass, and the nearest aim. With a
# fixed 2.5 m aim the expert began a turn out of an S-bend only once the wall ahead filled the
# view, so the frames of those ticks could not say which way to go; a model trained on a fixed
# 3.5 m aim cut the inside corner where two corners come close together (profiles/scooter.md).
SIGHT_CLEARANCE_M = {"corridor": 0.4}
NEAREST_AIM_M = 2.5
AIM_STEP_M = 0.25


class Expert:
    def __init__(self, profile: Profile, scene: Scene) -> None:
        self.profile = profile
        self.track = scene.track
        self.half_width_m = scene.half_width_m
        self.classes_deg = np.array(profile.steering.classes_deg)
        self.lookahead_m = LOOKAHEAD_M[profile.world.kind]
        self.sight_clearance_m = SIGHT_CLEARANCE_M.get(profile.world.kind)

    def class_at(self, x: float, y: float, yaw: float) -> int:
        return int(np.abs(self.classes_deg - self.steering_deg(x, y, yaw)).argmin())

    def steering_deg(self, x: float, y: float, yaw: float) -> float:
        """The steering, before it is quantised to a class: a heading offset, or a handlebar angle."""
        place = self.track.locate(x, y)
        tx, ty = self.track.point_at(self.aim_s_m(x, y, place.s_m, abs(place.lateral_m)))
        bearing = wrap_rad(math.atan2(ty - y, tx - x) - yaw)
        plant = self.profile.plant
        if isinstance(plant, StepperHandlebarPlant):
            return self._handlebar_deg(plant, bearing, max(NEAREST_AIM_M, math.hypot(tx - x, ty - y)))
        return math.degrees(bearing)

    def aim_s_m(self, x: float, y: float, s_m: float, off_centre_m: float) -> float:
        """Where along the course to aim from (x, y), nearest the centreline at s_m: LOOKAHEAD_M
        ahead, or, in a corridor, the farthest point up to that whose line of sight from the robot
        keeps SIGHT_CLEARANCE_M from the walls (or comes no nearer them than the robot already is)."""
        if self.sight_clearance_m is None:
            return s_m + self.lookahead_m
        track = self.track
        allowed = max(self.half_width_m - self.sight_clearance_m, off_centre_m)
        near = track.points[
            np.searchsorted(track.s, s_m - self.half_width_m) : np.searchsorted(
                track.s, s_m + self.lookahead_m + self.half_width_m
            )
        ]
        for ahead in np.arange(self.lookahead_m, NEAREST_AIM_M, -AIM_STEP_M):
            target = track.point_at(s_m + ahead)
            steps = np.linspace(0.0, 1.0, max(2, int(ahead / SAMPLE_M)))[:, None]  # as finely as the centreline
            sight = (x, y) + steps * (target - (x, y))
            off_centre = np.sqrt(((sight[:, None, :] - near[None, :, :]) ** 2).sum(axis=2).min(axis=1))
            if off_centre.max() <= allowed:
                return s_m + float(ahead)
        return s_m + NEAREST_AIM_M

    def _handlebar_deg(self, plant: StepperHandlebarPlant, bearing: float, distance_m: float) -> float:
        """Invert the plant's yaw-rate shape for the pure-pursuit turn rate 2 v sin(bearing) / L, L
        the distance to the aim point."""
        speed = self.profile.actuation.speed_mps
        rate_dps = math.degrees(2 * speed * math.sin(bearing) / distance_m)
        per_deg = plant.yaw_gain_dps_per_deg * speed / plant.nominal_speed_mps
        needed = abs(rate_dps) / per_deg  # degrees past the dead band, at the linear slope
        linear_span = plant.linear_limit_deg - plant.deadband_deg
        if needed <= linear_span:
            angle = plant.deadband_deg + needed if needed > 0 else 0.0
        else:
            angle = plant.linear_limit_deg + (needed - linear_span) / plant.saturated_gain_ratio
        return math.copysign(min(angle, plant.travel_deg), rate_dps)


class GoalExpert:
    """The move towards a goal pose, one of the profile's moves at a time: turn while the point the
    goal's view is centred on (where the goal camera's axis meets a wall or cabinet) is more than
    TURN_DEG to one side, then close the larger of the distances ahead and to the side.

    Turning by that point, not by the heading error, is what the views show: a robot standing to
    one side of the goal sees its view's content shifted sideways even when it faces the goal's
    way, by more the nearer the content is, and a turn shifts it alike. The pose error alone asks
    the network to tell a turn from a sideways offset by parallax, which in these rooms is small;
    labelled by it, the network turned left and right in turn about a heading 10 to 15 degrees off
    the goal's (profiles/goal.md). At the goal's place the two agree, so this expert still ends
    facing the goal's way. The moves are the profile's classes, found by what each does (its
    forward and sideways speed shares, and which way it steers), so the expert follows the
    profile's class order."""

    TURN_DEG = 10.0  # three columns of the network's 19, and inside the goal's 15 degrees

    def __init__(self, profile: Profile) -> None:
        forward, lateral = profile.steering.speed_shares
        turn = np.sign(profile.steering.classes_deg) * (np.abs(np.array(forward)) + np.abs(np.array(lateral)) == 0)
        self._moves = np.stack([forward, lateral, turn], axis=1)  # (classes, 3)

    def class_at(self, pose: tuple[float, float, float], goal: tuple[float, float, float], walls: np.ndarray) -> int:
        """walls: the room's wall and cabinet faces (S, 2, 2), which the goal's view is of."""
        ahead, left, _ = pose_error(pose, goal)
        aim_x, aim_y = view_centre(goal, walls)
        bearing = wrap_rad(math.atan2(aim_y - pose[1], aim_x - pose[0]) - pose[2])
        if abs(math.degrees(bearing)) > self.TURN_DEG:
            wanted = (0.0, 0.0, math.copysign(1.0, bearing))
        elif abs(ahead) >= abs(left):
            wanted = (math.copysign(1.0, ahead), 0.0, 0.0)
        else:
            wanted = (0.0, math.copysign(1.0, left), 0.0)
        return int((self._moves @ np.array(wanted)).argmax())


def view_centre(pose: tuple[float, float, float], walls: np.ndarray) -> tuple[float, float]:
    """Where the camera's axis from pose meets the nearest wall face ahead of it."""
    x, y, yaw = pose
    t, s, _ = cast(x, y, np.array([yaw]), walls)
    with np.errstate(invalid="ignore"):
        ahead = np.where((t > 0) & (s >= 0) & (s <= 1), t, np.inf)
    distance = float(ahead.min())
    if not math.isfinite(distance):
        raise ValueError(f"no wall ahead of the pose {pose}: a room's walls close it all round")
    return x + distance * math.cos(yaw), y + distance * math.sin(yaw)
