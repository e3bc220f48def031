"""BC, BCQ and CQL for WebShop's choice task (gen_dgrl's train_choice_{il,bcq,cql}.py) as LightningModules.

A batch holds B (state, offered actions) transitions (gendgrl.data.webshop); the text scorer
(gendgrl.models.text) returns (B, max actions) scores, -inf where a state has fewer actions, so the losses are
the Procgen modules' own pieces over a padded action axis: `gather`, `td_target`, the target networks of
`QLearningAlgorithm`, BCQ's `restrict` and CQL's `conservative_penalty`.

    BC   loss = NLL of the demonstrated action under softmax over the state's actions; acts by sampling
         (the original test.py always sampled BC) or greedily
    BCQ  y = r + γ(1 − d)·Q'(s', argmax over {a: G(a|s')/max G > threshold} Q(s', a))
         loss = Huber(Q(s, a), y) + NLL(G, a) + 0.01·mean(G logits²); acts by the restricted argmax
    CQL  y = r + γ(1 − d)·max_a Q'(s', a); loss = Huber(Q(s, a), y) + α·E[logsumexp Q(s, ·) − Q(s, a)]

Target rule `webshop` (the original's): once `target_update_freq`, 2 x `target_update_freq`, ... optimizer
updates are done (its `completed_steps % target_update_freq == 0`; at 0 the targets are still the initial
copies) the encoder (BERT) is copied and the heads are Polyak-averaged with τ. The original checked the rule
on every micro-batch of a 32-step accumulation, so it fired 32 times in a row; here it fires once.
`hard` and `polyak` are the Procgen rules. The next state is scored against its own action list or, as in the
original, against the current state's (`next_action_set` of the DataModule).
Optimizer: AdamW (weight decay 0), learning rate decayed linearly to 0, no warmup (the original's).

Training procedure (the original scripts'): every training step runs the encoder and heads in train mode
(dropout as the encoder's config says: a pretrained encoder loads in eval mode, and the original calls
`model.train()` every epoch), target networks always in eval mode, rollouts (`choose`) in eval mode.
The modules step the optimizer themselves (manual optimization) over `accumulation` micro-batches, the
trainer's `accumulate_grad_batches` (32 on WebShop), with the loss divided by it, as both Lightning and the
original do. `step_schedule` says where:

    lightning  after every `accumulation` micro-batches and at the epoch's last one (protocol=default)
    original   at micro-batches 0, k, 2k, ... and at the epoch's last one, as train_choice_*.py's
               `step % k == 0 or step == len(train_dataloader) - 1` (37 micro-batches: 3 updates, not 2)

Either way the learning rate decays over epochs x ceil(batches / k) updates, the original's max_train_steps,
and no update is made once they are done (the original breaks its loop there; its learning rate is 0).
`rollout_action_tokens`: actions are cut to this many tokens when acting (128 as in training; the
original's test.py: 512, protocol=paper).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import torch
import torch.nn.functional as F

from gendgrl.algos.base import OfflineAlgorithm, select_actions
from gendgrl.algos.bcq import BCQ, check_threshold
from gendgrl.algos.cql import conservative_penalty
from gendgrl.algos.qlearning import QLearningAlgorithm, gather
from gendgrl.config_schema import (
    STEP_SCHEDULES,
    TEXT_ACTION_SELECTION,
    TEXT_TARGET_UPDATES,
)
from gendgrl.data.webshop_episodes import STEP_KINDS
from gendgrl.models.text import MAX_ACTION_TOKENS, TextChoiceScorer, choice_inputs, load_tokenizer


def steps_optimizer(batch_idx: int, num_batches: float, accumulation: int, schedule: str) -> bool:
    """Whether micro-batch `batch_idx` of an epoch of `num_batches` ends with an optimizer update."""
    last = batch_idx == num_batches - 1
    if schedule == "original":  # train_choice_*.py: `step % k == 0 or step == len(train_dataloader) - 1`
        return batch_idx % accumulation == 0 or last
    return (batch_idx + 1) % accumulation == 0 or last


class TextChoiceMixin:
    """What the three share: the scorer, the tokenizer, acting on text, the optimizer and its schedule."""

    supported_envs: ClassVar[tuple[str, ...]] = ("webshop",)
    batch_kind: ClassVar[str] = "webshop"
    log_batch_size: ClassVar[int | None] = 1  # Lightning cannot infer it from a dict of ragged token tensors

    def init_text(self, encoder: str, action_selection: str, lr_schedule: str, weight_decay: float,
                  step_schedule: str, rollout_action_tokens: int,
                  encoder_layers: int | None = None) -> None:  # fmt: skip
        if step_schedule not in STEP_SCHEDULES:
            raise ValueError(f"unknown step_schedule {step_schedule!r}; choose one of {STEP_SCHEDULES}")
        if not 1 <= int(rollout_action_tokens) <= 512:
            raise ValueError(f"rollout_action_tokens must be in [1, 512], got {rollout_action_tokens}")
        if action_selection not in TEXT_ACTION_SELECTION:
            raise ValueError(
                f"unknown action_selection {action_selection!r} for WebShop; "
                f"choose one of {TEXT_ACTION_SELECTION}"
            )
        if lr_schedule not in ("linear", "constant"):
            raise ValueError(f"unknown lr_schedule {lr_schedule!r}; choose 'linear' or 'constant'")
        self.encoder_name = encoder
        self.encoder_layers = encoder_layers
        self.lr_schedule = lr_schedule
        self.weight_decay = weight_decay
        self.step_schedule = step_schedule
        self.rollout_action_tokens = int(rollout_action_tokens)
        self.accumulation = 1  # the trainer's accumulate_grad_batches, taken over in configure_callbacks
        self.automatic_optimization = False  # training_step steps where step_schedule says
        self.tokenizer = load_tokenizer(encoder)

    def scorer(self, heads: tuple[str, ...]) -> TextChoiceScorer:
        return TextChoiceScorer(
            self.encoder_name, heads=heads, vocab_size=len(self.tokenizer), encoder_layers=self.encoder_layers
        )

    def acting_scores(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        raise NotImplementedError

    @torch.no_grad()
    def choose(self, state: str, actions: list[str]) -> int:
        """The ChoicePolicy seam (gendgrl.envs.webshop.rollout): the index of the action to take."""
        was_training = self.training
        self.eval()
        inputs = choice_inputs(self.tokenizer, [state], [actions], self.rollout_action_tokens)
        scores = self.acting_scores({k: v.to(self.device) for k, v in inputs.items()}).float()
        index = select_actions(scores, self.action_selection, 0.0, self._action_rng)
        self.train(was_training)
        return int(index[0])

    def train(self, mode: bool = True):
        """nn.Module.train, except that target networks stay in eval mode (the original's target model is
        put in eval mode once and never trained)."""
        super().train(mode)
        for target_name in getattr(self, "_target_of", {}).values():
            getattr(self, target_name).eval()
        return self

    # ----- the training procedure ----------------------------------------------------------------
    def configure_callbacks(self):
        # Lightning calls this first in fit(), before it checks the loop configuration (which refuses
        # accumulate_grad_batches with manual optimization): the accumulation becomes the module's own.
        trainer = self.trainer
        if getattr(trainer, "_text_accumulation", None) is None:
            trainer._text_accumulation = int(trainer.accumulate_grad_batches)
            trainer.accumulate_grad_batches = 1
        self.accumulation = trainer._text_accumulation
        return super().configure_callbacks()

    def scheduled_updates(self) -> float:
        """The updates the learning rate decays over: epochs x ceil(batches / accumulation) (the original's
        max_train_steps, and Lightning's estimated stepping batches), or trainer.max_steps."""
        trainer = self.trainer
        if trainer.max_steps is not None and trainer.max_steps > 0:
            return trainer.max_steps
        _ = trainer.estimated_stepping_batches  # makes Lightning load the train dataloader: its length
        return math.ceil(trainer.num_training_batches / self.accumulation) * max(trainer.max_epochs or 1, 1)

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int):
        self.train()  # every step, as the original's model.train() every epoch; rollouts switch to eval
        if self.trainer.global_step >= self.scheduled:
            return None  # the schedule is spent: the original breaks its loop, its learning rate is 0
        losses = self.compute_loss(batch)
        self.log_losses(losses)
        self.manual_backward(losses["loss"] / self.accumulation)
        if steps_optimizer(
            batch_idx, self.trainer.num_training_batches, self.accumulation, self.step_schedule
        ):
            optimizer = self.optimizers()
            optimizer.step()
            optimizer.zero_grad()
            scheduler = self.lr_schedulers()
            if scheduler is not None:
                scheduler.step()
        return losses["loss"].detach()

    def configure_optimizers(self):
        params = self.online_parameters() if hasattr(self, "online_parameters") else self.parameters()
        optimizer = torch.optim.AdamW(params, lr=self.lr, weight_decay=self.weight_decay)
        self.scheduled = self.scheduled_updates()
        if self.lr_schedule == "constant":
            return optimizer
        total = max(1, self.scheduled)
        schedule = torch.optim.lr_scheduler.LambdaLR(optimizer, lambda step: max(0.0, 1.0 - step / total))
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": schedule, "interval": "step"}}

    # ----- choice accuracy per kind of step (product, next, option, buy, ...) ---------------------------
    # The overall accuracy hides a policy that learns the buttons and never a product: the epoch's accuracy
    # on each kind of labelled step is logged as train/accuracy_<kind> (BC, with its count
    # train/steps_<kind>), and for every algorithm on the held-out demonstrations of validation goals as
    # val/accuracy_<kind>, with what the greedy choice was where it missed: `next >` on a results page
    # whose label is a product (val/chose_next_on_product), `buy now` on an item page whose label is an
    # option (val/chose_buy_on_option). Those are the two ways a page-only policy fails to shop.
    def count_kind_choices(self, kinds: torch.Tensor, correct: torch.Tensor) -> None:
        counts = getattr(self, "_kind_counts", None)
        if counts is None:
            counts = self._kind_counts = torch.zeros(2, len(STEP_KINDS), dtype=torch.long)
        kinds = kinds.detach().long().cpu()
        counts[0].index_add_(0, kinds, correct.detach().long().cpu())
        counts[1].index_add_(0, kinds, torch.ones_like(kinds))

    def kind_accuracies(self) -> dict[str, float]:
        """{'accuracy_<kind>': share of that kind's labels the policy ranks first, 'steps_<kind>': count}
        over the batches counted since the last call (kinds with no step are left out)."""
        counts = getattr(self, "_kind_counts", None)
        self._kind_counts = None
        if counts is None:
            return {}
        out = {}
        for i, kind in enumerate(STEP_KINDS):
            if counts[1, i] > 0:
                out[f"accuracy_{kind}"] = float(counts[0, i]) / float(counts[1, i])
                out[f"steps_{kind}"] = float(counts[1, i])
        return out

    def on_train_epoch_end(self) -> None:
        values = {f"train/{k}": v for k, v in self.kind_accuracies().items()}
        values.update({f"val/{k}": v for k, v in self.held_out_accuracies().items()})
        if values:
            self.log_dict(values, on_step=False, on_epoch=True, batch_size=1)

    @torch.no_grad()
    def held_out_accuracies(self) -> dict[str, float]:
        """The same accuracies on the data module's held-out demonstrations (episodes on validation goals,
        never trained on), in eval mode; {} when it has none. Computed once per epoch's weights: the WebShop
        evaluation's learning curve (callbacks/webshop_eval.py) and this module's log read the same values."""
        datamodule = getattr(self.trainer, "datamodule", None)
        if not getattr(datamodule, "validation_transitions", None):
            return {}
        now = (self.trainer.current_epoch, self.trainer.global_step)
        cached = getattr(self, "_held_out", None)
        if cached is not None and cached[0] == now:
            return dict(cached[1])
        training_counts, self._kind_counts = getattr(self, "_kind_counts", None), None  # the epoch's own
        was_training = self.training
        self.eval()
        misses = {pair: [0, 0] for pair in MISSES}  # (label kind, chosen kind) -> [chosen, steps]
        for batch in datamodule.validation_batches():
            batch = {k: v.to(self.device) for k, v in batch.items()}
            chosen = self.acting_scores(batch).float().argmax(1)
            self.count_kind_choices(batch["kinds"], chosen == _labels(batch))
            if batch.get("action_kinds") is not None and len(batch["action_kinds"]):
                offsets = torch.cumsum(batch["sizes"], 0) - batch["sizes"]
                chosen_kinds = batch["action_kinds"][offsets + chosen].cpu()
                for label, chose in MISSES:
                    on = batch["kinds"].cpu() == STEP_KINDS.index(label)
                    misses[(label, chose)][0] += int((chosen_kinds[on] == STEP_KINDS.index(chose)).sum())
                    misses[(label, chose)][1] += int(on.sum())
        self.train(was_training)
        values = self.kind_accuracies()
        self._kind_counts = training_counts
        steps = {k[len("steps_") :]: v for k, v in values.items() if k.startswith("steps_")}
        right = sum(values[f"accuracy_{kind}"] * n for kind, n in steps.items())
        values = {**values, "accuracy": right / sum(steps.values())} if steps else values
        for (label, chose), (n, total) in misses.items():
            if total:
                values[f"chose_{chose}_on_{label}"] = n / total
        self._held_out = (now, values)
        return dict(values)


