"""The pipeline of two networks of "Depth Estimation in Sparse Path Networks", as the `event` profile runs it.

Stage 1, EventDepthNet: voxel grids to depth. The paper's network is E2Depth's recurrent UNet
(its reference [47], Table 2: NE = 3 encoders, NR = 2 residual blocks, Nb = 32 base channels)
with spatial attention in place of the recurrence. Here: a head convolution, three strided
encoders each followed by spatial attention, two residual blocks, three upsampling decoders joined
to the encoders by summed skips, and a 1x1 prediction squashed to 0..1 (depth over the clip
distance, as the depth cameras' preprocessing gives it). Nb is 16, half the paper's, for a CPU
at 20 Hz. The paper does not say which spatial attention it uses; this is CBAM's (Woo et al.,
ECCV 2018): a 7x7 convolution over the channel mean and maximum, a sigmoid, and every channel
scaled by it.

Stage 2, PathNet: depth to left / forward / right, Table 3: three 3x3 convolutions with 32, 64
and 128 filters, each with BatchNorm and ReLU (each followed here by 2x2 max-pooling, which
Table 3 leaves open), FC to 256, an LSTM with hidden size 128, and FC 128 -> 3. The depth is
averaged over 2x2 blocks first (32x24), which Table 3 also leaves open: it quarters the
convolutions' cost, and training runs them on every tick of every drive. It runs one step per
tick: the LSTM's hidden and cell state go out and come back in as the contract's state.
"""

import itertools
from dataclasses import dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class EventDepthConfig:
    bins: int = 5  # B, the voxel grid's time bins
    base: int = 16  # Nb: channels after the head, doubled by each encoder
    encoders: int = 3  # NE
    residual_blocks: int = 2  # NR
    kernel: int = 5  # E2Depth's head, encoder and decoder kernels
    input_height: int = 48
    input_width: int = 64
    max_depth_m: float = 10.0  # the output is depth over this, clipped to 1: the far end of most maze views


class SpatialAttention(nn.Module):
    def __init__(self, kernel: int = 7) -> None:
        super().__init__()
        self.conv = nn.Conv2d(2, 1, kernel, padding=kernel // 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        pooled = torch.cat([x.mean(dim=1, keepdim=True), x.amax(dim=1, keepdim=True)], dim=1)
        return x * torch.sigmoid(self.conv(pooled))


class ResidualBlock(nn.Module):
    def __init__(self, channels: int) -> None:
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(channels, channels, 3, padding=1),
            nn.BatchNorm2d(channels),
            nn.ReLU(),
            nn.Conv2d(channels, channels, 3, padding=1),
            nn.BatchNorm2d(channels),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(x + self.body(x))


class EventDepthNet(nn.Module):
    def __init__(self, config: EventDepthConfig) -> None:
        super().__init__()
        self.config = config
        k, pad = config.kernel, config.kernel // 2
        self.head = nn.Sequential(nn.Conv2d(config.bins, config.base, k, padding=pad), nn.ReLU())
        widths = [config.base * 2**i for i in range(config.encoders + 1)]
        self.encoders = nn.ModuleList(
            nn.Sequential(nn.Conv2d(c_in, c_out, k, stride=2, padding=pad), nn.ReLU(), SpatialAttention())
            for c_in, c_out in itertools.pairwise(widths)
        )
        self.residual = nn.Sequential(*(ResidualBlock(widths[-1]) for _ in range(config.residual_blocks)))
        self.decoders = nn.ModuleList(
            nn.Sequential(
                nn.Upsample(scale_factor=2, mode="bilinear", align_corners=False),
                nn.Conv2d(c_in, c_out, k, padding=pad),
                nn.ReLU(),
            )
            for c_in, c_out in zip(widths[:0:-1], widths[-2::-1], strict=True)
        )
        self.predict = nn.Conv2d(config.base, 1, 1)

    def forward(self, voxels: torch.Tensor) -> torch.Tensor:
        x = self.head(voxels)
        skips = [x]
        for encoder in self.encoders:
            x = encoder(x)
            skips.append(x)
        x = self.residual(x)
        for decoder, skip in zip(self.decoders, skips[-2::-1], strict=True):
            x = decoder(x) + skip
        return torch.sigmoid(self.predict(x))


@dataclass(frozen=True)
class PathConfig:
    classes: int = 3  # right, forward, left (REP 103 order)
    channels: tuple[int, int, int] = (32, 64, 128)  # Table 3
    features: int = 256  # Table 3: the CNN's output, flattened, FC to 256
    hidden: int = 128  # Table 3: the LSTM's hidden state
    input_height: int = 48
    input_width: int = 64
    pool: int = 2  # the depth averaged over pool x pool blocks before the convolutions


class PathNet(nn.Module):
    def __init__(self, config: PathConfig) -> None:
        super().__init__()
        self.config = config
        layers: list[nn.Module] = [nn.AvgPool2d(config.pool)]
        channels_in = 1
        for channels_out in config.channels:
            layers += [
                nn.Conv2d(channels_in, channels_out, 3, padding=1),
                nn.BatchNorm2d(channels_out),
                nn.ReLU(),
                nn.MaxPool2d(2),
            ]
            channels_in = channels_out
        shrink = config.pool * 2 ** len(config.channels)
        flat = channels_in * (config.input_height // shrink) * (config.input_width // shrink)
        self.cnn = nn.Sequential(*layers, nn.Flatten(), nn.Linear(flat, config.features), nn.ReLU())
        self.lstm = nn.LSTMCell(config.features, config.hidden)
        self.head = nn.Linear(config.hidden, config.classes)

    def forward(
        self, depth: torch.Tensor, hidden: torch.Tensor, cell: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One tick: (logits, hidden, cell) from a depth map and the state the tick before left."""
        hidden, cell = self.lstm(self.cnn(depth), (hidden, cell))
        return self.head(hidden), hidden, cell

    def sequence(self, depths: torch.Tensor) -> torch.Tensor:
        """Logits (N, T, classes) for depth sequences (N, T, 1, H, W), from a zero state, as the
        runtime starts one after every stop."""
        n, t = depths.shape[:2]
        features = self.cnn(depths.flatten(0, 1)).unflatten(0, (n, t))
        hidden = features.new_zeros(n, self.config.hidden)
        cell = features.new_zeros(n, self.config.hidden)
        logits = []
        for step in range(t):
            hidden, cell = self.lstm(features[:, step], (hidden, cell))
            logits.append(self.head(hidden))
        return torch.stack(logits, dim=1)
