"""Online evaluation during offline training: validation rollouts drive checkpointing and early stopping.

Runs at the end of every `every_n_epochs`-th training epoch; logs `val/return` and `val/normalized_return`.
Lightning's `ModelCheckpoint` and `EarlyStopping` (conf/callbacks) monitor `val/return`: Lightning runs those
monitoring callbacks after the others in `on_train_epoch_end`, so they see this epoch's value. To evaluate
every N optimizer steps instead, set the DataModule's `steps_per_epoch: N` so that an "epoch" is N steps.
"""

from __future__ import annotations

from typing import Any

import lightning as L
import numpy as np

from gendgrl.envs import procgen


class OnlineEvaluation(L.Callback):
    def __init__(
        self,
        game: str,
        split: dict[str, Any],
        episodes: int = 50,
        num_envs: int = 16,
        seed: int = 0,
        every_n_epochs: int = 1,
        distribution_mode: str = "easy",
        normalization: str = "cobbe2020_easy",
        max_episode_steps: int | None = None,
        fixed_levels: bool = True,
        progress: bool = False,
    ):
        procgen.check_game(game)
        self.game = game
        self.split = procgen.LevelSplit.from_config(dict(split))
        self.episodes = episodes
        self.num_envs = num_envs
        self.seed = seed
        self.every_n_epochs = every_n_epochs
        self.distribution_mode = distribution_mode
        self.normalization = normalization
        self.max_episode_steps = max_episode_steps
        # Same levels at every evaluation (a fair comparison between epochs) unless asked otherwise.
        self.fixed_levels = fixed_levels
        self.progress = progress

    def _evaluate(self, pl_module: L.LightningModule, epoch: int):
        seed = self.seed if self.fixed_levels else self.seed + epoch
        if hasattr(pl_module, "seed_actions"):
            pl_module.seed_actions(seed)
        return procgen.evaluate(
            pl_module,
            self.game,
            self.split,
            episodes=self.episodes,
            num_envs=self.num_envs,
            seed=seed,
            distribution_mode=self.distribution_mode,
            max_episode_steps=self.max_episode_steps,
            progress=self.progress,
        )

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        epoch = trainer.current_epoch
        if (epoch + 1) % self.every_n_epochs != 0:
            return
        result = self._evaluate(pl_module, epoch)
        mean = float(np.mean(result.returns))
        normalized = float(np.mean(procgen.normalize(self.game, result.returns, self.normalization)))
        # Logged from the callback so ModelCheckpoint/EarlyStopping see it in this same hook.
        pl_module.log("val/return", mean, on_epoch=True, prog_bar=True)
        pl_module.log("val/normalized_return", normalized, on_epoch=True)
