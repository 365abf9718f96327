"""Every seed network in one file, each with a config dataclass whose fields say why they are so.

spherical ("Uncalibrated Spherical Images", Table 1): four 4x4 convolutions with 32 filters, each followed
by 2x2 max-pooling and then the activation, then FC 288 -> 200 -> 2K+1. The three variants differ
only in that activation: Giusti baseline Tanh, Model 1 ReLU, Model 2 BatchNorm + PReLU (one shared
parameter, as in the authors' Torch7 code).

scooter ("Self-Balancing Steering"): the paper's figure of its net is not in its text, so this is a
small depth ConvNet of our own: three conv-pool-ReLU blocks on 1x48x64 depth, then FC 128 -> 11.
maze ("Navigation in Simulation"): the paper's best networks are large pretrained ResNeXts; this is a
small ConvNet of our own on 3x48x64 colour, in two forms the paper compares: image only, and
Image+Command, where the previous command joins the flattened convolutional features.
All output logits; the authors' LogSoftMax lives in the loss (cross-entropy) instead.
"""

from dataclasses import dataclass
from typing import Literal, Protocol

import torch
from torch import nn

SPHERICAL_VARIANTS = ("giusti", "model1", "model2")


@dataclass(frozen=True)
class SphericalConfig:
    variant: Literal["giusti", "model1", "model2"] = "model2"  # which activation, Table 1
    k: int = 3  # 2K+1 heading classes; K=3 is 7 classes 30 degrees apart
    filters: int = 32  # every convolution in Table 1
    kernel: int = 4  # 4x4 kernels, no padding: 101 -> 98 -> 49 -> ...
    hidden: int = 200  # FC1 width
    input_size: int = 101  # 3x101x101 YUV

    @property
    def classes(self) -> int:
        return 2 * self.k + 1


def _activation(variant: str, channels: int, spatial: bool) -> nn.Module:
    if variant == "giusti":
        return nn.Tanh()
    if variant == "model1":
        return nn.ReLU()
    norm = nn.BatchNorm2d(channels) if spatial else nn.BatchNorm1d(channels)
    return nn.Sequential(norm, nn.PReLU(num_parameters=1))