# the misses held_out_accuracies counts: (the label's kind, the kind of the greedy choice)
MISSES = (("product", "next"), ("option", "buy"))


def _labels(batch: dict[str, torch.Tensor]) -> torch.Tensor:
    return batch["labels"].long()


class WebShopBC(TextChoiceMixin, OfflineAlgorithm):
    def __init__(
        self,
        encoder: str = "minilm",
        lr: float = 5e-5,
        action_selection: str = "sample",
        lr_schedule: str = "linear",
        weight_decay: float = 0.0,
        step_schedule: str = "lightning",
        rollout_action_tokens: int = MAX_ACTION_TOKENS,
        encoder_layers: int | None = None,
    ):
        # num_actions=1: the base keeps every 1-output Linear (the score heads) in fp32 under autocast
        super().__init__(num_actions=1, lr=lr, action_selection="greedy")
        self.save_hyperparameters()
        self.init_text(
            encoder,
            action_selection,
            lr_schedule,
            weight_decay,
            step_schedule,
            rollout_action_tokens,
            encoder_layers,
        )
        self.action_selection = action_selection
        self.network = self.scorer(("policy",))

    def acting_scores(self, batch):
        return self.network(batch)["policy"]

    def compute_loss(self, batch):
        log_probs = F.log_softmax(self.acting_scores(batch).float(), dim=1)
        loss = F.nll_loss(log_probs, _labels(batch))
        correct = log_probs.argmax(1) == _labels(batch)
        if "kinds" in batch:
            self.count_kind_choices(batch["kinds"], correct)
        return {"loss": loss, "accuracy": correct.float().mean()}


