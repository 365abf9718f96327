"""A front-facing stereo depth camera like the RealSense D415, rendered by casting one ray per
image column against the world's vertical walls ("Self-Balancing Steering").

The world is walls on a flat floor under a flat ceiling, so the depth of a pixel is the nearer of
its column's wall and its row's floor or ceiling: one ray per column and one plane per row, both
precomputed apart from the wall hits. Depth is z along the optical axis, in the camera's own units
(uint16 millimetres), with the D415's faults: noise that grows with the square of the range, no
depth (0) nearer than 0.3 m or beyond 20 m, a band with no stereo match at the left edge, and
scattered dropouts.
"""

from dataclasses import dataclass

import numpy as np

from sim.rays import cast

NOISE_FRAMES = 8  # noise and dropout patterns drawn once, cycled with a random shift


@dataclass(frozen=True)
class DepthCameraModel:
    width: int = 640
    height: int = 480
    hfov_deg: float = 65.0  # the D415's depth field of view across; pixels are square
    mount_height_m: float = 0.29  # "Self-Balancing Steering": mounted 29 cm above the ground
    ceiling_m: float = 2.6
    min_m: float = 0.3  # "Self-Balancing Steering": it sees 0.3 - 20 m
    max_m: float = 20.0
    noise_per_m: float = 0.0025  # stereo: sigma_z = noise_per_m * z**2, 1 cm at 2 m
    left_band_px: int = 24  # columns the left imager sees and the right one does not
    dropout: float = 0.01  # pixels with no match, at random


class DepthRenderer:
    def __init__(self, walls: np.ndarray, model: DepthCameraModel = DepthCameraModel(), seed: int = 0) -> None:
        self.model = model
        self.walls = np.asarray(walls, np.float64)
        m = model
        focal = (m.width / 2) / np.tan(np.radians(m.hfov_deg) / 2)
        x_c = (np.arange(m.width) + 0.5 - m.width / 2) / focal  # right of centre is positive
        y_c = (np.arange(m.height) + 0.5 - m.height / 2) / focal  # below the centre is positive
        self._column_angle = -np.arctan(x_c)  # REP 103: a ray right of centre points clockwise
        self._column_z_per_m = 1.0 / np.sqrt(1.0 + x_c**2)  # optical-axis depth per metre along the ray
        with np.errstate(divide="ignore"):
            floor = np.where(y_c > 0, m.mount_height_m / y_c, np.inf)
            ceiling = np.where(y_c < 0, (m.ceiling_m - m.mount_height_m) / -y_c, np.inf)
        self._plane_z = np.minimum(floor, ceiling)[:, None]
        rng = np.random.default_rng(seed)
        shape = (NOISE_FRAMES, m.height, m.width)
        self._noise = rng.standard_normal(shape, dtype=np.float32) * np.float32(m.noise_per_m)
        self._valid = rng.random(shape, dtype=np.float32) >= m.dropout
        self._valid[:, :, : m.left_band_px] = False
        self._rng = rng
        self._depth = np.empty((m.height, m.width), np.float32)

    def wall_distance(self, x: float, y: float, yaw: float) -> np.ndarray:
        """Distance along each column's ray, on the floor plane, to the nearest wall (inf if none)."""
        t, s, _ = cast(x, y, yaw + self._column_angle, self.walls)
        with np.errstate(invalid="ignore"):
            hit = (t > 0) & (s >= 0) & (s <= 1)
        return np.where(hit, t, np.inf).min(axis=1)

    def render(self, x: float, y: float, yaw: float) -> np.ndarray:
        """uint16 millimetres, 0 where the camera has no depth."""
        m = self.model
        wall_z = (self.wall_distance(x, y, yaw) * self._column_z_per_m).astype(np.float32)
        depth = np.minimum(wall_z[None, :], self._plane_z, out=self._depth, dtype=np.float32)
        index = int(self._rng.integers(NOISE_FRAMES))
        shift = int(self._rng.integers(m.width))
        noise = np.roll(self._noise[index], shift, axis=1)
        depth += depth * depth * noise
        valid = self._valid[index] & (depth >= m.min_m) & (depth <= m.max_m)
        return np.where(valid, depth * 1000.0, 0.0).astype(np.uint16)
