"""The spherical profile's camera: an upward-facing 360-degree fisheye, 1.9 m up
("Uncalibrated Spherical Images"), rendered from a trail world.

Projection: equidistant, r = f * theta with theta the angle from the zenith, over a 250-degree
field of view, so the outer ring of the image sees the ground from 2.7 m out to the horizon. A
220-degree lens sees it only from 5.2 m, where a trail 1.5 m wide is a sliver of a few pixels at
the network's 101x101 input: the robot's sideways place on the trail, which steering must
correct, was then all but invisible. Orientation is
the one the dataset tools assume (export/data.py): straight ahead is below the image centre and
a feature at azimuth +a (to the left, REP 103) appears rotated clockwise by a. So a yaw of the
robot by +d rotates the whole image by +d counter-clockwise about its centre, the property the
paper's label synthesis relies on.

Each pixel's ray is fixed relative to the robot, so everything but the pose is precomputed: the
ground distance of each pixel below the horizon, the elevation of each one above it, and each
one's azimuth bin. Per frame the ground pixels are placed in the world and coloured from the trail
mask and textures; objects (vertical cylinders) are cast once per azimuth bin and hide the ground
beyond them and the sky below their tops.
"""

from dataclasses import dataclass

import cv2
import numpy as np

from sim.trail import Trail

MASK_CELL_M = 0.1  # resolution of the trail mask
TEXEL_M = 0.05  # size of a ground texture's pixel on the ground
MARGIN_M = 60.0  # ground kept around the trail's bounding box; farther ground is haze
TEXTURE_PX = 256  # a power of two, so texture coordinates wrap with a mask
GROUP_STRIDE = 4.0  # above the largest elevation (pi/2): keys bin * stride + elevation sort by bin first


@dataclass(frozen=True)
class FisheyeModel:
    size: int = 480  # the profile's camera: the fisheye circle, cropped square
    fov_deg: float = 250.0
    mount_height_m: float = 1.9
    azimuth_bins: int = 2048  # a power of two: bins wrap with a mask


@dataclass(frozen=True)
class Look:
    """Colours (BGR) and lighting; the visual styles of the world differ in these."""

    grass: tuple[int, int, int] = (60, 140, 80)
    paved: tuple[int, int, int] = (120, 120, 125)
    unpaved: tuple[int, int, int] = (70, 110, 150)
    sky_zenith: tuple[int, int, int] = (200, 120, 40)
    sky_horizon: tuple[int, int, int] = (235, 215, 190)
    objects: tuple[tuple[int, int, int], ...] = ((150, 150, 150), (40, 90, 40), (150, 190, 210))  # per KINDS
    texture_contrast: float = 25.0
    illumination: float = 1.0  # overall light, 1 is full sun
    # Images that replace the generated textures (TEXTURE_PX square, BGR), or the sky's gradient:
    # the sky image's columns run once round the horizon, its rows from the zenith down.
    ground_texture: np.ndarray | None = None
    trail_texture: np.ndarray | None = None
    sky_texture: np.ndarray | None = None