class TextQLearning(TextChoiceMixin, QLearningAlgorithm):
    """QLearningAlgorithm's targets and TD target over text batches, plus the original's target rule."""

    def __init__(
        self,
        encoder: str = "minilm",
        lr: float = 5e-5,
        gamma: float = 0.99,
        target_update: str = "webshop",
        target_update_freq: int = 100,
        tau: float = 0.005,
        lr_schedule: str = "linear",
        weight_decay: float = 0.0,
        step_schedule: str = "lightning",
        rollout_action_tokens: int = MAX_ACTION_TOKENS,
        encoder_layers: int | None = None,
    ):
        if target_update not in TEXT_TARGET_UPDATES:
            raise ValueError(f"unknown target_update {target_update!r}; choose one of {TEXT_TARGET_UPDATES}")
        if target_update == "webshop" and not 0.0 < tau <= 1.0:
            raise ValueError(f"tau must be in (0, 1] (got {tau})")
        super().__init__(
            gamma=gamma,
            target_update="hard" if target_update == "webshop" else target_update,
            target_update_freq=target_update_freq,
            tau=tau,
            encoder=None,
            num_actions=1,
            lr=lr,
            action_selection="greedy",
        )
        self.target_rule = target_update
        self.init_text(
            encoder, "greedy", lr_schedule, weight_decay, step_schedule, rollout_action_tokens, encoder_layers
        )

    @torch.no_grad()
    def update_targets(self) -> None:
        if self.target_rule != "webshop":
            return super().update_targets()
        self.num_updates += 1  # this update is done: the original's rule reads the updates done
        if int(self.num_updates) % self.target_update_freq == 0:
            for name, target_name in self._target_of.items():
                online, target = getattr(self, name), getattr(self, target_name)
                targets = dict(target.named_parameters())
                for pname, p in online.named_parameters():
                    if pname.startswith("bert."):
                        targets[pname].copy_(p)
                    else:
                        targets[pname].lerp_(p, self.tau)

    def on_train_batch_end(self, outputs: Any, batch: Any, batch_idx: int) -> None:
        # With gradient accumulation only some batches end with an optimizer update: count those (both
        # counters are in the checkpoint, so a resumed run counts on where it stopped).
        if int(self.num_updates) < self.trainer.global_step:
            self.update_targets()


