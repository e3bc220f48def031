"""The Trainer every step-timing benchmark uses: no logger, checkpoints, progress bar, summary or validation,
and no epoch limit (the benchmark's own callback stops it), so what is timed is the training step alone."""

from __future__ import annotations

import lightning as L


def timing_trainer(callback: L.Callback, precision: str, accelerator: str = "cpu") -> L.Trainer:
    return L.Trainer(
        accelerator=accelerator,
        devices=1,
        precision=precision,
        max_epochs=-1,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        num_sanity_val_steps=0,
        limit_val_batches=0,
        callbacks=[callback],
    )
