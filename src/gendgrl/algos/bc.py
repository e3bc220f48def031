"""Behavioural cloning: cross-entropy on the dataset's actions.

The network is the official BC's: the IMPALA encoder (`pporesnetbase` without its actor layer) and a
categorical head initialized orthogonally with gain 0.01 (gen_dgrl `Categorical`). Evaluation samples from
the softmax by default, as the official BC did (its eval_eps 0.001 != 0 selects sampling).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from gendgrl.algos.base import OfflineAlgorithm
from gendgrl.models.impala import ImpalaEncoder, linear_head

POLICY_HEAD_GAIN = 0.01  # the official categorical head: near-uniform logits at init


class BC(OfflineAlgorithm):
    def __init__(
        self, hidden: int = 256, residual_block: str = "official", action_selection: str = "sample", **kwargs
    ):
        super().__init__(action_selection=action_selection, **kwargs)
        self.save_hyperparameters()
        self.encoder = ImpalaEncoder(hidden=hidden, residual_block=residual_block)
        self.policy_head = linear_head(hidden, self.num_actions, gain=POLICY_HEAD_GAIN)

    def action_scores(self, observations: torch.Tensor) -> torch.Tensor:
        return self.policy_head(self.encoder(observations))

    def compute_loss(self, batch):
        logits = self.action_scores(self.preprocess(batch["observations"]))
        loss = F.cross_entropy(logits, batch["actions"])
        return {"loss": loss}
