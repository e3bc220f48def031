"""IMPALA ResNet encoder (Espeholt et al. 2018) as used by the paper's BC, CQL, IQL and PPO.

Three stages [16, 32, 32]; each: conv3x3 -> maxpool3x3/2 -> two pre-activation residual blocks.
64x64 -> 8x8x32 = 2048 features -> ReLU -> Linear(2048, hidden) -> ReLU.
Init follows the official code: xavier-uniform convs, orthogonal(sqrt 2) for the fc layer.
"""

from __future__ import annotations

import math

import torch
from torch import nn


def frames_to_float(frames: torch.Tensor, scale: bool = True) -> torch.Tensor:
    """uint8 frames (B, H, W, C) -> float (B, C, H, W) with channels-last strides (free: a permute).

    `scale=False` keeps values in 0..255, which is what the official Q-learning and BC agents saw.
    """
    x = frames.permute(0, 3, 1, 2).float()
    return x.div_(255.0) if scale else x


class ResidualBlock(nn.Module):
    def __init__(self, channels: int):
        super().__init__()
        self.conv0 = nn.Conv2d(channels, channels, 3, padding=1)
        self.conv1 = nn.Conv2d(channels, channels, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.conv1(torch.relu(self.conv0(torch.relu(x))))


class ConvSequence(nn.Module):
    def __init__(self, in_channels: int, out_channels: int):
        super().__init__()
        self.conv = nn.Conv2d(in_channels, out_channels, 3, padding=1)
        self.pool = nn.MaxPool2d(3, stride=2, padding=1)
        self.res0 = ResidualBlock(out_channels)
        self.res1 = ResidualBlock(out_channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.res1(self.res0(self.pool(self.conv(x))))


class ImpalaEncoder(nn.Module):
    """Frames (B, C, 64, 64) float -> features (B, hidden)."""

    def __init__(
        self,
        in_channels: int = 3,
        channels: tuple[int, ...] = (16, 32, 32),
        hidden: int = 256,
        image_size: int = 64,
    ):
        super().__init__()
        stages, c = [], in_channels
        for out in channels:
            stages.append(ConvSequence(c, out))
            c = out
        self.stages = nn.Sequential(*stages)
        side = image_size
        for _ in channels:
            side = math.ceil(side / 2)
        self.fc = nn.Linear(c * side * side, hidden)
        self.out_features = hidden
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.xavier_uniform_(m.weight)
                nn.init.zeros_(m.bias)
        nn.init.orthogonal_(self.fc.weight, gain=math.sqrt(2))
        nn.init.zeros_(self.fc.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = torch.relu(self.stages(x).flatten(1))
        return torch.relu(self.fc(x))


def linear_head(in_features: int, out_features: int, gain: float = 1.0) -> nn.Linear:
    """Output layer with orthogonal init (gain 1 for Q/logit heads, 0.01 for PPO's policy head)."""
    head = nn.Linear(in_features, out_features)
    nn.init.orthogonal_(head.weight, gain=gain)
    nn.init.zeros_(head.bias)
    return head
