"""Visual styles of the worlds: `default`, which training randomises within, `varied`, which
randomises far wider, and `alt`, never trained on.

"Navigation in Simulation" found that a model trained on one look fails on another, so a model's
closed-loop score in `alt` is its test of generalisation. Within `default`, each course seed draws
its own lighting and shifts every colour a little (domain randomisation); `alt` is one fixed look.
`varied` is `default` with half its courses given a random look: every surface of the fisheye world
any hue, so that what marks a trail is only that it differs from the ground beside it.
The depth camera sees no colour: its styles differ in the room and the sensor instead.
"""

import colorsys
import random
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from profiles import toml
from sim.depth_camera import DepthCameraModel
from sim.fisheye_camera import TEXTURE_PX, Look
from sim.maze_camera import MazeLook

BGR = tuple[int, int, int]

# A random look: saturation and value ranges (0 to 1) of each surface; any hue for all of them.
GROUND_SV = ((0.15, 0.85), (0.25, 0.8))
TRAIL_SV = ((0.0, 0.8), (0.15, 0.85))
SKY_SV = ((0.0, 0.8), (0.5, 1.0))
OBJECT_SV = ((0.0, 0.9), (0.15, 0.9))
TEXTURE_CONTRAST = (10.0, 50.0)  # default's is 25, alt's 40
# A trail is a trail because it can be seen: its colour is drawn again until it differs from the
# grass by at least this CIE76 colour difference (default's differ by about 50, alt's by 32 and 54).
MIN_TRAIL_CONTRAST = 20.0
WALL_SV = ((0.0, 0.8), (0.3, 0.9))  # a random maze's walls
MIN_ARROW_CONTRAST = 40.0  # CIE76 between a random maze's arrows and its walls (default's differ by about 60)


@dataclass(frozen=True)
class Style:
    name: str
    look: Look
    illumination: tuple[float, float]  # a course's light is drawn from this range
    colour_jitter: int  # each colour channel moves by up to this much per course
    depth: DepthCameraModel
    ceiling_m: tuple[float, float]  # the corridor's ceiling height is drawn from this range
    maze: MazeLook = field(default_factory=MazeLook)
    random_look: float = 0.0  # the share of course seeds whose fisheye look is drawn at random

    def _rng(self, seed: int) -> random.Random:
        return random.Random(f"{self.name}:{seed}")

    def _jitter(self, rng: random.Random) -> Callable[[BGR], BGR]:
        """Each channel of a colour moved by up to colour_jitter, drawn from rng."""
        j = self.colour_jitter

        def jitter(colour: BGR) -> BGR:
            return tuple(max(0, min(255, c + rng.randint(-j, j))) for c in colour)  # type: ignore[return-value]

        return jitter

    def fisheye_look(self, seed: int) -> Look:
        rng = self._rng(seed)
        if rng.random() < self.random_look:
            return _random_look(rng, self.look, rng.uniform(*self.illumination))
        jitter = self._jitter(rng)
        look = self.look
        return replace(
            look,
            grass=jitter(look.grass),
            paved=jitter(look.paved),
            unpaved=jitter(look.unpaved),
            sky_zenith=jitter(look.sky_zenith),
            sky_horizon=jitter(look.sky_horizon),
            objects=tuple(jitter(c) for c in look.objects),
            illumination=rng.uniform(*self.illumination),
        )

    def maze_look(self, seed: int) -> MazeLook:
        rng = self._rng(seed)
        # Drawn only where a share is set, so that default's and alt's draws stay as they were.
        if self.random_look and rng.random() < self.random_look:
            return _random_maze_look(rng, self.maze, rng.uniform(*self.illumination))
        jitter = self._jitter(rng)
        look = self.maze
        return replace(
            look,
            wall=jitter(look.wall),
            joint=jitter(look.joint),
            floor=jitter(look.floor),
            ceiling=jitter(look.ceiling),
            illumination=rng.uniform(*self.illumination),
        )

    def depth_model(self, seed: int) -> DepthCameraModel:
        return replace(self.depth, ceiling_m=self._rng(seed).uniform(*self.ceiling_m))


SV = tuple[tuple[float, float], tuple[float, float]]  # saturation and value ranges, 0 to 1


def _random_colour(rng: random.Random, sv: SV) -> BGR:
    """Any hue, its saturation and value drawn from sv's ranges."""
    r, g, b = colorsys.hsv_to_rgb(rng.random(), rng.uniform(*sv[0]), rng.uniform(*sv[1]))
    return (round(b * 255), round(g * 255), round(r * 255))