class SphericalNet(nn.Module):
    def __init__(self, config: SphericalConfig) -> None:
        super().__init__()
        self.config = config
        layers: list[nn.Module] = []
        channels, size = 3, config.input_size
        for _ in range(4):
            layers += [
                nn.Conv2d(channels, config.filters, config.kernel),
                nn.MaxPool2d(2),
                _activation(config.variant, config.filters, spatial=True),
            ]
            channels, size = config.filters, (size - config.kernel + 1) // 2
        self.features = nn.Sequential(*layers)
        flat = channels * size * size  # 32 * 3 * 3 = 288
        self.classifier = nn.Sequential(
            nn.Flatten(),
            nn.Linear(flat, config.hidden),
            _activation(config.variant, config.hidden, spatial=False),
            nn.Linear(config.hidden, config.classes),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.classifier(self.features(x))


@dataclass(frozen=True)
class ScooterConfig:
    classes: int = 11  # handlebar -5..+5 degrees in 1 degree steps
    channels: tuple[int, int, int] = (16, 32, 64)  # small: the scooter runs at 16 Hz on a CPU
    first_kernel: int = 5  # a wider first kernel sees depth edges through sensor noise
    hidden: int = 128
    dropout: float = 0.5  # ~110 k frames per task in the paper: regularise the FC layer
    input_height: int = 48
    input_width: int = 64
    # scooter_command: the previous command, one-hot, joins the depth features, as in the seed
    # systems with image and previous command. Where the wall ahead fills the view in an S-bend, the
    # frame alone no longer says which way the corridor turns (profiles/scooter.md).
    command_input: bool = False


class _PooledConvConfig(Protocol):
    classes: int
    channels: tuple[int, int, int]
    hidden: int
    dropout: float
    input_height: int
    input_width: int
    command_input: bool


class _PooledConvNet(nn.Module):
    """Convolution, 2x2 max-pool and ReLU blocks, then two fully connected layers. For an
    Image+Command network the one-hot previous command joins the flat image features."""

    def __init__(self, config: _PooledConvConfig, channels_in: int, first_kernel: int) -> None:
        super().__init__()
        self.command_input = config.command_input
        layers: list[nn.Module] = []
        for index, channels_out in enumerate(config.channels):
            kernel = first_kernel if index == 0 else 3
            layers += [nn.Conv2d(channels_in, channels_out, kernel, padding=kernel // 2), nn.MaxPool2d(2), nn.ReLU()]
            channels_in = channels_out
        self.features = nn.Sequential(*layers)
        shrink = 2 ** len(config.channels)
        flat = channels_in * (config.input_height // shrink) * (config.input_width // shrink)
        # The Flatten stays first in the classifier, where `scooter` has always had it, so the
        # layers keep their state_dict names and older checkpoints still load.
        self.classifier = nn.Sequential(
            nn.Flatten(),
            nn.Linear(flat + (config.classes if config.command_input else 0), config.hidden),
            nn.ReLU(),
            nn.Dropout(config.dropout),
            nn.Linear(config.hidden, config.classes),
        )

    def forward(self, x: torch.Tensor, previous: torch.Tensor | None = None) -> torch.Tensor:
        features = self.features(x).flatten(1)
        if not self.command_input:
            return self.classifier(features)
        if previous is None:
            raise ValueError("an Image+Command network needs the previous command")
        return self.classifier(torch.cat([features, previous], dim=1))


class ScooterNet(_PooledConvNet):
    def __init__(self, config: ScooterConfig) -> None:
        super().__init__(config, channels_in=1, first_kernel=config.first_kernel)
        self.config = config


@dataclass(frozen=True)
class MazeConfig:
    command_input: bool = True  # Image+Command: the previous command, one-hot, joins the image features
    classes: int = 3  # left, forward, right: indices 0 right, 1 forward, 2 left (REP 103 order)
    channels: tuple[int, int, int] = (16, 32, 64)
    hidden: int = 128
    dropout: float = 0.3  # tens of thousands of frames from 60 mazes: some regularisation
    input_height: int = 48
    input_width: int = 64  # arrows at the end of a corridor are a few pixels across at 64


class MazeNet(_PooledConvNet):
    def __init__(self, config: MazeConfig) -> None:
        super().__init__(config, channels_in=3, first_kernel=3)
        self.config = config


ARCHITECTURES = (*SPHERICAL_VARIANTS, "scooter", "scooter_command", "maze", "maze_command")
Config = SphericalConfig | ScooterConfig | MazeConfig


def config_for(arch: str, classes: int | None = None) -> Config:
    """The default config of an architecture, with its class count checked."""
    if arch in SPHERICAL_VARIANTS:
        classes = 7 if classes is None else classes
        if classes not in (3, 5, 7):
            raise ValueError(f"--classes for {arch} must be 3, 5 or 7 (2K+1 for K = 1, 2, 3), got {classes}")
        return SphericalConfig(variant=arch, k=(classes - 1) // 2)  # type: ignore[arg-type]
    if arch in ("scooter", "scooter_command"):
        classes = 11 if classes is None else classes
        if classes < 2:
            raise ValueError(f"--classes must be at least 2, got {classes}")
        return ScooterConfig(classes=classes, command_input=arch == "scooter_command")
    if arch in ("maze", "maze_command"):
        classes = 3 if classes is None else classes
        if classes < 2:
            raise ValueError(f"--classes must be at least 2, got {classes}")
        return MazeConfig(command_input=arch == "maze_command", classes=classes)
    raise ValueError(f"unknown architecture {arch!r}; choose one of {', '.join(ARCHITECTURES)}")


def build_model(config: Config) -> nn.Module:
    if isinstance(config, SphericalConfig):
        return SphericalNet(config)
    return MazeNet(config) if isinstance(config, MazeConfig) else ScooterNet(config)


def input_shape(config: Config) -> tuple[int, int, int]:
    if isinstance(config, SphericalConfig):
        return (3, config.input_size, config.input_size)
    return (3 if isinstance(config, MazeConfig) else 1, config.input_height, config.input_width)


def takes_previous_command(config: Config) -> bool:
    return isinstance(config, MazeConfig | ScooterConfig) and config.command_input


def channels_last(x: torch.Tensor) -> torch.Tensor:
    """A batch of images with channels innermost, where oneDNN's CPU convolutions and pooling run
    Model 2 about 1.5 times as fast in training and twice in inference. Layout only: the values, the
    weights and the ONNX export (channels outermost) are as they were."""
    return x.contiguous(memory_format=torch.channels_last) if x.ndim == 4 else x
