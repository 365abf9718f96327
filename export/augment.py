"""Training-time augmentation of preprocessed batches, drawn afresh for every mini-batch.

- Mirror: a left-right mirror of a forward-looking or upward image is the image of the mirrored
  world, where steering left is steering right, so class k becomes class C-1-k.
- Colour jitter: domain randomisation of the look. In YUV, rotating the chroma plane moves every
  hue at once and scaling it moves saturation; a gain and a gamma on the luma stand for the light.
  Colours far outside the default style's own jitter are what let a model meet a site it never saw.
  It applies to a share of the frames, so the rest still show the training world's own look.
- Hidden command: for a network that takes the previous command, a share of the frames get none
  (all zeros, as the runtime feeds after a stop). In driving data the previous command nearly
  always equals the label, so a network can learn to copy it; hiding it makes the frame decide.
"""

import math
from dataclasses import dataclass

import torch

from runtime.contract import DepthPreprocess, ImagePreprocess
from runtime.preprocess import blanked_pixels

CHROMA_ROTATION_DEG = 180.0  # any hue
SATURATION = (0.4, 1.6)
LUMA_GAIN = (0.6, 1.4)
LUMA_GAMMA = (0.6, 1.6)  # a power keeps black black: the fisheye's corners stay as the camera gives them
CHROMA_ZERO = 128 / 255  # OpenCV's 8-bit U and V are offset by 128


@dataclass(frozen=True)
class Augmentation:
    mirror: bool = False
    colour_jitter: float = 0.0  # the share of frames whose colours are jittered, 0 to 1
    hide_command: float = 0.0  # the share of frames whose previous command is hidden, 0 to 1

    def __post_init__(self) -> None:
        for name, share in (("colour jitter", self.colour_jitter), ("hidden command", self.hide_command)):
            if not 0.0 <= share <= 1.0:
                raise ValueError(f"the {name} share must be from 0 to 1, got {share:g}")


NO_AUGMENTATION = Augmentation()


class BatchAugmenter:
    """Augments normalised input batches (N, C, H, W) as the contract's preprocessing made them."""

    def __init__(self, augmentation: Augmentation, spec: ImagePreprocess | DepthPreprocess, classes: int) -> None:
        if augmentation.colour_jitter and not (isinstance(spec, ImagePreprocess) and spec.color == "yuv"):
            raise ValueError("colour jitter needs a YUV image input; this model's input is not one")
        if augmentation.colour_jitter and spec.standardise != "dataset":
            raise ValueError(
                f"colour jitter would be undone by standardise {spec.standardise!r}, which works on each frame's "
                "own colours; use one or the other"
            )
        self.augmentation = augmentation
        self.classes = classes
        if isinstance(spec, ImagePreprocess):
            self._mean = torch.tensor(spec.mean, dtype=torch.float32).reshape(1, 3, 1, 1)
            self._std = torch.tensor(spec.std, dtype=torch.float32).reshape(1, 3, 1, 1)
            mask = blanked_pixels(spec)
            self._mask = torch.from_numpy(mask) if mask.any() else None

    def __call__(
        self, x: torch.Tensor, y: torch.Tensor, generator: torch.Generator
    ) -> tuple[torch.Tensor, torch.Tensor]:
        if self.augmentation.mirror:
            flip = torch.rand(len(x), generator=generator) < 0.5
            x = torch.where(flip.reshape(-1, 1, 1, 1), x.flip(-1), x)
            y = torch.where(flip, self.classes - 1 - y, y)
        if self.augmentation.colour_jitter:
            chosen = torch.rand(len(x), generator=generator) < self.augmentation.colour_jitter
            x = x.clone()
            x[chosen] = self._jitter(x[chosen], generator)
        return x, y

    def hide_commands(self, previous: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        """Previous-command one-hots (N, classes), a share of them zeroed."""
        if not self.augmentation.hide_command:
            return previous
        shown = torch.rand(len(previous), generator=generator) >= self.augmentation.hide_command
        return previous * shown[:, None]

    def _jitter(self, x: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        n = len(x)

        def uniform(low: float, high: float) -> torch.Tensor:
            return (low + (high - low) * torch.rand(n, generator=generator)).reshape(n, 1, 1)

        yuv = x * self._std + self._mean  # back to [0, 1] YUV
        luma, u, v = yuv[:, 0], yuv[:, 1] - CHROMA_ZERO, yuv[:, 2] - CHROMA_ZERO
        angle = uniform(-1.0, 1.0) * math.radians(CHROMA_ROTATION_DEG)
        saturation = uniform(*SATURATION)
        cos, sin = torch.cos(angle) * saturation, torch.sin(angle) * saturation
        u, v = cos * u - sin * v, sin * u + cos * v
        luma = luma.clamp(0.0, 1.0) ** uniform(*LUMA_GAMMA) * uniform(*LUMA_GAIN)
        yuv = torch.stack([luma, u + CHROMA_ZERO, v + CHROMA_ZERO], dim=1).clamp(0.0, 1.0)
        out = (yuv - self._mean) / self._std
        if self._mask is not None:
            out[:, :, self._mask] = 0.0  # the preprocessing blanks the sky disc and the lens's corners; keep them blank
        return out
