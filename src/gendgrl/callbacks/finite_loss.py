"""Stop at the first NaN/inf loss, before it reaches the weights, with the step and the loss terms.

A non-finite loss otherwise trains on silently (every later step is NaN too) and the run fails only after
the final evaluation, its results lost. The check runs before backward, so the weights and the
checkpoints written so far are the last finite ones.
"""

from __future__ import annotations

import math

import lightning as L
import torch


class NonFiniteLossError(RuntimeError):
    """The training loss became NaN or inf; the message names the step and the logged loss terms."""


class StopOnNonFiniteLoss(L.Callback):
    def __init__(self, checkpoint_dir: str | None = None):
        self.checkpoint_dir = checkpoint_dir

    def on_before_backward(self, trainer: L.Trainer, pl_module: L.LightningModule, loss: torch.Tensor):
        value = float(loss.detach())
        if math.isfinite(value):
            return
        # the terms the module logged for this step (BC: none; CQL: td/conservative; IQL: q/v/actor ...)
        terms = {
            key: float(v)
            for key, v in trainer.callback_metrics.items()
            if key.startswith("train/") and key != "train/loss" and v.numel() == 1
        }
        shown = ", ".join(f"{k}={v:.4g}" for k, v in sorted(terms.items())) or "no other terms logged"
        kept = f"; checkpoints so far are kept in {self.checkpoint_dir}" if self.checkpoint_dir else ""
        raise NonFiniteLossError(
            f"training loss is {value} at batch {trainer.fit_loop.epoch_loop.total_batch_idx} (epoch "
            f"{trainer.current_epoch}, global step {trainer.global_step}) "
            f"[{shown}]; stopped before the update{kept}. Check the data for NaN/inf rewards or frames "
            "(`gendgrl-dataset info STORE_DIR`), or lower algo.lr"
        )