def _random_colour_apart(rng: random.Random, sv: SV, other: BGR, at_least: float) -> BGR:
    """A random colour drawn again until it differs from other by at_least in CIE76, so it shows."""
    colour = _random_colour(rng, sv)
    while colour_difference(colour, other) < at_least:
        colour = _random_colour(rng, sv)
    return colour


def _random_look(rng: random.Random, look: Look, illumination: float) -> Look:
    """Every colour of the fisheye world drawn at random, and its texture's contrast."""
    grass = _random_colour(rng, GROUND_SV)
    return replace(
        look,
        grass=grass,
        paved=_random_colour_apart(rng, TRAIL_SV, grass, MIN_TRAIL_CONTRAST),
        unpaved=_random_colour_apart(rng, TRAIL_SV, grass, MIN_TRAIL_CONTRAST),
        sky_zenith=_random_colour(rng, SKY_SV),
        sky_horizon=_random_colour(rng, SKY_SV),
        objects=tuple(_random_colour(rng, OBJECT_SV) for _ in look.objects),
        texture_contrast=rng.uniform(*TEXTURE_CONTRAST),
        illumination=illumination,
    )


def _random_maze_look(rng: random.Random, look: MazeLook, illumination: float) -> MazeLook:
    """Every surface of the maze any hue, its walls bricks or planks; the arrows any colour that
    stands out from the wall by MIN_ARROW_CONTRAST, so a turn stays marked."""
    wall = _random_colour(rng, WALL_SV)
    shade = rng.choice([rng.uniform(0.45, 0.75), rng.uniform(1.25, 1.6)])  # joints darker or lighter
    joint: BGR = tuple(min(255, round(c * shade)) for c in wall)  # type: ignore[assignment]
    arrow = _random_colour_apart(rng, OBJECT_SV, wall, MIN_ARROW_CONTRAST)
    return replace(
        look,
        wall=wall,
        joint=joint,
        pattern=rng.choice(["bricks", "planks"]),
        floor=_random_colour(rng, GROUND_SV),
        ceiling=_random_colour(rng, SKY_SV),
        arrow=arrow,
        illumination=illumination,
    )


def colour_difference(a: BGR, b: BGR) -> float:
    """CIE76: the distance between two colours in CIE L*a*b*."""
    lab = cv2.cvtColor(np.array([[a, b]], np.uint8), cv2.COLOR_BGR2LAB).astype(np.float64)[0]
    lab[:, 0] *= 100 / 255  # OpenCV scales L* to 0..255
    return float(np.linalg.norm(lab[0] - lab[1]))


DEFAULT = Style(
    name="default",
    look=Look(),
    illumination=(0.6, 1.2),
    colour_jitter=20,
    depth=DepthCameraModel(),
    ceiling_m=(2.4, 3.0),
)
STYLES = {
    "default": DEFAULT,
    "varied": replace(DEFAULT, name="varied", random_look=0.5),
    # Autumn under overcast: dry grass, dark asphalt and reddish dirt, grey sky, brown trees; a
    # finer, stronger texture. In depth: a tall hall and a noisier sensor with more dropouts.
    "alt": Style(
        name="alt",
        look=Look(
            grass=(70, 150, 170),
            paved=(70, 70, 75),
            unpaved=(90, 120, 190),
            sky_zenith=(170, 165, 160),
            sky_horizon=(215, 215, 210),
            objects=((90, 90, 95), (40, 70, 120), (120, 140, 200)),
            texture_contrast=40.0,
        ),
        illumination=(0.8, 0.8),
        colour_jitter=0,
        depth=DepthCameraModel(noise_per_m=0.004, dropout=0.03),
        ceiling_m=(3.5, 3.5),
        # In the maze: green wooden planks on a grey floor, red arrows, as the texture test of
        # "Navigation in Simulation" changes the walls and keeps the arrows.
        maze=MazeLook(
            wall=(70, 120, 90),
            joint=(30, 60, 40),
            pattern="planks",
            floor=(90, 90, 90),
            ceiling=(150, 170, 190),
            arrow=(40, 40, 200),
        ),
    ),
}


COLOUR_KEYS = ("grass", "paved", "unpaved", "sky_zenith", "sky_horizon", "pole", "tree", "building")
MAZE_COLOUR_KEYS = ("wall", "joint", "floor", "ceiling", "arrow")
TEXTURE_KEYS = ("ground", "trail", "sky", "walls")
SECTIONS = {"textures": TEXTURE_KEYS, "colours": COLOUR_KEYS + MAZE_COLOUR_KEYS, "lighting": ("min", "max"),
            "depth": ("noise_per_m", "dropout", "ceiling_m")}  # fmt: skip


STYLE_CHOICES = f"{', '.join(STYLES)}, or the path of a .toml style file"  # for help texts and errors


