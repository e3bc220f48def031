"""Discrete BCQ (Fujimoto et al. 2019): Q-learning restricted to actions the data's policy G would take.

    allowed(s, a) = G(a|s) / max_a' G(a'|s) > threshold
    a'  = argmax over allowed(s', ·) of Q(s', ·)            (online network picks; target network scores)
    loss = Huber(Q(s, a), r + γ(1 − d)·Q'(s', a')) + NLL(G(·|s), a) + 0.01·mean(logits_G(s)²)
Acting uses the same rule: argmax over allowed actions of Q.
"""

from __future__ import annotations

import math
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from gendgrl.algos.qlearning import QLearningAlgorithm, SmallEncoder, gather
from gendgrl.models.impala import ConvSequence

MASKED = -1e8  # the official code's "minus infinity" for disallowed actions


class ImpalaTrunk(nn.Module):
    """The official `bcqresnetbase` trunk: IMPALA stages [16, 32, 32], a ReLU after each, flattened (2048)."""

    def __init__(
        self,
        in_channels: int = 3,
        channels: tuple[int, ...] = (16, 32, 32),
        image_size: int = 64,
        residual_block: str = "official",
    ):
        super().__init__()
        stages, c = [], in_channels
        for out in channels:
            stages += [ConvSequence(c, out, residual_block), nn.ReLU()]
            c = out
        self.stages = nn.Sequential(*stages)
        self.out_features = c * math.ceil(image_size / 2 ** len(channels)) ** 2
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.xavier_uniform_(m.weight)
                nn.init.zeros_(m.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.stages(x).flatten(1)


def mlp_head(features: int, hidden: int, outputs: int) -> nn.Module:
    return nn.Sequential(nn.Linear(features, hidden), nn.ReLU(), nn.Linear(hidden, outputs))  # default init


class BCQNetwork(nn.Module):
    """A shared trunk, then a Q head and an imitation head G (each Linear -> ReLU -> Linear)."""

    def __init__(
        self, num_actions: int, hidden: int = 256, encoder: str = "impala", residual_block: str = "official"
    ):
        super().__init__()
        if encoder == "impala":
            self.trunk = ImpalaTrunk(residual_block=residual_block)
        else:
            self.trunk = SmallEncoder(hidden=hidden)
        features = self.trunk.out_features
        self.q_head = mlp_head(features, hidden, num_actions)
        self.imitation_head = mlp_head(features, hidden, num_actions)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """-> (Q-values, imitation logits), each (B, A)."""
        features = self.trunk(x)
        return self.q_head(features), self.imitation_head(features)


def check_threshold(threshold: float) -> float:
    if not 0.0 <= threshold < 1.0:
        raise ValueError(
            f"threshold must be in [0, 1), so the likeliest action stays allowed (got {threshold})"
        )
    return threshold


class BCQ(QLearningAlgorithm):
    def __init__(self, threshold: float = 0.5, **kwargs: Any):
        super().__init__(**kwargs)
        self.save_hyperparameters()
        self.threshold = check_threshold(threshold)
        self.network = BCQNetwork(self.num_actions, self.hidden, self.encoder_kind, self.residual_block)
        self.add_target("network")

    def restrict(self, q: torch.Tensor, imitation_logits: torch.Tensor) -> torch.Tensor:
        """Q with actions whose G(a|s)/max G <= threshold set to -1e8, so argmax is BCQ's action."""
        probs = imitation_logits.softmax(dim=1)
        allowed = probs / probs.max(dim=1, keepdim=True).values > self.threshold
        return q.masked_fill(~allowed, MASKED)

    def action_scores(self, observations: torch.Tensor) -> torch.Tensor:
        return self.restrict(*self.network(observations))

    def compute_loss(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        with torch.no_grad():
            next_obs = self.preprocess(batch["next_observations"])
            next_actions = self.restrict(*self.network(next_obs)).argmax(dim=1)
            next_q = gather(self.target_network(next_obs)[0], next_actions)
            y = self.td_target(batch["rewards"], batch["dones"], next_q)
        q, imitation_logits = self.network(self.preprocess(batch["observations"]))
        td_loss = F.smooth_l1_loss(gather(q, batch["actions"]), y)
        imitation_loss = F.cross_entropy(imitation_logits, batch["actions"])  # NLL of log G(a|s)
        logit_penalty = imitation_logits.pow(2).mean()
        loss = td_loss + imitation_loss + 0.01 * logit_penalty
        return {
            "loss": loss,
            "td_loss": td_loss,
            "imitation_loss": imitation_loss,
            "logit_penalty": logit_penalty,
        }