class WebShopBCQ(TextQLearning):
    restrict = BCQ.restrict  # the Procgen rule, unchanged: padded actions have G = 0 and are never allowed

    def __init__(self, threshold: float = 0.5, **kwargs: Any):
        super().__init__(**kwargs)
        self.save_hyperparameters()
        self.threshold = check_threshold(threshold)
        self.network = self.scorer(("q", "imitation"))
        self.add_target("network")

    def acting_scores(self, batch):
        out = self.network(batch)
        return self.restrict(out["q"], out["imitation"])

    def compute_loss(self, batch):
        with torch.no_grad():
            next_online = self.network(batch, prefix="next_")
            next_actions = self.restrict(next_online["q"], next_online["imitation"]).argmax(dim=1)
            next_q = gather(self.target_network(batch, prefix="next_")["q"], next_actions)
            y = self.td_target(batch["rewards"], batch["dones"], next_q)
        out = self.network(batch)
        labels = _labels(batch)
        td_loss = F.smooth_l1_loss(gather(out["q"], labels), y)
        logits = out["imitation"].float()
        imitation_loss = F.nll_loss(F.log_softmax(logits, dim=1), labels)
        logit_penalty = logits[torch.isfinite(logits)].pow(2).mean()
        loss = td_loss + imitation_loss + 0.01 * logit_penalty
        return {
            "loss": loss,
            "td_loss": td_loss,
            "imitation_loss": imitation_loss,
            "logit_penalty": logit_penalty,
        }


class WebShopCQL(TextQLearning):
    def __init__(self, alpha: float = 7.0, **kwargs: Any):
        super().__init__(**kwargs)
        self.save_hyperparameters()
        self.alpha = alpha
        self.network = self.scorer(("q",))
        self.add_target("network")

    def acting_scores(self, batch):
        return self.network(batch)["q"]

    def compute_loss(self, batch):
        with torch.no_grad():
            next_q = self.target_network(batch, prefix="next_")["q"].max(dim=1).values
            y = self.td_target(batch["rewards"], batch["dones"], next_q)
        q = self.acting_scores(batch)
        q_data = gather(q, _labels(batch))
        td_loss = F.smooth_l1_loss(q_data, y)
        conservative_loss = conservative_penalty(q, q_data)
        loss = td_loss + self.alpha * conservative_loss
        return {"loss": loss, "td_loss": td_loss, "conservative_loss": conservative_loss}
