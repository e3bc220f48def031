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
    module.update_targets()  # update 0: the rule fires
    online, target = module.network.state_dict(), module.target_network.state_dict()
    bert = "bert.embeddings.word_embeddings.weight"
    head = "heads.q.linear_2.weight"
    torch.testing.assert_close(target[bert], online[bert])
    torch.testing.assert_close(target[head], (before[head] + online[head]) / 2)
    snapshot = {k: v.clone() for k, v in target.items()}
    module.update_targets()  # update 1: not a multiple of 2, nothing changes
    assert all(torch.equal(snapshot[k], v) for k, v in module.target_network.state_dict().items())
    with pytest.raises(ValueError, match="unknown target_update 'soft'"):
        WebShopCQL(encoder="tiny", target_update="soft")
