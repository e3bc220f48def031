"""Online evaluation during offline training: validation rollouts drive checkpointing and early stopping.

`PeriodicEvaluation` is the environment-independent part: every `every_n_epochs`-th training epoch it asks
`evaluate()` for metrics and logs them. `OnlineEvaluation` rolls a Procgen policy out on validation levels and
logs `val/return` and `val/normalized_return`; an evaluation callback for another environment subclasses
`PeriodicEvaluation` the same way.

Lightning's `ModelCheckpoint` and `EarlyStopping` (conf/callbacks) monitor `val/return`: Lightning runs those
monitoring callbacks after the others in `on_train_epoch_end`, so they see this epoch's value. They must look
only at epochs that evaluated (between evaluations `val/return` is missing or stale), so both take the same
`every_n_epochs` (`ModelCheckpoint(every_n_epochs=N)`, `EvaluationEarlyStopping(every_n_epochs=N)`; the
default callbacks interpolate it), which makes early-stopping patience count evaluations; `setup` refuses a
mismatch. To evaluate every N optimizer steps instead, set the DataModule's `steps_per_epoch: N`.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any, ClassVar

import lightning as L
import numpy as np
from lightning.pytorch.callbacks import EarlyStopping, ModelCheckpoint

from gendgrl.envs import procgen
from gendgrl.errors import ConfigError
from gendgrl.utils import atomic_write_json

log = logging.getLogger(__name__)


def _check_interval(every_n_epochs: int) -> int:
    if int(every_n_epochs) < 1:
        raise ValueError(f"every_n_epochs must be >= 1 (got {every_n_epochs})")
    return int(every_n_epochs)


def read_curve(path: Path, before_epoch: int) -> dict[str, Any]:
    """The learning curve at `path`, keeping the points of epochs before `before_epoch` (the later ones are an
    earlier run's, or an interrupted epoch's: this run evaluates them again). A curve that cannot be read is
    refused naming it: its earlier points exist nowhere else."""
    try:
        curve = json.loads(path.read_text())
        return {**curve, "points": [p for p in curve["points"] if int(p["epoch"]) < before_epoch]}
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ConfigError(
            f"{path} cannot be read ({type(err).__name__}: {err}), and this resumed run would add to it: "
            "restore it, or delete it to record the curve from this epoch on (earlier points are lost)"
        ) from None


def evaluates_at(epoch: int, every_n_epochs: int) -> bool:
    """Whether the epoch (0-based) ends with an evaluation: epochs N-1, 2N-1, ..."""
    return (epoch + 1) % every_n_epochs == 0


class PeriodicEvaluation(L.Callback):
    """Evaluate the policy at the end of every `every_n_epochs`-th training epoch and log the metrics."""

    #: metric names `evaluate` returns (what checkpointing / early stopping may monitor)
    metrics: ClassVar[tuple[str, ...]] = ()
    #: the metric shown in the progress bar
    prog_bar_metric: ClassVar[str | None] = None
    #: the learning curve every evaluation is recorded in (subclasses: their `curve_path` argument)
    curve_path: Path | None = None

    def __init__(self, every_n_epochs: int = 1):
        self.every_n_epochs = _check_interval(every_n_epochs)

    def evaluate(self, pl_module: L.LightningModule, epoch: int) -> dict[str, float]:
        raise NotImplementedError

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        """Refuse monitors of our metrics that would read them at other epochs than ours."""
        for cb in trainer.callbacks:
            if getattr(cb, "monitor", None) not in self.metrics:
                continue
            interval = _monitor_interval(cb)
            if interval != self.every_n_epochs:
                name = type(cb).__name__
                hint = (
                    "use gendgrl.callbacks.online_eval.EvaluationEarlyStopping"
                    if isinstance(cb, EarlyStopping) and not isinstance(cb, EvaluationEarlyStopping)
                    else f"set its every_n_epochs={self.every_n_epochs}"
                )
                raise ValueError(
                    f"{name}(monitor={cb.monitor!r}) checks every {interval} epoch(s) but {cb.monitor} is "
                    f"evaluated every {self.every_n_epochs}: {hint}"
                )

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        """Before the first update: a curve.json already in the run folder keeps the epochs before this
        run's first (a fresh run, or `overwrite=true`, starts a new curve; a run resumed from an older
        checkpoint drops the epochs it trains again), and an unreadable one stops a resumed run here."""
        if self.curve_path is None or not self.curve_path.exists():
            return
        epoch = trainer.current_epoch
        curve = read_curve(self.curve_path, epoch) if epoch > 0 else {"points": []}
        if curve["points"]:
            atomic_write_json(self.curve_path, curve)
        else:
            self.curve_path.unlink()

    def record_point(self, header: dict[str, Any], point: dict[str, Any]) -> None:
        """Add this evaluation's `point` to the curve (rewritten atomically, under `header`), in place of any
        point of its epoch or a later one."""
        kept = read_curve(self.curve_path, point["epoch"])["points"] if self.curve_path.is_file() else []
        atomic_write_json(self.curve_path, {**header, "points": [*kept, point]})

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        epoch = trainer.current_epoch
        if not evaluates_at(epoch, self.every_n_epochs):
            return
        for name, value in self.evaluate(pl_module, epoch).items():
            # Logged from the callback so ModelCheckpoint/EarlyStopping see it in this same hook; one value
            # per evaluation (batch_size: nothing to infer from a text batch).
            pl_module.log(name, value, on_epoch=True, prog_bar=name == self.prog_bar_metric, batch_size=1)


def batches_done(pl_module: L.LightningModule) -> int | None:
    if pl_module._trainer is None:
        return None
    return int(pl_module.trainer.fit_loop.epoch_loop.batch_progress.total.completed)


def _monitor_interval(callback: L.Callback) -> int | None:
    """Every how many epochs a ModelCheckpoint / EarlyStopping reads its monitor (None: unknown)."""
    if isinstance(callback, EvaluationEarlyStopping):
        return callback.every_n_epochs
    if isinstance(callback, EarlyStopping):
        return 1
    if isinstance(callback, ModelCheckpoint):
        return callback.every_n_epochs
    return None


class EvaluationEarlyStopping(EarlyStopping):
    """Lightning's `EarlyStopping`, checked only at epochs that evaluated, so `patience` counts evaluations.

    The paper: stop when validation return has not improved for 10 evaluations (the official code checked
    only at its evaluation epochs too, with an absolute `min_delta` of 0.1 in raw return).
    """

    def __init__(self, *args: Any, every_n_epochs: int = 1, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.every_n_epochs = _check_interval(every_n_epochs)

    @property
    def state_key(self) -> str:
        # Lightning's EarlyStopping key: a run checkpointed with the plain callback resumes its patience
        return f"EarlyStopping{repr({'monitor': self.monitor, 'mode': self.mode})}"

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if evaluates_at(trainer.current_epoch, self.every_n_epochs):
            super().on_train_epoch_end(trainer, pl_module)


class OnlineEvaluation(PeriodicEvaluation):
    """Procgen: `episodes` rollouts on the validation levels; logs `val/return`, `val/normalized_return`."""

    metrics = ("val/return", "val/normalized_return")
    prog_bar_metric = "val/return"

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
        curve_path: str | None = None,
    ):
        super().__init__(every_n_epochs)
        procgen.check_game(game)
        self.game = game
        self.split = procgen.LevelSplit.from_config(dict(split))
        self.episodes = episodes
        self.num_envs = num_envs
        self.seed = seed
        self.distribution_mode = distribution_mode
        self.normalization = normalization
        self.max_episode_steps = max_episode_steps
        # Same levels at every evaluation (a fair comparison between epochs) unless asked otherwise.
        self.fixed_levels = fixed_levels
        self.progress = progress
        # every evaluation's record (the learning curve), rewritten atomically after each: a resumed run
        # replaces the epochs it evaluates again
        self.curve_path = Path(curve_path) if curve_path else None
        self._warned_one_trajectory = False

    def rollouts(self, pl_module: L.LightningModule, epoch: int) -> procgen.EvalResult:
        # the module is on the training device here (a GPU where there is one): `act` runs the batched
        # forward there and copies only the actions back; the environments step on the CPU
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

    def evaluate(self, pl_module: L.LightningModule, epoch: int) -> dict[str, float]:
        started = time.time()
        result = self.rollouts(pl_module, epoch)
        self._eval_seconds = time.time() - started
        normalized = procgen.normalize(self.game, result.returns, self.normalization)
        if result.one_trajectory and not self._warned_one_trajectory:
            self._warned_one_trajectory = True
            log.warning(
                "validation at epoch %d: its %d episodes were one trajectory, so the checkpoint is chosen on "
                "one episode's return (eval_action_selection=sample gives a distribution)",
                epoch,
                len(result),
            )
        metrics = {
            "val/return": float(np.mean(result.returns)),
            "val/normalized_return": float(np.mean(normalized)),
        }
        if result.distinct_trajectories is not None:
            metrics["val/distinct_trajectories"] = float(result.distinct_trajectories)
        if self.curve_path is not None:
            self._record(pl_module, epoch, result, metrics)
        return metrics

    def _record(self, pl_module: L.LightningModule, epoch: int, result: procgen.EvalResult, metrics) -> None:
        split = {"name": self.split.name, "start": self.split.start, "stop": self.split.stop}
        self.record_point(
            {"game": self.game, "split": split},
            {
                "epoch": epoch,
                # batches trained on when this evaluation ran (global_step would count each of IQL's 4
                # optimizers)
                "updates": batches_done(pl_module),
                "time": time.time(),
                "eval_seconds": self._eval_seconds,  # of the wall time since the last point: the rest trained
                "return": metrics["val/return"],
                "normalized_return": metrics["val/normalized_return"],
                "returns": [float(r) for r in result.returns],
                "distinct_trajectories": result.distinct_trajectories,
            },
        )
