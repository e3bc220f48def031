"""Validation rollouts on WebShop goals during offline training: they drive checkpointing and early stopping.

Every `every_n_epochs`-th epoch the policy plays each of the first `goals` goals of the validation split once
(null = all of them; the paper rolled out on all of [500, 1500)) and logs `val/return` (the score, mean
reward x 100, what ModelCheckpoint / EarlyStopping in conf/callbacks monitor) and `val/success_rate`.
The same goals at every evaluation, and the policy's sampling reseeded each time, so epochs compare fairly.
The interval mechanics (evaluation epochs, monitors that must follow them) are `PeriodicEvaluation`'s.
"""

from __future__ import annotations

from typing import Any

import lightning as L

from gendgrl.callbacks.online_eval import PeriodicEvaluation


class WebShopEvaluation(PeriodicEvaluation):
    metrics = ("val/return", "val/success_rate")
    prog_bar_metric = "val/return"

    def __init__(self, env: dict[str, Any], split: str = "val", goals: int | None = None, seed: int = 0,
                 every_n_epochs: int = 1):  # fmt: skip
        super().__init__(every_n_epochs)
        self.env_cfg = dict(env)
        self.split = split
        self.goals = goals
        self.seed = seed

    def goal_indices(self) -> list[int]:
        from gendgrl.envs.webshop.factory import goal_splits, make_shop

        split = goal_splits(make_shop(self.env_cfg), self.env_cfg)[self.split]
        indices = list(split.indices())
        return indices if self.goals is None else indices[: int(self.goals)]

    def evaluate(self, pl_module: L.LightningModule, epoch: int) -> dict[str, float]:
        from gendgrl.envs.webshop.factory import eval_env, make_shop, query_fn
        from gendgrl.envs.webshop.rollout import evaluate

        shop = make_shop(self.env_cfg)
        pl_module.seed_actions(self.seed)
        result = evaluate(pl_module, eval_env(shop, self.env_cfg, self.seed), self.goal_indices(),
                          query_fn(self.env_cfg, shop))  # fmt: skip
        return {"val/return": float(result["score"]), "val/success_rate": float(result["success_rate"])}
