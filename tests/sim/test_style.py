"""Styles: the built-in two differ, and a style file is read or refused in one line."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from sim.fisheye_camera import FisheyeRenderer
from sim.maze_camera import MazeLook
from sim.style import MIN_ARROW_CONTRAST, MIN_TRAIL_CONTRAST, colour_difference, load_style, style_files
from sim.trail import generate

TRAIL = generate(5, 30.0)
WINTER = str(Path(__file__).parents[2] / "docs" / "styles" / "winter.toml")


def _render(style_name: str, seed: int = 5) -> np.ndarray:
    style = load_style(style_name)
    x, y = TRAIL.centreline[10]
    return FisheyeRenderer(TRAIL, look=style.fisheye_look(seed), seed=seed).render(x, y, 0.0)


def test_default_and_alt_look_different():
    assert np.abs(_render("default").astype(int) - _render("alt").astype(int)).mean() > 10


def test_default_randomises_the_look_per_seed_and_alt_does_not():
    default = load_style("default")
    assert default.fisheye_look(1).illumination != default.fisheye_look(2).illumination
    alt = load_style("alt")
    assert alt.fisheye_look(1) == alt.fisheye_look(2)


def test_varied_gives_half_its_courses_a_random_look_whose_trail_still_shows():
    default, varied = load_style("default"), load_style("varied")
    looks = [varied.fisheye_look(seed) for seed in range(200)]
    randomised = [look for look in looks if look.texture_contrast != default.look.texture_contrast]
    assert 70 < len(randomised) < 130
    hues = {int(cv2.cvtColor(np.uint8([[look.grass]]), cv2.COLOR_BGR2HSV_FULL)[0, 0, 0]) // 32 for look in randomised}
    assert len(hues) == 8  # grass of every hue, not only round default's green
    for look in randomised:
        assert colour_difference(look.grass, look.paved) >= MIN_TRAIL_CONTRAST
        assert colour_difference(look.grass, look.unpaved) >= MIN_TRAIL_CONTRAST
    for look in looks:
        assert default.illumination[0] <= look.illumination <= default.illumination[1]


def test_varied_gives_half_its_mazes_any_colours_with_arrows_that_still_show():
    varied = load_style("varied")
    looks = [varied.maze_look(seed) for seed in range(200)]
    jittered = [look for look in looks if colour_difference(look.arrow, MazeLook().arrow) == 0]
    assert 60 < len(jittered) < 140  # default's arrows kept, its other colours jittered: about half
    drawn = [look for look in looks if look not in jittered]
    assert {look.pattern for look in drawn} == {"bricks", "planks"}
    assert all(colour_difference(look.arrow, look.wall) >= MIN_ARROW_CONTRAST for look in drawn)
    assert len({look.wall for look in drawn}) == len(drawn)
    # default draws as it did before varied drew anything for mazes: a bundled model's courses are its card's
    default = load_style("default").maze_look(7)
    assert default.wall == (168, 161, 190) and default.illumination == pytest.approx(0.901010256)


def test_a_style_is_made_of_its_file_and_the_textures_it_names():
    assert style_files("default") == []
    photo = Path(__file__).parents[2] / "docs" / "styles" / "photo.toml"
    assert [path.name for path in style_files(str(photo))] == ["photo.toml", "grass.png", "gravel.png", "brick.png"]
    assert all(path.is_file() for path in style_files(str(photo)))


def test_the_held_out_winter_style_file_loads_and_is_its_own_look():
    assert load_style(WINTER).fisheye_look(0).grass == (224, 221, 216)  # BGR of its "#d8dde0"
    assert np.abs(_render(WINTER).astype(int) - _render("default")).mean() > 10


def test_colour_difference_is_cie76():
    assert colour_difference((10, 20, 30), (10, 20, 30)) == 0.0
    assert colour_difference((0, 0, 0), (255, 255, 255)) == pytest.approx(100.0, abs=0.5)


def test_a_style_file_with_textures_changes_the_image(tmp_path):
    texture = np.zeros((64, 64, 3), np.uint8)
    texture[::8] = (0, 0, 255)  # red stripes
    cv2.imwrite(str(tmp_path / "stripes.png"), texture)
    cv2.imwrite(str(tmp_path / "sky.jpg"), np.full((32, 128, 3), (255, 0, 0), np.uint8))
    (tmp_path / "site.toml").write_text(
        '[textures]\nground = "stripes.png"\nsky = "sky.jpg"\n'
        '[colours]\npaved = "#808080"\n[lighting]\nmin = 0.9\nmax = 1.0\n'
        "[depth]\nnoise_per_m = 0.003\nceiling_m = [2.8, 3.2]\n"
    )
    style = load_style(str(tmp_path / "site.toml"))
    assert style.illumination == (0.9, 1.0)
    assert style.look.paved == (128, 128, 128)
    assert style.ceiling_m == (2.8, 3.2)
    image = _render(str(tmp_path / "site.toml"))
    centre = image[240, 240].astype(int)
    assert centre[0] > 150 and centre[2] < 80  # the zenith is the sky image's blue


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[colors]\ngrass = '#000000'\n", "unknown section 'colors'"),
        ("[colours]\ngras = '#000000'\n", "unknown key colours.gras"),
        ("[colours]\ngrass = 'green'\n", 'colours.grass must be a colour like "#50a03c"'),
        ("[colours]\ngrass = '#00zz00'\n", "colours.grass must be a colour"),
        ("[lighting]\nmin = 1.2\nmax = 0.5\n", "lighting.min 1.2 is above lighting.max 0.5"),
        ("[lighting]\nmin = 'dim'\n", "lighting.min must be a number"),
        ("[textures]\nground = 'missing.png'\n", "textures.ground: no image file"),
        ("[textures]\nground = 'notes.txt'\n", "is not an image OpenCV can read"),
        ("[depth]\nceiling_m = 3\n", "depth.ceiling_m must be [min, max]"),
        ("colours = [\n", "not valid TOML"),
    ],
)
def test_a_bad_style_file_is_one_line_naming_the_problem(tmp_path, text, message):
    (tmp_path / "notes.txt").write_text("not an image")
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=r"bad\.toml") as error:
        load_style(str(path))
    assert message in str(error.value)
    assert "\n" not in str(error.value)


def test_an_unknown_style_name_lists_the_choices():
    with pytest.raises(ValueError, match="default, varied, alt"):
        load_style("sunny")
    with pytest.raises(ValueError, match="does not exist"):
        load_style("nowhere.toml")


def test_a_style_file_gives_the_maze_its_walls_and_colours(tmp_path):
    from sim.maze import generate as generate_maze
    from sim.maze_camera import MazeRenderer

    cv2.imwrite(str(tmp_path / "walls.png"), np.full((40, 40, 3), (0, 200, 0), np.uint8))
    (tmp_path / "site.toml").write_text(
        '[textures]\nwalls = "walls.png"\n[colours]\narrow = "#ff0000"\nfloor = "#000000"\n'
    )
    look = load_style(str(tmp_path / "site.toml")).maze_look(3)
    assert look.arrow == (0, 0, 255) and look.floor == (0, 0, 0)
    maze = generate_maze(3)
    x, y = (np.array(maze.route_cells[0]) + 0.5) * maze.cell_m
    image = MazeRenderer(maze, look=look).render(x, y, maze.start_heading_rad)
    middle = image[48].astype(int)  # the horizon row: walls all across
    assert (middle[:, 1] > 2 * middle[:, 0]).mean() > 0.5  # the green texture, not the grey bricks
    assert image[-1].max() == 0  # a black floor
