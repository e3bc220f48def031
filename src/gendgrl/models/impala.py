"""IMPALA ResNet encoder (Espeholt et al. 2018) as used by the paper's BC, CQL, IQL, BCQ and PPO.

Three stages [16, 32, 32]; each: conv3x3 -> maxpool3x3/2 -> two pre-activation residual blocks.
64x64 -> 8x8x32 = 2048 features -> ReLU -> Linear(2048, hidden) -> ReLU.
Init follows the official code: xavier-uniform convs, orthogonal(sqrt 2) for the fc layer.

Residual blocks come in two variants (`residual_block`), with the same parameters:
  official:  relu(x) + F(relu(x))   the gen_dgrl `BasicBlock`: its in-place `nn.ReLU` on the input also
                                    rewrites the saved identity, so the skip path is ReLU'd (the default)
  textbook:  x + F(relu(x))         Espeholt et al.'s block (and OpenAI's procgen baselines)
with F = conv3x3 -> ReLU -> conv3x3. The variant changes the function, not the weights' shapes, so a
checkpoint records it (`architecture_record`) and a module can switch it after construction
(`set_residual_block`); checkpoints written before the record existed hold the textbook variant.
"""

from __future__ import annotations

import logging
import math

import torch
from torch import nn

from gendgrl.config_schema import RESIDUAL_BLOCKS  # the choices, declared once with the config's values

log = logging.getLogger(__name__)
#: what checkpoints without an architecture record were trained with (the only variant before the choice)
LEGACY_RESIDUAL_BLOCK = "textbook"


def frames_to_float(frames: torch.Tensor, scale: bool = True) -> torch.Tensor:
    """uint8 frames (B, H, W, C) -> float (B, C, H, W) with channels-last strides (free: a permute).

    `scale=False` keeps values in 0..255, which is what the official Q-learning and BC agents saw.
    """
    x = frames.permute(0, 3, 1, 2).float()
    return x.div_(255.0) if scale else x


def check_residual_block(variant: str) -> str:
    if variant not in RESIDUAL_BLOCKS:
        raise ValueError(
            f"unknown residual_block {variant!r}; choose one of {RESIDUAL_BLOCKS} "
            "(official = relu(x) + F(relu(x)) as gen_dgrl, textbook = x + F(relu(x)))"
        )
    return variant


class ResidualBlock(nn.Module):
    def __init__(self, channels: int, variant: str = "official"):
        super().__init__()
        self.variant = check_residual_block(variant)
        self.conv0 = nn.Conv2d(channels, channels, 3, padding=1)
        self.conv1 = nn.Conv2d(channels, channels, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        pre = torch.relu(x)
        skip = pre if self.variant == "official" else x
        return skip + self.conv1(torch.relu(self.conv0(pre)))

    def extra_repr(self) -> str:
        return f"variant={self.variant}"


class ConvSequence(nn.Module):
    def __init__(self, in_channels: int, out_channels: int, residual_block: str = "official"):
        super().__init__()
        self.conv = nn.Conv2d(in_channels, out_channels, 3, padding=1)
        self.pool = nn.MaxPool2d(3, stride=2, padding=1)
        self.res0 = ResidualBlock(out_channels, residual_block)
        self.res1 = ResidualBlock(out_channels, residual_block)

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
        residual_block: str = "official",
    ):
        super().__init__()
        stages, c = [], in_channels
        for out in channels:
            stages.append(ConvSequence(c, out, residual_block))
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
    """Output layer with orthogonal init (gain 1 for Q/value heads, 0.01 for categorical policy heads)."""
    head = nn.Linear(in_features, out_features)
    nn.init.orthogonal_(head.weight, gain=gain)
    nn.init.zeros_(head.bias)
    return head


# ----- the variant as architecture metadata ---------------------------------------------------------


def residual_block_of(module: nn.Module) -> str | None:
    """The residual-block variant used inside `module` (None if it has no residual blocks)."""
    variants = {m.variant for m in module.modules() if isinstance(m, ResidualBlock)}
    if len(variants) > 1:
        raise ValueError(f"module mixes residual-block variants {sorted(variants)}")
    return variants.pop() if variants else None


def set_residual_block(module: nn.Module, variant: str) -> None:
    """Switch every residual block inside `module` to `variant` (no parameters change)."""
    check_residual_block(variant)
    for m in module.modules():
        if isinstance(m, ResidualBlock):
            m.variant = variant


def architecture_record(module: nn.Module) -> dict[str, str]:
    """What a checkpoint must carry to rebuild the same function: {} for a module without residual blocks."""
    variant = residual_block_of(module)
    return {} if variant is None else {"residual_block": variant}


def restore_architecture(module: nn.Module, record: dict[str, str] | None, source: str) -> None:
    """Make `module` compute what the checkpoint's weights were trained to compute.

    `record` is the checkpoint's `architecture_record` (None: a checkpoint from before records existed,
    which can only hold the textbook block). The checkpoint wins over the module's configured variant,
    since the variant has no parameters of its own; either way it is logged.
    """
    current = residual_block_of(module)
    if current is None:
        return
    if record is None or "residual_block" not in record:
        variant = LEGACY_RESIDUAL_BLOCK
        log.info(
            "%s has no residual-block record (written before it was recorded): loading it with the textbook "
            "block x + F(relu(x)), the only variant at the time",
            source,
        )
    else:
        variant = check_residual_block(record["residual_block"])
    if variant != current:
        log.warning(
            "%s was trained with the %s residual block: switching the model from %s to %s",
            source,
            variant,
            current,
            variant,
        )
        set_residual_block(module, variant)
