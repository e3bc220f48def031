"""Discrete IQL (Kostrikov et al. 2022) in the official update order: V, then Q1 and Q2, then the actor.

    u     = min_i Q'_i(s, a) − V(s)                       (target critics)
    L_V   = E[|τ − 1(u < 0)|·u²]                          (expectile τ; V is stepped first)
    L_Qi  = E[(Q_i(s, a) − (r + γ(1 − d)·V(s')))²]       (V(s') from the V just updated)
    L_π   = −E[min(exp(β·u), 100)·log π(a|s)]             (u from the first line: before V's update)
Five networks, four Adam optimizers (manual optimization); the target critics follow the shared target rule.
"""

from __future__ import annotations

from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from gendgrl.algos.qlearning import QLearningAlgorithm, gather, make_encoder
from gendgrl.models.impala import linear_head


class IQL(QLearningAlgorithm):
    def __init__(self, beta: float = 3.0, expectile: float = 0.8, max_weight: float = 100.0, **kwargs: Any):
        super().__init__(**kwargs)
        self.save_hyperparameters()
        if not 0.0 < expectile < 1.0:
            raise ValueError(f"expectile must be in (0, 1) (got {expectile})")
        # the official `iql_temperature`: it multiplies the advantage, so it is an inverse temperature
        self.beta = beta
        self.expectile = expectile
        self.max_weight = max_weight
        self.automatic_optimization = False

        def network(outputs: int, gain: float = 1.0) -> nn.Module:
            encoder = make_encoder(self.encoder_kind, self.hidden, self.residual_block)
            return nn.Sequential(encoder, linear_head(self.hidden, outputs, gain))

        self.actor = network(self.num_actions, gain=0.01)  # the official Categorical head's init
        self.value = network(1)
        self.q1 = network(self.num_actions)
        self.q2 = network(self.num_actions)
        self.add_target("q1")
        self.add_target("q2")

    def action_scores(self, observations: torch.Tensor) -> torch.Tensor:
        return self.actor(observations)

    def configure_optimizers(self):
        networks = (self.value, self.q1, self.q2, self.actor)  # in the order they are stepped
        return [torch.optim.Adam(m.parameters(), lr=self.lr) for m in networks]

    def _step(self, optimizer, loss: torch.Tensor) -> None:
        optimizer.zero_grad(set_to_none=True)
        self.manual_backward(loss)
        optimizer.step()

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        opt_value, opt_q1, opt_q2, opt_actor = self.optimizers()
        s, a = self.preprocess(batch["observations"]), batch["actions"]

        # 1. V(s) -> the τ-expectile of min_i Q'_i(s, a)
        with torch.no_grad():
            q_target = torch.min(gather(self.target_q1(s), a), gather(self.target_q2(s), a))
        u = q_target - self.value(s).squeeze(1)
        value_loss = (torch.abs(self.expectile - (u < 0).float()) * u.pow(2)).mean()
        self._step(opt_value, value_loss)

        # 2. Q_i(s, a) -> r + γ(1 − d)·V(s'), with the V just updated
        with torch.no_grad():
            next_v = self.value(self.preprocess(batch["next_observations"])).squeeze(1)
            y = self.td_target(batch["rewards"], batch["dones"], next_v)
        critic1_loss = F.mse_loss(gather(self.q1(s), a), y)
        self._step(opt_q1, critic1_loss)
        critic2_loss = F.mse_loss(gather(self.q2(s), a), y)
        self._step(opt_q2, critic2_loss)

        # 3. π: advantage-weighted log-likelihood, with the advantage u from before V's update
        weights = torch.exp(self.beta * u.detach()).clamp(max=self.max_weight)
        actor_loss = -(weights * gather(F.log_softmax(self.actor(s), dim=1), a)).mean()
        self._step(opt_actor, actor_loss)

        loss = value_loss + critic1_loss + critic2_loss + actor_loss  # the official code's logged "loss"
        terms = {"value_loss": value_loss, "critic1_loss": critic1_loss, "critic2_loss": critic2_loss}
        self.log_losses({"loss": loss, **terms, "actor_loss": actor_loss})
        return loss.detach()
