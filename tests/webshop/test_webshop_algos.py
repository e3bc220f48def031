"""The WebShop text scorer and the BC/BCQ/CQL losses over padded action sets."""

import pytest
import torch

from gendgrl.algos.webshop import WebShopBC, WebShopBCQ, WebShopCQL
from gendgrl.models.text import TextChoiceScorer, choice_inputs, load_encoder, load_tokenizer, pad_scores

STATES = [
    "Instruction:\ni need a red lipstick\n[button] Back to Search [button_]",
    "Instruction:\nblue chair",
]
ACTIONS = [["click[buy now]", "click[red]", "click[< prev]"], ["click[item - blue chair]", "click[next >]"]]


def batch(tokenizer, next_done=(0.0, 1.0)):
    b = choice_inputs(tokenizer, STATES, ACTIONS)
    b.update({"next_state_ids": b["state_ids"].flip(0), "next_state_mask": b["state_mask"].flip(0),
              "labels": torch.tensor([1, 0]), "rewards": torch.tensor([0.0, 10.0]),
              "dones": torch.tensor(next_done)})  # fmt: skip
    return b


def test_minilm_loads_offline_with_webshop_tokens(monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    tokenizer = load_tokenizer("minilm")
    assert len(tokenizer) == 30526  # the paper's vocabulary: uncased BERT + 4 WebShop tokens
    assert tokenizer.tokenize("[clicked button] red [clicked button_]") == ["[clicked button]", "red",
                                                                             "[clicked button_]"]  # fmt: skip
    encoder = load_encoder("minilm", len(tokenizer))
    assert encoder.config.hidden_size == 384 and encoder.config.num_hidden_layers == 6
    with pytest.raises(FileNotFoundError, match="neither a preset .* nothing is downloaded"):
        load_encoder("bert-base-uncased", 30526)


def test_encoder_layers_keeps_the_first_pretrained_layers():
    """webshop_mini's encoder: MiniLM cut to its first 2 layers computes what those layers of the whole
    model compute, and a module built with it (as a checkpoint rebuilds it) has 2 layers."""
    tokenizer = load_tokenizer("minilm")
    full = load_encoder("minilm", len(tokenizer)).eval()
    cut = load_encoder("minilm", len(tokenizer), layers=2).eval()
    assert len(cut.encoder.layer) == 2 and cut.config.num_hidden_layers == 2
    inputs = tokenizer(["i need a red lipstick"], return_tensors="pt")
    with torch.no_grad():
        second = full(**inputs, output_hidden_states=True).hidden_states[2]
        torch.testing.assert_close(cut(**inputs).last_hidden_state, second)
    module = WebShopCQL(encoder="minilm", encoder_layers=2)
    assert len(module.network.bert.encoder.layer) == 2 == len(module.target_network.bert.encoder.layer)
    assert module.hparams.encoder_layers == 2
    with pytest.raises(ValueError, match="encoder_layers=7, but encoder .minilm. has 6 layers"):
        load_encoder("minilm", len(tokenizer), layers=7)


def test_scores_are_padded_per_state_and_independent_of_batching():
    torch.manual_seed(0)
    tokenizer = load_tokenizer("tiny")
    scorer = TextChoiceScorer("tiny", heads=("score",), vocab_size=len(tokenizer)).eval()
    both = scorer(choice_inputs(tokenizer, STATES, ACTIONS))["score"]
    assert both.shape == (2, 3) and torch.isinf(both[1, 2]) and torch.isfinite(both[0]).all()
    alone = scorer(choice_inputs(tokenizer, STATES[1:], ACTIONS[1:]))["score"]
    torch.testing.assert_close(alone[0], both[1, :2], atol=1e-5, rtol=1e-4)
    padded = pad_scores(torch.arange(5.0), torch.tensor([2, 3]))
    assert padded.tolist() == [[0.0, 1.0, float("-inf")], [2.0, 3.0, 4.0]]


def test_losses_ignore_padding_and_learn():
    torch.manual_seed(0)
    for cls, kwargs in ((WebShopBC, {}), (WebShopBCQ, {"threshold": 0.3}), (WebShopCQL, {"alpha": 4.0})):
        module = cls(encoder="tiny", lr=3e-3, **kwargs)
        b = batch(module.tokenizer)
        optimizer = torch.optim.AdamW(module.parameters(), lr=3e-3)
        first = None
        for _ in range(15):
            losses = module.compute_loss(b)
            assert all(torch.isfinite(v) for v in losses.values()), (cls.__name__, losses)
            optimizer.zero_grad()
            losses["loss"].backward()
            optimizer.step()
            first = first if first is not None else float(losses["loss"])
        assert float(losses["loss"]) < first, cls.__name__
        assert [module.choose(s, a) for s, a in zip(STATES, ACTIONS)] == [1, 0], cls.__name__  # the labels


def test_bcq_never_allows_padding():
    module = WebShopBCQ(encoder="tiny", threshold=0.5)
    q = torch.tensor([[1.0, 5.0, float("-inf")]])
    logits = torch.tensor([[2.0, -3.0, float("-inf")]])
    restricted = module.restrict(q, logits)
    assert restricted.argmax(1).tolist() == [0]  # action 1 has the best Q but G(1)/max G < 0.5
    assert restricted[0, 2] == -1e8


def test_webshop_target_rule_copies_bert_and_averages_heads():
    module = WebShopCQL(encoder="tiny", target_update="webshop", target_update_freq=2, tau=0.5)
    with torch.no_grad():
        for p in module.network.parameters():
            p.add_(1.0)
    before = {k: v.clone() for k, v in module.target_network.state_dict().items()}
    module.update_targets()  # 1 update done: not a multiple of 2, nothing changes
    assert all(torch.equal(before[k], v) for k, v in module.target_network.state_dict().items())
    module.update_targets()  # 2 updates done: the rule fires (the original's completed_steps % 2 == 0)
    online, target = module.network.state_dict(), module.target_network.state_dict()
    bert = "bert.embeddings.word_embeddings.weight"
    head = "heads.q.linear_2.weight"
    torch.testing.assert_close(target[bert], online[bert])
    torch.testing.assert_close(target[head], (before[head] + online[head]) / 2)
    snapshot = {k: v.clone() for k, v in target.items()}
    module.update_targets()  # 3 updates done: nothing changes
    assert all(torch.equal(snapshot[k], v) for k, v in module.target_network.state_dict().items())
    with pytest.raises(ValueError, match="unknown target_update 'soft'"):
        WebShopCQL(encoder="tiny", target_update="soft")


# ------------------------------------------------------------------ the original scripts' training procedure
def local_bert(folder, dropout=0.1):
    """A tiny BERT saved as a local model folder (what encoder=<path> loads, as bert-base-uncased would
    be): from_pretrained returns it in eval mode, as it does the pretrained encoders."""
    import shutil

    from transformers import BertConfig, BertModel

    from gendgrl.models.text import minilm_path

    config = BertConfig(vocab_size=30522, hidden_size=32, num_hidden_layers=1, num_attention_heads=2,
                        intermediate_size=64, hidden_dropout_prob=dropout,
                        attention_probs_dropout_prob=dropout)  # fmt: skip
    BertModel(config).save_pretrained(folder)
    for name in ("vocab.txt", "tokenizer.json", "tokenizer_config.json", "special_tokens_map.json"):
        if (minilm_path() / name).is_file():
            shutil.copy(minilm_path() / name, folder / name)
    return str(folder)


class Batches:
    """Ready-made batches as a train dataloader (a plain list would be read as a list of dataloaders)."""

    def __init__(self, batches):
        self.batches = batches

    def __len__(self):
        return len(self.batches)

    def __iter__(self):
        return iter(self.batches)


def fit(module, batches, epochs=1, accumulate=1, callbacks=()):
    import lightning as L

    trainer = L.Trainer(max_epochs=epochs, accelerator="cpu", logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, enable_model_summary=False,
                        accumulate_grad_batches=accumulate, callbacks=list(callbacks))  # fmt: skip
    trainer.fit(module, train_dataloaders=Batches(batches))
    return trainer


def test_training_steps_run_in_train_mode_and_rollouts_in_eval_mode(tmp_path, monkeypatch):
    import lightning as L

    encoder = local_bert(tmp_path / "bert")
    for cls in (WebShopBC, WebShopBCQ):
        module = cls(encoder=encoder, lr=1e-3)
        assert not module.network.bert.training  # loaded as pretrained weights are: in eval mode
        seen = {"train": [], "rollout": [], "target": []}
        compute_loss, acting_scores = module.compute_loss, module.acting_scores

        def spy_loss(b, module=module, compute_loss=compute_loss, seen=seen):
            seen["train"].append(all(m.training for m in module.network.modules()))
            if hasattr(module, "target_network"):  # the original's target model stays in eval mode
                seen["target"].append(any(m.training for m in module.target_network.modules()))
            return compute_loss(b)

        def spy_scores(b, module=module, acting_scores=acting_scores, seen=seen):
            if not torch.is_grad_enabled():  # choose(): a rollout step
                seen["rollout"].append(any(m.training for m in module.modules()))
            return acting_scores(b)

        monkeypatch.setattr(module, "compute_loss", spy_loss)
        monkeypatch.setattr(module, "acting_scores", spy_scores)

        class Rollout(L.Callback):  # what the validation rollouts do between epochs
            def on_train_epoch_end(self, trainer, pl_module):
                pl_module.choose(STATES[0], ACTIONS[0])

        b = batch(module.tokenizer)
        fit(module, [b, b, b], epochs=2, callbacks=[Rollout()])
        assert seen["train"] == [True] * 6, cls.__name__  # dropout on in every step, epoch 0 included
        assert seen["rollout"] == [False, False], cls.__name__
        assert not any(seen["target"]), cls.__name__


def test_optimizer_step_positions():
    from gendgrl.algos.webshop import steps_optimizer

    def steps(n, k, schedule):
        return [i for i in range(n) if steps_optimizer(i, n, k, schedule)]

    # gen_dgrl's train_choice_*.py: `step % 32 == 0 or step == len(train_dataloader) - 1`
    assert steps(37, 32, "original") == [0, 32, 36]
    assert steps(37, 32, "lightning") == [31, 36]  # after each 32 micro-batches and at the epoch's end
    assert steps(64, 32, "original") == [0, 32, 63] and steps(64, 32, "lightning") == [31, 63]
    assert steps(5, 1, "original") == steps(5, 1, "lightning") == [0, 1, 2, 3, 4]


@pytest.mark.parametrize(
    ("schedule", "expected"),
    [
        # 2 epochs x ceil(7 / 4) = 4 scheduled updates, as the original computes max_train_steps: it steps
        # at 0, 4, 6 in epoch 0, once more at the start of epoch 1, then its learning rate is 0 (it stops)
        ("original", [(0, 0, 1.0), (0, 4, 0.75), (0, 6, 0.5), (1, 0, 0.25)]),
        ("lightning", [(0, 3, 1.0), (0, 6, 0.75), (1, 3, 0.5), (1, 6, 0.25)]),
    ],
)
def test_trainer_steps_the_optimizer_where_the_schedule_says(schedule, expected):
    import lightning as L

    torch.manual_seed(0)
    module = WebShopCQL(encoder="tiny", lr=1e-3, step_schedule=schedule)
    updates = []

    class Record(L.Callback):
        def on_before_optimizer_step(self, trainer, pl_module, optimizer):
            lr = optimizer.param_groups[0]["lr"] / 1e-3
            updates.append((trainer.current_epoch, trainer.fit_loop.epoch_loop.batch_idx, round(lr, 6)))

    b = batch(module.tokenizer)
    trainer = fit(module, [b] * 7, epochs=2, accumulate=4, callbacks=[Record()])
    assert updates == expected
    assert trainer.global_step == 4 and module.num_updates == 4  # the target rule counts updates too


def test_rollouts_tokenize_actions_to_the_test_scripts_length():
    module = WebShopBC(encoder="tiny", rollout_action_tokens=512)
    long_action = "click[item - " + " ".join(["cotton"] * 300) + "]"
    seen = []
    acting_scores = module.acting_scores

    def spy(b):
        seen.append(int(b["action_mask"].sum(1).max()))
        return acting_scores(b)

    module.acting_scores = spy
    module.choose(STATES[0], [long_action, "click[buy now]"])
    whole = len(module.tokenizer(long_action.lower())["input_ids"])
    assert whole > 300 and seen == [whole]  # not cut at 128
    assert WebShopBC(encoder="tiny").rollout_action_tokens == 128  # training's length by default


def test_bc_logs_its_choice_accuracy_per_kind_of_step_each_epoch():
    import lightning as L

    from gendgrl.data.webshop_episodes import STEP_KINDS, WebShopEpisode, step_kind
    from gendgrl.data.webshop_module import build_transitions

    kinds = [step_kind(a) for a in ("click[item - blue chair]", "click[next >]", "click[< prev]",
                                     "click[back to search]", "click[red]", "click[features]",
                                     "click[buy now]", "click[b0a0sc73vh]", "finish")]  # fmt: skip
    assert kinds == ["product", "next", "prev", "back", "option", "sub_page", "buy", "product", "other"]
    episode = WebShopEpisode(["s0", STATES[1], STATES[0]], [[], ACTIONS[1], ACTIONS[0]], [-1, 0, 1],
                             ["search[x]", ACTIONS[1][0], ACTIONS[0][1]], [0.0, 0.0, 10.0])  # fmt: skip
    assert [STEP_KINDS[t["kind"]] for t in build_transitions([episode])] == ["product", "option"]

    torch.manual_seed(0)
    module = WebShopBC(encoder="tiny", lr=3e-3, lr_schedule="constant")
    b = batch(module.tokenizer)
    b["kinds"] = torch.tensor([STEP_KINDS.index("option"), STEP_KINDS.index("product")])
    trainer = L.Trainer(max_epochs=12, logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        enable_model_summary=False, accelerator="cpu")  # fmt: skip

    class OneBatch:  # a dataloader of this one batch
        def __iter__(self):
            yield b

        def __len__(self):
            return 1

    trainer.fit(module, train_dataloaders=OneBatch())
    logged = {k: float(v) for k, v in trainer.callback_metrics.items() if "_" in k.split("/")[-1]}
    assert logged["train/steps_option"] == 1.0 and logged["train/steps_product"] == 1.0
    assert logged["train/accuracy_option"] == 1.0 and logged["train/accuracy_product"] == 1.0  # learned
    assert not any("next" in k for k in logged)  # a kind with no labelled step is not logged

    module.count_kind_choices(b["kinds"], torch.tensor([True, False]))
    assert module.kind_accuracies() == {"accuracy_option": 1.0, "steps_option": 1.0, "accuracy_product": 0.0,
                                        "steps_product": 1.0}  # fmt: skip
    assert module.kind_accuracies() == {}  # counted afresh each epoch
