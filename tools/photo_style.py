"""Make the textures of docs/styles/photo.toml from photographs of real materials.

The photographs are scikit-image's `brick`, `grass` and `gravel` (skimage/data/ in its wheel),
each under the Creative Commons CC0 licence (docs/styles/photo/LICENCES.md). They are greyscale;
each is tinted here with a colour of its material, so that the world's surfaces differ in colour
as well as in texture, as real ones do. No model was trained or chosen on them.

    pip download --no-deps scikit-image -d /tmp/skimage && unzip -o /tmp/skimage/*.whl 'skimage/data/*' -d /tmp/skimage
    python tools/photo_style.py --data /tmp/skimage/skimage/data
"""

import argparse
from pathlib import Path

import cv2
import numpy as np

from sim.fisheye_camera import TEXTURE_PX

OUT = Path(__file__).resolve().parents[1] / "docs" / "styles" / "photo"
# Each texture: its photograph, and the colour (BGR) its mean brightness is mapped to
TINTS = {
    "grass": ("grass.png", (50, 130, 80)),  # a meadow's green
    "gravel": ("gravel.png", (120, 135, 150)),  # a grey-brown path
    "brick": ("brick.png", (70, 80, 160)),  # red clay bricks
}


def tinted(grey: np.ndarray, colour: tuple[int, int, int]) -> np.ndarray:
    """The photograph's brightness around its mean, carried onto colour."""
    relative = grey.astype(np.float32) / max(1.0, float(grey.mean()))
    return np.clip(relative[:, :, None] * np.array(colour, np.float32), 0, 255).astype(np.uint8)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="scikit-image's skimage/data folder")
    args = parser.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    for name, (photograph, colour) in TINTS.items():
        grey = cv2.imread(str(args.data / photograph), cv2.IMREAD_GRAYSCALE)
        if grey is None:
            raise SystemExit(f"photo_style: no image {args.data / photograph}")
        if name == "brick":  # scikit-image turned it by 90 degrees: turned back, its courses lie level
            grey = cv2.rotate(grey, cv2.ROTATE_90_COUNTERCLOCKWISE)
        # The size the world tiles them at: a larger file would be scaled down on every load.
        tile = cv2.resize(grey, (TEXTURE_PX, TEXTURE_PX), interpolation=cv2.INTER_AREA)
        if not cv2.imwrite(str(OUT / f"{name}.png"), tinted(tile, colour)):
            raise SystemExit(f"photo_style: could not write {OUT / name}.png")
        print(f"wrote {OUT / name}.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