def load_style(name_or_path: str) -> Style:
    """A built-in style by name, or a style file (docs/sim.md); raises ValueError in one line."""
    if name_or_path in STYLES:
        return STYLES[name_or_path]
    path = Path(name_or_path)
    if path.suffix != ".toml":
        raise ValueError(f"unknown style {name_or_path!r}; use {STYLE_CHOICES}")
    if not path.is_file():
        raise ValueError(f"style file {path} does not exist")
    try:
        data = toml.loads(path.read_text(encoding="utf-8"))
    except (toml.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from None
    return _style_from(data, path)


def style_files(name_or_path: str) -> list[Path]:
    """The files a style is made of: none for a built-in style; a style file and its textures,
    which it names relative to its own folder."""
    if name_or_path in STYLES:
        return []
    load_style(name_or_path)  # a bad style is its one line here too
    path = Path(name_or_path)
    textures = toml.loads(path.read_text(encoding="utf-8")).get("textures", {})
    return [path, *(path.parent / value for value in textures.values())]


def _style_from(data: dict[str, Any], path: Path) -> Style:
    for section, value in data.items():
        if section not in SECTIONS:
            raise ValueError(f"{path}: unknown section {section!r}; sections are {', '.join(SECTIONS)}")
        if not isinstance(value, dict):
            raise ValueError(f"{path}: {section} must be a table")
        for key in value:
            if key not in SECTIONS[section]:
                raise ValueError(f"{path}: unknown key {section}.{key}; valid: {', '.join(SECTIONS[section])}")
    base = DEFAULT
    colours = {key: _colour(value, f"{path}: colours.{key}") for key, value in data.get("colours", {}).items()}
    objects = tuple(
        colours.get(kind, old) for kind, old in zip(("pole", "tree", "building"), base.look.objects, strict=True)
    )
    textures = {
        key: _texture_file(path.parent / value, f"{path}: textures.{key}")
        for key, value in data.get("textures", {}).items()
    }
    look = replace(
        base.look,
        **{k: v for k, v in colours.items() if k in COLOUR_KEYS and k not in ("pole", "tree", "building")},
        objects=objects,
        ground_texture=textures.get("ground"),
        trail_texture=textures.get("trail"),
        sky_texture=textures.get("sky"),
    )
    lighting = data.get("lighting", {})
    low = _number(lighting.get("min", 1.0), f"{path}: lighting.min", 0.05, 3.0)
    high = _number(lighting.get("max", low), f"{path}: lighting.max", 0.05, 3.0)
    if low > high:
        raise ValueError(f"{path}: lighting.min {low:g} is above lighting.max {high:g}")
    depth = data.get("depth", {})
    ceiling = depth.get("ceiling_m", [2.6, 2.6])
    if not (isinstance(ceiling, list) and len(ceiling) == 2):
        raise ValueError(f"{path}: depth.ceiling_m must be [min, max] in metres")
    ceiling_range = tuple(_number(c, f"{path}: depth.ceiling_m", 1.0, 20.0) for c in ceiling)
    model = replace(
        base.depth,
        noise_per_m=_number(depth.get("noise_per_m", base.depth.noise_per_m), f"{path}: depth.noise_per_m", 0.0, 0.1),
        dropout=_number(depth.get("dropout", base.depth.dropout), f"{path}: depth.dropout", 0.0, 0.9),
    )
    maze = replace(
        base.maze, **{k: v for k, v in colours.items() if k in MAZE_COLOUR_KEYS}, wall_texture=textures.get("walls")
    )
    return Style(str(path), look, (low, high), 0, model, (min(ceiling_range), max(ceiling_range)), maze)


def _colour(value: Any, where: str) -> BGR:
    """'#rrggbb', as a person writes colours, to OpenCV's BGR."""
    if not (isinstance(value, str) and len(value) == 7 and value[0] == "#"):
        raise ValueError(f'{where} must be a colour like "#50a03c", got {value!r}')
    try:
        r, g, b = (int(value[i : i + 2], 16) for i in (1, 3, 5))
    except ValueError:
        raise ValueError(f'{where} must be a colour like "#50a03c", got {value!r}') from None
    return (b, g, r)


def _number(value: Any, where: str, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not low <= value <= high:
        raise ValueError(f"{where} must be a number from {low:g} to {high:g}, got {value!r}")
    return float(value)


def _texture_file(path: Path, where: str) -> np.ndarray:
    """Any image OpenCV reads (PNG, JPEG), scaled to a square tile."""
    if not path.is_file():
        raise ValueError(f"{where}: no image file {path}")
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise ValueError(f"{where}: {path} is not an image OpenCV can read (PNG or JPEG)")
    return cv2.resize(image, (TEXTURE_PX, TEXTURE_PX), interpolation=cv2.INTER_AREA)
