"""The official gen_dgrl IMPALA networks, re-implemented from their specification, for equivalence tests.

A re-implementation (not copied code) of facebookresearch/gen_dgrl `procgen/utils/archs.py` as it behaves:
`Conv2d_tf` (TF "SAME" padding), `BasicBlock` (whose in-place ReLU on its input also rewrites the saved
identity), `PPOResNetBaseEncoder` (stages [16, 32, 32], ReLU -> fc -> ReLU, optional `actor_linear`) and
`BCQResnetBaseEncoder`. Inputs are NCHW float frames in 0..255, as the official agents fed them.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class Conv2dTF(nn.Conv2d):
    """Conv2d with TensorFlow's "SAME" padding: out = ceil(in / stride), an odd extra pixel at the end."""

    def _same_padding(self, size: int, dim: int) -> tuple[int, int]:
        kernel = (self.weight.size(dim + 2) - 1) * self.dilation[dim] + 1
        out = (size + self.stride[dim] - 1) // self.stride[dim]
        total = max(0, (out - 1) * self.stride[dim] + kernel - size)
        return total % 2, total

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        rows_odd, rows = self._same_padding(x.size(2), 0)
        cols_odd, cols = self._same_padding(x.size(3), 1)
        if rows_odd or cols_odd:
            x = F.pad(x, [0, cols_odd, 0, rows_odd])
        return F.conv2d(
            x, self.weight, self.bias, self.stride, (rows // 2, cols // 2), self.dilation, self.groups
        )


class BasicBlock(nn.Module):
    def __init__(self, channels: int):
        super().__init__()
        self.conv1 = Conv2dTF(channels, channels, kernel_size=3, stride=1, padding=(1, 1))
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = Conv2dTF(channels, channels, kernel_size=3, stride=1, padding=(1, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x
        out = self.relu(x)  # in place: `identity` is the same tensor, so it is ReLU'd as well
        out = self.conv1(out)
        out = self.relu(out)
        out = self.conv2(out)
        out += identity
        return out


class PPOResNetBaseEncoder(nn.Module):
    def __init__(
        self, in_channels=3, num_actions=15, hidden=256, channels=(16, 32, 32), use_actor_linear=True
    ):
        super().__init__()
        self.use_actor_linear = use_actor_linear
        self.layer1 = self._make_layer(in_channels, channels[0])
        self.layer2 = self._make_layer(channels[0], channels[1])
        self.layer3 = self._make_layer(channels[1], channels[2])
        self.relu = nn.ReLU()
        self.fc = nn.Linear(2048, hidden)
        if use_actor_linear:
            self.actor_linear = nn.Linear(hidden, num_actions)

    @staticmethod
    def _make_layer(in_channels: int, out_channels: int) -> nn.Sequential:
        return nn.Sequential(
            Conv2dTF(in_channels, out_channels, kernel_size=3, stride=1),
            nn.MaxPool2d(kernel_size=3, stride=2, padding=1),
            BasicBlock(out_channels),
            BasicBlock(out_channels),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.layer3(self.layer2(self.layer1(x)))
        x = self.relu(x.reshape(x.size(0), -1))
        x = self.relu(self.fc(x))
        return self.actor_linear(x) if self.use_actor_linear else x


def copy_official_weights(official: PPOResNetBaseEncoder, encoder: nn.Module, head: nn.Linear | None) -> None:
    """Load the official network's weights into gendgrl's `ImpalaEncoder` (+ a linear head), by name."""
    source = official.state_dict()
    target = {}
    for stage in range(3):
        layer, ours = f"layer{stage + 1}", f"stages.{stage}"
        for kind in ("weight", "bias"):
            target[f"{ours}.conv.{kind}"] = source[f"{layer}.0.{kind}"]
            for block in (0, 1):
                for conv in (0, 1):
                    target[f"{ours}.res{block}.conv{conv}.{kind}"] = source[
                        f"{layer}.{block + 2}.conv{conv + 1}.{kind}"
                    ]
    target["fc.weight"], target["fc.bias"] = source["fc.weight"], source["fc.bias"]
    encoder.load_state_dict(target)
    if head is not None:
        head.load_state_dict({"weight": source["actor_linear.weight"], "bias": source["actor_linear.bias"]})


class BCQResnetBaseEncoder(nn.Module):
    """The official `bcqresnetbase`: the same stages, a ReLU after each, Q and imitation heads 2048->h->A."""

    def __init__(self, in_channels=3, num_actions=15, hidden=256, channels=(16, 32, 32)):
        super().__init__()
        self.conv1 = PPOResNetBaseEncoder._make_layer(in_channels, channels[0])
        self.conv2 = PPOResNetBaseEncoder._make_layer(channels[0], channels[1])
        self.conv3 = PPOResNetBaseEncoder._make_layer(channels[1], channels[2])
        self.q1, self.q2 = nn.Linear(2048, hidden), nn.Linear(hidden, num_actions)
        self.i1, self.i2 = nn.Linear(2048, hidden), nn.Linear(hidden, num_actions)

    def forward(self, x: torch.Tensor):
        c = F.relu(self.conv3(F.relu(self.conv2(F.relu(self.conv1(x))))))
        q = F.relu(self.q1(c.reshape(-1, 2048)))
        i = self.i2(F.relu(self.i1(c.reshape(-1, 2048))))
        return self.q2(q), F.log_softmax(i, dim=1), i


def copy_official_bcq_weights(official: BCQResnetBaseEncoder, network: nn.Module) -> None:
    """Load the official BCQ network's weights into gendgrl's `BCQNetwork`, by name."""
    source = official.state_dict()
    target = {}
    for stage in range(3):
        layer, ours = f"conv{stage + 1}", f"trunk.stages.{2 * stage}"  # stages interleave ConvSequence, ReLU
        for kind in ("weight", "bias"):
            target[f"{ours}.conv.{kind}"] = source[f"{layer}.0.{kind}"]
            for block in (0, 1):
                for conv in (0, 1):
                    target[f"{ours}.res{block}.conv{conv}.{kind}"] = source[
                        f"{layer}.{block + 2}.conv{conv + 1}.{kind}"
                    ]
    for head, (first, second) in (("q_head", ("q1", "q2")), ("imitation_head", ("i1", "i2"))):
        for kind in ("weight", "bias"):
            target[f"{head}.0.{kind}"] = source[f"{first}.{kind}"]
            target[f"{head}.2.{kind}"] = source[f"{second}.{kind}"]
    network.load_state_dict(target)
