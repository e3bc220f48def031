"""Behavioural cloning: cross-entropy on the dataset's actions."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from gendgrl.algos.base import OfflineAlgorithm
from gendgrl.models.impala import ImpalaEncoder, linear_head


class BC(OfflineAlgorithm):
    def __init__(self, hidden: int = 256, **kwargs):
        super().__init__(**kwargs)
        self.save_hyperparameters()
        self.encoder = ImpalaEncoder(hidden=hidden)
        self.policy_head = linear_head(hidden, self.num_actions)

    def action_scores(self, observations: torch.Tensor) -> torch.Tensor:
        return self.policy_head(self.encoder(observations))

    def compute_loss(self, batch):
        logits = self.action_scores(self.preprocess(batch["observations"]))
        loss = F.cross_entropy(logits, batch["actions"])
        return {"loss": loss}
