"""Loss health: stop at the first NaN/inf loss, before it reaches the weights, with the step and the loss
terms (`StopOnNonFiniteLoss`); say when a finite loss grows by orders of magnitude (`LossGrowth`).

A non-finite loss otherwise trains on silently (every later step is NaN too) and the run fails only after
the final evaluation, its results lost. The check runs before backward, so the weights and the
checkpoints written so far are the last finite ones.
"""

from __future__ import annotations

import logging
import math

import lightning as L
import numpy as np
import torch

log = logging.getLogger(__name__)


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


class LossGrowth(L.Callback):
    """Say when a loss term grows by orders of magnitude: a diverging critic (e.g. no target network) trains
    on with finite but exploding losses, and its run's returns mean little.

    Each logged `train/*` term's reference is the median |value| of its first `window` steps (at least
    `floor`, so a term that starts near 0 is not flagged for reaching ordinary sizes); its level is the median
    of its last `window` steps. A level `factor` times the reference or more logs one warning per term, and
    `record()` (results.json "loss_growth") keeps every term's reference, largest level and ratio."""

    def __init__(self, factor: float = 100.0, window: int = 20, floor: float = 1e-2):
        if not factor > 1 or window < 1 or not floor > 0:
            raise ValueError(
                f"LossGrowth needs factor > 1, window >= 1, floor > 0; got {factor}, {window}, {floor}"
            )
        self.factor, self.window, self.floor = float(factor), int(window), float(floor)
        self.history: dict[str, list[float]] = {}
        self.reference: dict[str, float] = {}
        self.largest: dict[str, float] = {}
        self.flagged: list[str] = []

    @staticmethod
    def _terms(trainer: L.Trainer) -> dict[str, float]:
        terms = {}
        for key, value in trainer.callback_metrics.items():
            if not key.startswith("train/") or key.endswith("_epoch") or value.numel() != 1:
                continue
            terms[key.removesuffix("_step")] = abs(float(value))
        return terms

    def on_train_batch_end(self, trainer: L.Trainer, pl_module: L.LightningModule, outputs, batch, batch_idx):
        for key, value in self._terms(trainer).items():
            if not math.isfinite(value):
                continue  # StopOnNonFiniteLoss names those
            recent = self.history.setdefault(key, [])
            recent.append(value)
            if key not in self.reference:
                if len(recent) == self.window:
                    self.reference[key] = max(float(np.median(recent)), self.floor)
                continue
            del recent[: -self.window]
            level = float(np.median(recent))
            self.largest[key] = max(self.largest.get(key, 0.0), level)
            if level >= self.factor * self.reference[key] and key not in self.flagged:
                self.flagged.append(key)
                log.warning(
                    "%s grew %.0fx (median of %d steps: %.4g, first %d steps: %.4g) by global step %d: the "
                    "run may be diverging (a target network copied too often, or lr too high for this batch)",
                    key,
                    level / self.reference[key],
                    self.window,
                    level,
                    self.window,
                    self.reference[key],
                    trainer.global_step,
                )

    def record(self) -> dict:
        terms = {
            key: {
                "reference": ref,
                "largest": self.largest.get(key, ref),
                "ratio": self.largest.get(key, ref) / ref,
            }
            for key, ref in sorted(self.reference.items())
        }
        return {"factor": self.factor, "window": self.window, "terms": terms, "diverged": list(self.flagged)}

    def state_dict(self) -> dict:
        return {"history": self.history, "reference": self.reference, "largest": self.largest,
                "flagged": self.flagged}  # fmt: skip

    def load_state_dict(self, state_dict: dict) -> None:
        self.history = dict(state_dict.get("history", {}))
        self.reference = dict(state_dict.get("reference", {}))
        self.largest = dict(state_dict.get("largest", {}))
        self.flagged = list(state_dict.get("flagged", []))
