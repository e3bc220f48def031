"""What every offline algorithm shares: preprocessing, the policy seam, action selection, optimizer.

An algorithm subclass defines only what differs (d3rlpy-style): its networks, `compute_loss(batch) -> dict`
(with a "loss" entry) and `action_scores(obs) -> (B, A)` (Q-values or logits). Evaluation sees only
`initial_state` / `act`, the `gendgrl.envs.procgen.Policy` protocol.
"""

from __future__ import annotations

import functools
from typing import Any, ClassVar

import lightning as L
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from gendgrl.config_schema import ACTION_SELECTION
from gendgrl.models.impala import architecture_record, frames_to_float, restore_architecture


def _linear_in_fp32(layer: nn.Linear, x: torch.Tensor) -> torch.Tensor:
    with torch.autocast(x.device.type, enabled=False):
        bias = None if layer.bias is None else layer.bias.float()
        return F.linear(x.float(), layer.weight.float(), bias)


def keep_scores_fp32(module: nn.Module, num_actions: int) -> None:
    """Under autocast, run every Linear layer with `num_actions` outputs (Q-value and logit heads, whose
    argmax is the greedy action) in fp32: bf16 keeps 8 mantissa bits, so close Q-values would tie or swap.
    The weights and the state dict are unchanged; only the layer's forward is replaced."""
    for layer in module.modules():
        if isinstance(layer, nn.Linear) and layer.out_features == num_actions:
            layer.forward = functools.partial(_linear_in_fp32, layer)


def select_actions(
    scores: torch.Tensor, mode: str, epsilon: float = 0.0, generator: torch.Generator | None = None
) -> torch.Tensor:
    """Pick one action per row of `scores`: argmax, a softmax sample, or epsilon-greedy argmax.

    Random choices draw from the CPU `generator` (the same actions on a CPU and a GPU for one seed), so those
    modes return actions on the CPU, where the environments take them: one device-to-host copy per step."""
    if mode == "greedy":
        return scores.argmax(dim=-1)
    if mode == "sample":
        probs = torch.softmax(scores.float(), dim=-1)
        return torch.multinomial(probs.cpu(), 1, generator=generator).squeeze(-1)
    if mode == "epsilon_greedy":
        greedy = scores.argmax(dim=-1).cpu()
        n, num_actions = scores.shape
        explore = torch.rand(n, generator=generator) < epsilon
        random_actions = torch.randint(num_actions, (n,), generator=generator)
        return torch.where(explore, random_actions, greedy)
    raise ValueError(f"unknown action_selection {mode!r}; choose one of {ACTION_SELECTION}")


class OfflineAlgorithm(L.LightningModule):
    """Base LightningModule for offline agents on transitions (BC, BCQ, CQL, IQL)."""

    #: environments this algorithm can train on (checked at start-up, before any data is loaded)
    supported_envs: ClassVar[tuple[str, ...]] = ("procgen",)
    #: what the DataModule must serve: "transitions" or "windows"
    batch_kind: ClassVar[str] = "transitions"

    def __init__(
        self,
        num_actions: int = 15,
        lr: float = 5e-4,
        action_selection: str = "greedy",
        epsilon: float = 0.0,
        scale_pixels: bool = True,
        channels_last: bool = False,
    ):
        super().__init__()
        if action_selection not in ACTION_SELECTION:
            raise ValueError(
                f"unknown action_selection {action_selection!r}; choose one of {ACTION_SELECTION}"
            )
        self.num_actions = num_actions
        self.lr = lr
        self.action_selection = action_selection
        self.epsilon = epsilon
        self.scale_pixels = scale_pixels
        self.channels_last = channels_last
        self._action_rng = torch.Generator().manual_seed(0)

    # ----- what subclasses implement -------------------------------------------------------------
    def compute_loss(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        raise NotImplementedError

    def action_scores(self, observations: torch.Tensor) -> torch.Tensor:
        """(B, A) scores whose argmax is the greedy action: Q-values or policy logits."""
        raise NotImplementedError

    # ----- shared mechanics ----------------------------------------------------------------------
    def preprocess(self, frames: torch.Tensor) -> torch.Tensor:
        """uint8 (B, H, W, C) -> float (B, C, H, W); channels-last strides come from the permute."""
        x = frames_to_float(frames, scale=self.scale_pixels)
        return x.contiguous(memory_format=torch.channels_last) if self.channels_last else x

    def setup(self, stage: str) -> None:
        if self.channels_last:
            self.to(memory_format=torch.channels_last)
        keep_scores_fp32(self, self.num_actions)

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        # the residual-block variant changes the function but not the weights: it travels with them
        checkpoint["gendgrl_architecture"] = architecture_record(self)

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        restore_architecture(self, checkpoint.get("gendgrl_architecture"), "this Lightning checkpoint")

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        losses = self.compute_loss(batch)
        self.log_losses(losses)
        return losses["loss"]

    #: batch size given to `self.log`; None = Lightning infers it (it cannot from a batch of ragged text)
    log_batch_size: ClassVar[int | None] = None

    def log_losses(self, losses: dict[str, torch.Tensor]) -> None:
        terms = {f"train/{k}": v.detach() for k, v in losses.items() if k != "loss"}
        size = self.log_batch_size
        self.log_dict(terms, on_step=True, on_epoch=False, batch_size=size)
        self.log(
            "train/loss", losses["loss"].detach(), prog_bar=True, on_step=True, on_epoch=True, batch_size=size
        )

    def configure_optimizers(self):
        return torch.optim.Adam(self.parameters(), lr=self.lr)

    # ----- the Policy seam used by evaluation ----------------------------------------------------
    def seed_actions(self, seed: int) -> None:
        """Seed the generator behind stochastic action selection (evaluation reproducibility)."""
        self._action_rng.manual_seed(int(seed))

    def bf16_inference(self) -> bool:
        """Roll out in bf16 when training runs in bf16 (batched inference is ~2x faster on CPUs with AMX). The
        trainer's precision is the one `precision: auto` resolved from the hardware (gendgrl.hardware)."""
        trainer = self._trainer
        return trainer is not None and str(trainer.precision).startswith("bf16")

    def initial_state(self, num_envs: int) -> Any:
        return None

    @torch.no_grad()
    def act(
        self,
        observations: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        last_reward: np.ndarray | None = None,
        slots: np.ndarray | None = None,
    ) -> tuple[np.ndarray, Any]:
        was_training = self.training
        self.eval()
        frames = torch.as_tensor(observations, device=self.device)
        with torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.bf16_inference()):
            scores = self.action_scores(self.preprocess(frames)).float()
        actions = select_actions(scores, self.action_selection, self.epsilon, self._action_rng)
        self.train(was_training)
        return actions.cpu().numpy(), state
