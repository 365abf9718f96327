"""The network of the `goal` profile, after "Path Planning for Autonomous Mobile Robots": the current view and the
target view, in greyscale, fused into one 2-channel 224x224 image, to six moves.

The paper's network convolves the 2-channel image as one (64 maps of 75x75 after pooling, six
convolutions pooled to 128x19x19, a flatten to 512 and an FC to 6). A 2-core CPU cannot train
that in the profile's 30 minutes, and a small network of that shape does not learn the task here
(at 8 maps, 0.30 held-out accuracy after 5 epochs): the two views of a pair are turned up to 50
degrees apart, a third of the image, and convolutions over the stacked channels compare them only
a few pixels apart. So this network splits the fused image into its two views, which one trunk of
shared weights turns into maps of 8 rows x 19 columns (a 5x5 convolution with stride 3 gives the
paper's 75x75 maps, then four 3x3 convolutions and pooling), and compares them as a flow network
does: the cosine similarity of the two views' features at every column shift up to SHIFTS columns
either way (each column is 3.7 degrees of the 70-degree view) forms a cost volume. A turn shifts
every column alike; a move forwards spreads the columns from the centre; a move sideways shifts
near things more than far ones. Two convolutions over the cost volume and both views' maps, a
flatten, with the cost volume's mean over the whole view at each shift beside it (where it peaks
is the turn between the views), an FC to 128 and one to 6 decide.
"""

from dataclasses import dataclass

import torch
from torch import nn

SHIFTS = 14  # columns either way: 52 degrees, past the widest turn a pair is sampled with
ROWS = 8  # the trunk's maps are pooled to this many rows: a wall's foot and top say how far it is


@dataclass(frozen=True)
class GoalConfig:
    classes: int = 6  # forward, backward, strafe-left, strafe-right, rotate-CCW, rotate-CW
    size: int = 224
    base: int = 16  # maps of the first convolution; the paper's are 64
    shifts: int = SHIFTS
    dropout: float = 0.3


def _conv(inputs: int, outputs: int, kernel: int = 3, stride: int = 1) -> list[nn.Module]:
    return [
        nn.Conv2d(inputs, outputs, kernel, stride=stride, padding=kernel // 2, bias=False),
        nn.BatchNorm2d(outputs),
        nn.ReLU(),
    ]


class GoalNet(nn.Module):
    def __init__(self, config: GoalConfig) -> None:
        super().__init__()
        self.config = config
        b = config.base
        self.trunk = nn.Sequential(
            *_conv(1, b, kernel=5, stride=3),  # 224 -> 75
            nn.MaxPool2d(2, ceil_mode=True),  # 75 -> 38
            *_conv(b, 2 * b),
            nn.MaxPool2d(2),  # 38 -> 19
            *_conv(2 * b, 2 * b),
            nn.Conv2d(2 * b, 2 * b, 3, padding=1, bias=False),
            nn.BatchNorm2d(2 * b),  # signed features, so that their correlation can be negative
            nn.AdaptiveAvgPool2d((ROWS, 19)),  # rows pooled: the columns carry the turn
        )
        volume = 2 * config.shifts + 1
        self.compare = nn.Sequential(*_conv(volume + 4 * b, 4 * b), *_conv(4 * b, 4 * b), nn.Flatten())
        self.decide = nn.Sequential(
            nn.Dropout(config.dropout),
            nn.Linear(4 * b * ROWS * 19 + volume, 128),
            nn.ReLU(),
            nn.Linear(128, config.classes),
        )

    def forward(self, image: torch.Tensor, goal_image: torch.Tensor) -> torch.Tensor:
        fused = torch.cat([image, goal_image], dim=1)  # the paper's 2-channel input
        batch = fused.shape[0]
        features = self.trunk(fused.reshape(batch * 2, 1, *fused.shape[2:]))
        now, goal = features.reshape(batch, 2, *features.shape[1:]).unbind(1)
        volume = cost_volume(now, goal, self.config.shifts)
        compared = self.compare(torch.cat([volume, nn.functional.relu(now), nn.functional.relu(goal)], dim=1))
        # The whole view's similarity at each shift: where it peaks is the turn between the views.
        return self.decide(torch.cat([compared, volume.mean(dim=(2, 3))], dim=1))


def cost_volume(a: torch.Tensor, b: torch.Tensor, shifts: int) -> torch.Tensor:
    """(B, 2 shifts + 1, H, W): at each place of a, the cosine similarity of its features with
    b's that many columns to the right (negative: to the left), 0 where b is beyond its edge."""
    width = a.shape[-1]
    a, b = nn.functional.normalize(a, dim=1), nn.functional.normalize(b, dim=1)
    padded = nn.functional.pad(b, (shifts, shifts))
    return torch.stack(
        [(a * padded[..., shifts + d : shifts + d + width]).sum(dim=1) for d in range(-shifts, shifts + 1)], dim=1
    )
