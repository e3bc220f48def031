"""Discrete CQL (Kumar et al. 2020) on a double DQN: push down logsumexp_a Q(s, a), push up Q(s, a_data).

loss = Huber(Q(s, a), r + γ(1 − d)·Q'(s', argmax_a' Q(s', a'))) + α·E[logsumexp_a Q(s, a) − Q(s, a)]
"""

from __future__ import annotations

from typing import Any

import torch
import torch.nn.functional as F

from gendgrl.algos.qlearning import DoubleDQN, gather


def conservative_penalty(q: torch.Tensor, q_data: torch.Tensor) -> torch.Tensor:
    """E[logsumexp_a Q(s, a) - Q(s, a_data)] over (B, A) Q-values (-inf entries: actions a state lacks)."""
    return (torch.logsumexp(q, dim=1) - q_data).mean()


class CQL(DoubleDQN):
    def __init__(self, alpha: float = 4.0, **kwargs: Any):
        super().__init__(**kwargs)
        self.save_hyperparameters()
        self.alpha = alpha

    def compute_loss(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        q = self.q(self.preprocess(batch["observations"]))
        q_data = gather(q, batch["actions"])
        td_loss = F.smooth_l1_loss(q_data, self.double_dqn_target(batch))
        conservative_loss = conservative_penalty(q, q_data)
        loss = td_loss + self.alpha * conservative_loss
        return {"loss": loss, "td_loss": td_loss, "conservative_loss": conservative_loss}
