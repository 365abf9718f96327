"""A first-person pinhole camera among walls (a maze's, a room's), ray cast one image column at a
time, as the simulator of "Navigation in Simulation" does: each column's ray finds its nearest
wall, which spans the rows its distance gives; the rows above are ceiling and below are floor.

Walls are textured along their length, and an arrow wall shows its arrow; the light falls off with
distance, so that depth reads in the image. Everything that does not depend on the pose (rays,
textures, the floor and ceiling shading) is computed once.
"""

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np

from sim.maze import Maze
from sim.rays import cast

BGR = tuple[int, int, int]
TEXTURE_PX = 64


@dataclass(frozen=True)
class MazeCameraModel:
    width: int = 128
    height: int = 96
    hfov_deg: float = 70.0
    mount_height_m: float = 0.4
    wall_height_m: float = 1.5
    falloff_m: float = 8.0  # the light halves over this distance


@dataclass(frozen=True)
class MazeLook:
    wall: BGR = (150, 160, 170)
    joint: BGR = (95, 100, 110)  # between the bricks or planks of the drawn wall texture
    pattern: Literal["bricks", "planks"] = "bricks"
    floor: BGR = (60, 90, 110)
    ceiling: BGR = (200, 200, 195)
    arrow: BGR = (200, 90, 30)
    illumination: float = 1.0
    wall_texture: np.ndarray | None = None  # a style file's image, TEXTURE_PX square, instead of the pattern


def wall_textures(look: MazeLook) -> np.ndarray:
    """(3, T, T, 3) BGR: a plain wall, an arrow to the left, an arrow to the right."""
    if look.wall_texture is not None:
        plain = cv2.resize(look.wall_texture, (TEXTURE_PX, TEXTURE_PX), interpolation=cv2.INTER_AREA)
    else:
        plain = _bricks(look) if look.pattern == "bricks" else _planks(look)
    left = plain.copy()
    t = TEXTURE_PX
    cv2.arrowedLine(left, (int(t * 0.8), t // 2), (int(t * 0.2), t // 2), look.arrow, thickness=t // 8, tipLength=0.45)
    return np.stack([plain, left, left[:, ::-1]])


def _bricks(look: MazeLook) -> np.ndarray:
    t = TEXTURE_PX
    texture = np.full((t, t, 3), look.wall, np.uint8)
    course = t // 8
    for row in range(0, t, course):
        texture[row] = look.joint
        offset = 0 if (row // course) % 2 == 0 else t // 4
        texture[row : row + course, offset :: t // 2] = look.joint
    return texture


def _planks(look: MazeLook) -> np.ndarray:
    t = TEXTURE_PX
    texture = np.full((t, t, 3), look.wall, np.uint8)
    texture[:, :: t // 6] = look.joint
    grain = (np.sin(np.arange(t) * 0.9) * 12).astype(np.int16)[:, None, None]
    return (texture.astype(np.int16) + grain).clip(0, 255).astype(np.uint8)


class WallRenderer:
    """The camera among full-height wall faces, each drawn with its own texture of `textures`
    (k, T, T, 3); the floor, ceiling and light are the look's."""

    def __init__(
        self, walls: np.ndarray, texture_of_wall: np.ndarray, textures: np.ndarray, model: MazeCameraModel,
        look: MazeLook,
    ) -> None:  # fmt: skip
        self.model = model
        m = model
        self._walls = np.asarray(walls, np.float64)
        self._texture_of_wall = np.asarray(texture_of_wall, np.intp)
        self._textures = textures
        self._focal = (m.width / 2) / np.tan(np.radians(m.hfov_deg) / 2)
        x_c = (np.arange(m.width) + 0.5 - m.width / 2) / self._focal  # right of centre is positive
        self._column_angle = -np.arctan(x_c)  # REP 103: a ray right of centre points clockwise
        self._column_z_per_m = 1.0 / np.sqrt(1.0 + x_c**2)
        self._rows = np.arange(m.height, dtype=np.float64)[:, None] + 0.5
        self._horizon = m.height / 2
        # Floor and ceiling: row y sees the floor at distance h * f / (y - horizon).
        below = np.maximum(self._rows - self._horizon, 1e-6)
        above = np.maximum(self._horizon - self._rows, 1e-6)
        floor_m = m.mount_height_m * self._focal / below
        ceiling_m = (m.wall_height_m - m.mount_height_m) * self._focal / above
        floor = np.asarray(look.floor, np.float64) * self._light(floor_m)[..., None]
        ceiling = np.asarray(look.ceiling, np.float64) * self._light(ceiling_m)[..., None]
        background = np.where((self._rows > self._horizon)[..., None], floor, ceiling) * look.illumination
        self._background = np.broadcast_to(background, (m.height, m.width, 3)).astype(np.float32)
        background_z = np.where(self._rows > self._horizon, floor_m, ceiling_m)
        self._background_z = np.broadcast_to(background_z, (m.height, m.width)).astype(np.float32)
        self._illumination = look.illumination

    def _light(self, distance_m: np.ndarray) -> np.ndarray:
        return 0.5 ** (distance_m / self.model.falloff_m)

    def wall_hits(self, x: float, y: float, yaw: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per column: distance along the ray to the nearest wall, which wall, and where along it (0..1)."""
        t, s, crossing = cast(x, y, yaw + self._column_angle, self._walls)
        # A face is seen from its front only, where it runs left to right: the ray crosses it rightwards.
        with np.errstate(invalid="ignore"):
            t = np.where((t > 1e-6) & (s >= 0) & (s <= 1) & (crossing < 0), t, np.inf)
        nearest = t.argmin(axis=1)
        columns = np.arange(len(nearest))
        return t[columns, nearest], nearest, s[columns, nearest]

    def render(self, x: float, y: float, yaw: float) -> np.ndarray:
        """BGR uint8, height x width."""
        return self.render_with_depth(x, y, yaw)[0]

    def render_with_depth(self, x: float, y: float, yaw: float) -> tuple[np.ndarray, np.ndarray]:
        """BGR uint8, and each pixel's depth (metres along the optical axis) as float32, height x width."""
        m = self.model
        distance, wall, along = self.wall_hits(x, y, yaw)
        z = np.where(np.isfinite(distance), distance * self._column_z_per_m, 1e6)
        top = self._horizon - (m.wall_height_m - m.mount_height_m) * self._focal / z
        bottom = self._horizon + m.mount_height_m * self._focal / z
        on_wall = (self._rows >= top) & (self._rows < bottom)  # (H, W)
        size = self._textures.shape[1]
        v = ((self._rows - top) / (bottom - top) * size).astype(np.intp).clip(0, size - 1)
        u = (along * size).astype(np.intp).clip(0, size - 1)
        texels = self._textures[self._texture_of_wall[wall][None, :], v, u[None, :]]  # (H, W, 3)
        shade = (self._light(distance) * self._illumination).astype(np.float32)
        image = np.where(on_wall[..., None], texels * shade[None, :, None], self._background)
        depth = np.where(on_wall, z.astype(np.float32)[None, :], self._background_z)
        return image.clip(0, 255).astype(np.uint8), depth


class MazeRenderer(WallRenderer):
    def __init__(self, maze: Maze, model: MazeCameraModel = MazeCameraModel(), look: MazeLook = MazeLook()) -> None:
        texture_of_wall = np.where(maze.arrows > 0, 1, np.where(maze.arrows < 0, 2, 0))
        super().__init__(maze.walls, texture_of_wall, wall_textures(look), model, look)