class FisheyeRenderer:
    def __init__(self, trail: Trail, model: FisheyeModel = FisheyeModel(), look: Look = Look(), seed: int = 0) -> None:
        self.trail = trail
        self.model = model
        self.look = look
        n = model.size
        focal = (n / 2) / np.radians(model.fov_deg / 2)
        centre = (n - 1) / 2
        v, u = np.mgrid[0:n, 0:n].astype(np.float64)
        dx, dy = u - centre, v - centre
        theta = np.hypot(dx, dy) / focal
        psi = np.arctan2(-dx, dy)  # 0 straight ahead (below the centre), +pi/2 to the left
        inside = theta <= np.radians(model.fov_deg / 2)
        ground = inside & (theta > np.pi / 2 + 1e-3)
        sky = inside & ~ground
        self._ground_index = np.flatnonzero(ground)
        bin_width = 2 * np.pi / model.azimuth_bins
        self._bin_width = bin_width
        bin_angles = (np.arange(model.azimuth_bins) + 0.5) * bin_width
        self._bin_directions = np.stack([np.cos(bin_angles), np.sin(bin_angles)], axis=1)  # (B, 2)
        g_psi = psi.ravel()[self._ground_index]
        # float32 halves the memory traffic per frame; it resolves 0.1 mm at 1 km.
        depression = theta.ravel()[self._ground_index] - np.pi / 2
        self._ground_d = (model.mount_height_m / np.tan(depression)).astype(np.float32)
        self._ground_cos, self._ground_sin = np.cos(g_psi).astype(np.float32), np.sin(g_psi).astype(np.float32)
        self._ground_bin = np.floor(np.mod(g_psi, 2 * np.pi) / bin_width).astype(np.int32)
        horizon = np.array(look.sky_horizon, np.float32)
        haze = np.clip(self._ground_d / (MARGIN_M * 2), 0, 1).astype(np.float32)[:, None]
        self._ground_keep, self._ground_haze = 1 - haze, haze * horizon
        # The sky does not move with the pose: it is the base image. Objects can rise into its
        # low ring, so those pixels are kept sorted by elevation, lowest first.
        elevation = (np.pi / 2 - theta).ravel()
        t = np.clip(elevation / (np.pi / 2), 0, 1)[:, None]
        sky_colour = np.array(look.sky_horizon) * (1 - t) + np.array(look.sky_zenith) * t
        base = np.where(sky.ravel()[:, None], sky_colour, 0.0)
        self._base = _packed((base * look.illumination).clip(0, 255).astype(np.uint8))
        sky_index = np.flatnonzero(sky)
        order = np.argsort(elevation[sky_index], kind="stable")
        self._sky_index = sky_index[order]
        self._sky_elevation = elevation[self._sky_index]
        self._sky_bin = np.floor(np.mod(psi.ravel()[self._sky_index], 2 * np.pi) / bin_width).astype(np.int32)
        # The same pixels grouped by azimuth bin, lowest first in each: what an object hides of a bin is
        # then a prefix of its group, found by one search, so a frame touches only the hidden pixels.
        by_bin = np.lexsort((self._sky_elevation, self._sky_bin))
        self._group_index = self._sky_index[by_bin]
        self._group_key = self._sky_bin[by_bin] * GROUP_STRIDE + self._sky_elevation[by_bin]
        counts = np.bincount(self._sky_bin, minlength=model.azimuth_bins)
        self._group_start = np.concatenate([[0], np.cumsum(counts)[:-1]])
        self._group_count = counts
        self._bin_key = np.arange(model.azimuth_bins) * GROUP_STRIDE
        # A sky image turns with the world, so it is drawn per frame, by azimuth bin and elevation row.
        self._sky_image = None
        if look.sky_texture is not None:
            lit = (look.sky_texture.astype(np.float32) * look.illumination).clip(0, 255).astype(np.uint8)
            self._sky_image = _packed(cv2.resize(lit, (model.azimuth_bins, TEXTURE_PX), interpolation=cv2.INTER_AREA))
            self._sky_row = (
                ((1 - elevation[self._sky_index] / (np.pi / 2)) * TEXTURE_PX).astype(np.int32).clip(0, TEXTURE_PX - 1)
            )
        self._object_colours = _packed(
            (np.array(look.objects, np.float32) * look.illumination).clip(0, 255).astype(np.uint8)
        )
        rng = np.random.default_rng(seed)
        grass = _texture(rng, look.grass, look.texture_contrast)
        trail_look = _texture(rng, look.paved if trail.paved else look.unpaved, look.texture_contrast)
        grass = grass if look.ground_texture is None else look.ground_texture
        trail_look = trail_look if look.trail_texture is None else look.trail_texture
        self._textures = np.stack([grass, trail_look]).reshape(-1, 3)  # grass's texels, then the trail's
        self._mask, self._mask_origin = _trail_mask(trail)

    def objects_by_azimuth(self, x: float, y: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For each world azimuth bin: distance to the nearest object (inf if none), the elevation of
        its top as seen from the camera, and its kind."""
        objects = self.trail.objects
        bins = self.model.azimuth_bins
        if not len(objects):
            return np.full(bins, np.inf), np.full(bins, -np.inf), np.zeros(bins, np.int64)
        offset = objects[:, :2] - np.array([x, y])  # (K, 2)
        along = self._bin_directions @ offset.T  # (B, K)
        miss2 = (offset**2).sum(axis=1)[None, :] - along**2
        radius2 = objects[:, 2][None, :] ** 2
        with np.errstate(invalid="ignore"):  # a ray that misses has a negative root: NaN, no hit
            hit = along - np.sqrt(np.subtract(radius2, miss2, out=miss2), out=miss2)
        hit = np.where(hit > 0, hit, np.inf)  # NaN > 0 is false
        nearest = hit.argmin(axis=1)
        distance = hit[np.arange(bins), nearest]
        top = np.arctan2(objects[nearest, 3] - self.model.mount_height_m, distance)
        return distance, np.where(np.isfinite(distance), top, -np.inf), objects[nearest, 4].astype(np.int64)

    def render(self, x: float, y: float, yaw: float) -> np.ndarray:
        """BGR uint8, size x size; black outside the fisheye circle."""
        model = self.model
        bins = model.azimuth_bins
        distance, top, kind = self.objects_by_azimuth(x, y)
        shift = int(np.floor(np.mod(yaw, 2 * np.pi) / self._bin_width + 0.5))
        image = self._base.copy()
        if self._sky_image is not None:
            image[self._sky_index] = self._sky_image[self._sky_row, (self._sky_bin + shift) & (bins - 1)]
        # Ground: where each pixel's ray meets it, unless an object stands nearer in that azimuth.
        c, s = np.float32(np.cos(yaw)), np.float32(np.sin(yaw))
        d = self._ground_d
        gx = np.float32(x) + d * (c * self._ground_cos - s * self._ground_sin)
        gy = np.float32(y) + d * (s * self._ground_cos + c * self._ground_sin)
        wrap = TEXTURE_PX - 1
        texel = ((gy * (1 / TEXEL_M)).astype(np.int32) & wrap) * TEXTURE_PX
        texel += (gx * (1 / TEXEL_M)).astype(np.int32) & wrap
        texel += self._sample_mask(gx, gy) * np.int32(TEXTURE_PX * TEXTURE_PX)
        ground = np.take(self._textures, texel, axis=0)
        ground = (ground * self._ground_keep + self._ground_haze) * np.float32(self.look.illumination)
        ground = _packed(ground.clip(0, 255).astype(np.uint8))
        g_bin = (self._ground_bin + shift) & (bins - 1)
        blocked = distance[g_bin] < d
        ground[blocked] = self._object_colours[kind[g_bin[blocked]]]
        image[self._ground_index] = ground
        # Sky: only its low ring can be hidden, below the highest object top in view.
        world_bin = (np.arange(bins) + shift) & (bins - 1)
        # Elevations are at least 0 and tops at most pi/2; no object in a bin hides nothing of it.
        top_key = self._bin_key + np.maximum(top[world_bin], -1.0)
        hidden = np.searchsorted(self._group_key, top_key) - self._group_start
        hidden = hidden.clip(0, self._group_count)
        first = np.cumsum(hidden) - hidden
        positions = np.repeat(self._group_start - first, hidden) + np.arange(int(hidden.sum()))
        image[self._group_index[positions]] = self._object_colours[np.repeat(kind[world_bin], hidden)]
        return cv2.cvtColor(image.view(np.uint8).reshape(model.size, model.size, 4), cv2.COLOR_BGRA2BGR)

    def _sample_mask(self, gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
        """On the trail or not; ground beyond the mask is grass, as its border cells are."""
        height, width = self._mask.shape
        col = ((gx - self._mask_origin[0]) * (1 / MASK_CELL_M)).astype(np.int32).clip(0, width - 1)
        row = ((gy - self._mask_origin[1]) * (1 / MASK_CELL_M)).astype(np.int32).clip(0, height - 1)
        return np.take(self._mask, row * width + col)


def _packed(bgr: np.ndarray) -> np.ndarray:
    """Pixels (..., 3) as one uint32 each, B, G, R and an opaque alpha byte: a frame's gathers and
    scatters then move one word a pixel, several times faster than three bytes."""
    words = cv2.cvtColor(np.ascontiguousarray(bgr).reshape(-1, 1, 3), cv2.COLOR_BGR2BGRA)
    return words.view(np.uint32).reshape(bgr.shape[:-1])


def _texture(rng: np.random.Generator, colour: tuple[int, int, int], contrast: float) -> np.ndarray:
    """A tileable mottled texture around colour: smoothed noise at two scales."""
    noise = np.tile(rng.standard_normal((TEXTURE_PX, TEXTURE_PX)).astype(np.float32), (3, 3))
    middle = slice(TEXTURE_PX, 2 * TEXTURE_PX)  # blurred among its own copies, so it tiles seamlessly
    coarse = cv2.GaussianBlur(noise, (0, 0), 8)[middle, middle]
    fine = cv2.GaussianBlur(noise, (0, 0), 1.5)[middle, middle]
    pattern = coarse / (coarse.std() + 1e-6) + 0.5 * fine / (fine.std() + 1e-6)
    return (np.array(colour, np.float32)[None, None, :] + contrast * pattern[:, :, None]).clip(0, 255).astype(np.uint8)


def _trail_mask(trail: Trail) -> tuple[np.ndarray, np.ndarray]:
    """The trail drawn onto a grid of MASK_CELL_M cells covering its bounding box and a margin of grass."""
    drawn = trail.drawn
    origin = drawn.min(axis=0) - MARGIN_M
    extent = drawn.max(axis=0) + MARGIN_M - origin
    width, height = np.ceil(extent / MASK_CELL_M).astype(int)
    mask = np.zeros((height, width), np.uint8)
    points = np.round((drawn - origin) / MASK_CELL_M).astype(np.int32)
    cv2.polylines(mask, [points.reshape(-1, 1, 2)], False, 1, thickness=max(1, round(trail.width_m / MASK_CELL_M)))
    return mask, origin  # 0 grass, 1 trail: also the index of its texture
