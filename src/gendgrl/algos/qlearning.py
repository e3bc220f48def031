"""What BCQ, CQL and IQL share: target networks, TD targets, the optimizer; and the double DQN they build on.

Target networks follow one of two rules (`target_update`):
  hard:   θ' ← θ after the gradient step of update k whenever k % target_update_freq == 0 (k counts from 0,
          so the first update also copies; the official code's rule).
  polyak: θ' ← τθ + (1−τ)θ' after every update (the official flag existed but no config enabled it, so its
          `tau` values never took effect).
Target networks are submodules (saved in checkpoints, moved with the module) but hold no gradients and are
left out of every optimizer. The update counter is a buffer, so a resumed run keeps the schedule.
"""

from __future__ import annotations

import copy
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from gendgrl.algos.base import OfflineAlgorithm
from gendgrl.config_schema import ENCODERS, TARGET_UPDATES
from gendgrl.models.impala import ImpalaEncoder, check_residual_block, linear_head


class SmallEncoder(nn.Module):
    """A cheap stand-in for the IMPALA trunk (tests, smoke runs): one 8x8/8 conv -> Linear -> ReLU."""

    def __init__(self, in_channels: int = 3, hidden: int = 64, image_size: int = 64, channels: int = 16):
        super().__init__()
        self.conv = nn.Conv2d(in_channels, channels, kernel_size=8, stride=8)
        self.fc = nn.Linear(channels * (image_size // 8) ** 2, hidden)
        self.out_features = hidden

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.fc(torch.relu(self.conv(x)).flatten(1)))


def make_encoder(kind: str, hidden: int, residual_block: str = "official") -> nn.Module:
    """Frames (B, 3, 64, 64) -> features (B, hidden): "impala" (the paper's network) or "small" (tests)."""
    if kind == "impala":
        return ImpalaEncoder(hidden=hidden, residual_block=residual_block)
    if kind == "small":
        return SmallEncoder(hidden=hidden)
    raise ValueError(f"unknown encoder {kind!r}; choose one of {ENCODERS}")


def gather(values: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
    """values[i, actions[i]] for (B, A) values and (B,) int64 actions."""
    return values.gather(1, actions.unsqueeze(1)).squeeze(1)


class QLearningAlgorithm(OfflineAlgorithm):
    """Base for offline Q-learning agents: subclasses build networks, then call `add_target(name)`."""

    def __init__(
        self,
        gamma: float = 0.99,
        target_update: str = "hard",
        target_update_freq: int = 1000,
        tau: float = 0.005,
        encoder: str = "impala",
        hidden: int = 256,
        residual_block: str = "official",
        **kwargs: Any,
    ):
        super().__init__(**kwargs)
        if target_update not in TARGET_UPDATES:
            raise ValueError(f"unknown target_update {target_update!r}; choose one of {TARGET_UPDATES}")
        if target_update == "hard" and int(target_update_freq) < 1:
            raise ValueError(f"target_update_freq must be >= 1 (got {target_update_freq})")
        if target_update == "polyak" and not 0.0 < tau <= 1.0:
            raise ValueError(f"tau must be in (0, 1] for polyak updates (got {tau})")
        if encoder is not None and encoder not in ENCODERS:  # None: the subclass builds its own (WebShop)
            raise ValueError(f"unknown encoder {encoder!r}; choose one of {ENCODERS}")
        self.gamma = gamma
        self.target_update = target_update
        self.target_update_freq = int(target_update_freq)
        self.tau = tau
        self.encoder_kind = encoder
        self.hidden = hidden
        self.residual_block = check_residual_block(residual_block)  # IMPALA trunks (gendgrl.models.impala)
        self._target_of: dict[str, str] = {}  # online submodule name -> its target's name
        self.register_buffer("num_updates", torch.zeros((), dtype=torch.long))

    # ----- target networks -----------------------------------------------------------------------
    def add_target(self, name: str) -> nn.Module:
        """Register `target_<name>`, a frozen copy of submodule `name`."""
        target = copy.deepcopy(getattr(self, name)).requires_grad_(False)
        setattr(self, f"target_{name}", target)
        self._target_of[name] = f"target_{name}"
        return target

    def online_parameters(self) -> list[nn.Parameter]:
        targets = {id(p) for t in self._target_of.values() for p in getattr(self, t).parameters()}
        return [p for p in self.parameters() if id(p) not in targets]

    @torch.no_grad()
    def update_targets(self) -> None:
        """Apply the target rule once; call after each update's gradient step(s)."""
        step = int(self.num_updates)
        for name, target_name in self._target_of.items():
            online, target = getattr(self, name), getattr(self, target_name)
            if self.target_update == "polyak":
                for p_target, p in zip(target.parameters(), online.parameters(), strict=True):
                    p_target.lerp_(p, self.tau)  # θ' + τ(θ − θ') = τθ + (1−τ)θ'
            elif step % self.target_update_freq == 0:
                target.load_state_dict(online.state_dict())
        self.num_updates += 1

    def on_train_batch_end(self, outputs: Any, batch: Any, batch_idx: int) -> None:
        self.update_targets()  # Lightning calls this after the optimizer step(s) of the batch

    # ----- shared pieces of the update -----------------------------------------------------------
    def td_target(
        self, rewards: torch.Tensor, dones: torch.Tensor, next_values: torch.Tensor
    ) -> torch.Tensor:
        """y = r + γ(1 − d)·v(s'): no bootstrap past a terminal (done includes time-outs in the data)."""
        return rewards + self.gamma * (1.0 - dones) * next_values

    def configure_optimizers(self):
        return torch.optim.Adam(self.online_parameters(), lr=self.lr)


class DoubleDQN(QLearningAlgorithm):
    """Offline double DQN (van Hasselt et al. 2016) with a Huber TD loss; CQL adds one term to it."""

    def __init__(self, **kwargs: Any):
        super().__init__(**kwargs)
        self.save_hyperparameters()
        # the paper's network: IMPALA trunk (fc to `hidden`) + a linear Q head (official `pporesnetbase`)
        encoder = make_encoder(self.encoder_kind, self.hidden, self.residual_block)
        self.q = nn.Sequential(encoder, linear_head(self.hidden, self.num_actions))
        self.add_target("q")

    def action_scores(self, observations: torch.Tensor) -> torch.Tensor:
        return self.q(observations)

    @torch.no_grad()
    def double_dqn_target(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """y = r + γ(1 − d)·Q'(s', argmax_a Q(s', a)): the online net picks a', the target net scores it."""
        next_obs = self.preprocess(batch["next_observations"])
        next_actions = self.q(next_obs).argmax(dim=1)
        return self.td_target(batch["rewards"], batch["dones"], gather(self.target_q(next_obs), next_actions))

    def compute_loss(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        q_data = gather(self.q(self.preprocess(batch["observations"])), batch["actions"])
        td_loss = F.smooth_l1_loss(q_data, self.double_dqn_target(batch))
        return {"loss": td_loss, "td_loss": td_loss}
