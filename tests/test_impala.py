"""The IMPALA network computes the official gen_dgrl function; the block variant travels with checkpoints.

`official_impala.py` re-implements the official networks (with the in-place ReLU that makes the skip path
ReLU'd). With shared weights and the same 0..255 frames, every gendgrl IMPALA model must give the official
outputs; the textbook block (x + F(relu(x))) must not, or the comparison would prove nothing.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
import torch
from official_impala import (
    BCQResnetBaseEncoder,
    PPOResNetBaseEncoder,
    copy_official_bcq_weights,
    copy_official_weights,
)
from torch import nn

from gendgrl.algos.bc import BC
from gendgrl.algos.bcq import BCQNetwork
from gendgrl.algos.cql import CQL
from gendgrl.models.impala import (
    ImpalaEncoder,
    ResidualBlock,
    linear_head,
    residual_block_of,
    set_residual_block,
)
from gendgrl.online import ppo
from gendgrl.quickstart import shipped_checkpoint


def _official(cls, **kwargs):
    """The official network with the official init (xavier convs, orthogonal fc), seeded."""
    torch.manual_seed(0)
    net = cls(**kwargs)
    for m in net.modules():
        if isinstance(m, nn.Conv2d):
            nn.init.xavier_uniform_(m.weight)
            nn.init.zeros_(m.bias)
    return net.eval()


@pytest.fixture(scope="module")
def frames() -> torch.Tensor:
    """uint8 (B, 64, 64, 3), what the env gives: random pixels plus flat and striped images."""
    rng = np.random.default_rng(0)
    noise = rng.integers(0, 256, (6, 64, 64, 3))
    flat = np.full((1, 64, 64, 3), 200)
    stripes = np.tile((np.arange(64) % 8 * 32)[None, :, None, None], (1, 1, 64, 3)).transpose(0, 2, 1, 3)
    return torch.as_tensor(np.concatenate([noise, flat, stripes]), dtype=torch.uint8)


def _agree(ours: torch.Tensor, official: torch.Tensor) -> float:
    """Max difference relative to the outputs' scale (fp32 with possibly other conv kernels: ~1e-6)."""
    return float((ours - official).abs().max() / official.abs().max())


@torch.no_grad()
def _bc_vs_official(variant: str, frames: torch.Tensor) -> float:
    official = _official(PPOResNetBaseEncoder)
    bc = BC(residual_block=variant, scale_pixels=False, channels_last=False).eval()
    copy_official_weights(official, bc.encoder, bc.policy_head)
    return _agree(bc.action_scores(bc.preprocess(frames)), official(frames.permute(0, 3, 1, 2).float()))


def test_bc_network_computes_the_official_function_and_the_textbook_block_does_not(frames):
    assert _bc_vs_official("official", frames) < 1e-5
    assert _bc_vs_official("textbook", frames) > 0.05  # the difference the issue measured: ~0.5 of scale


@torch.no_grad()
def test_q_network_and_ppo_encoder_compute_the_official_function(frames):
    official = _official(PPOResNetBaseEncoder)
    cql = CQL(alpha=1.0, scale_pixels=False).eval()  # q = IMPALA trunk + linear head (official pporesnetbase)
    encoder, head = cql.q
    copy_official_weights(official, encoder, head)
    x = frames.permute(0, 3, 1, 2).float()
    assert _agree(cql.action_scores(cql.preprocess(frames)), official(x)) < 1e-5

    official_features = _official(PPOResNetBaseEncoder, use_actor_linear=False)  # fc is 2048 -> hidden
    model = ppo.ActorCritic().eval()
    copy_official_weights(official_features, model.encoder, None)
    x = model.encoder(frames.permute(0, 3, 1, 2).float() / 255)  # PPO sees frames / 255, as officially
    assert _agree(x, official_features(frames.permute(0, 3, 1, 2).float() / 255)) < 1e-5


@torch.no_grad()
def test_bcq_network_computes_the_official_bcqresnetbase(frames):
    official = _official(BCQResnetBaseEncoder)
    ours = BCQNetwork(num_actions=15, hidden=256).eval()
    copy_official_bcq_weights(official, ours)
    q, _, logits = official(frames.permute(0, 3, 1, 2).float())
    our_q, our_logits = ours(frames.permute(0, 3, 1, 2).float())
    assert _agree(our_q, q) < 1e-5 and _agree(our_logits, logits) < 1e-5


def test_the_textbook_block_is_the_identity_skip():
    torch.manual_seed(0)
    block = ResidualBlock(4, "textbook")
    x = torch.randn(2, 4, 8, 8)
    residual = block.conv1(torch.relu(block.conv0(torch.relu(x))))
    torch.testing.assert_close(block(x), x + residual, rtol=0, atol=0)  # the project's block before the fix
    set_residual_block(block, "official")
    torch.testing.assert_close(block(x), torch.relu(x) + residual, rtol=0, atol=0)


def test_parameter_counts_and_official_init():
    bc = BC()
    assert sum(p.numel() for p in bc.parameters()) == 625_999  # official pporesnetbase + a 15-way head
    w = bc.policy_head.weight.detach()  # orthogonal with gain 0.01: rows orthogonal, norm 0.01
    torch.testing.assert_close(w @ w.T, 1e-4 * torch.eye(15), rtol=0, atol=1e-7)
    q_head = linear_head(256, 15)
    torch.testing.assert_close(q_head.weight @ q_head.weight.T, torch.eye(15), rtol=0, atol=1e-5)
    assert bc.action_selection == "sample"
    with pytest.raises(ValueError, match="residual_block 'pre'.*official"):
        ImpalaEncoder(residual_block="pre")


def test_lightning_checkpoints_record_the_block_and_old_ones_load_as_textbook(caplog):
    bc = BC(residual_block="official")
    checkpoint: dict = {}
    bc.on_save_checkpoint(checkpoint)
    assert checkpoint["gendgrl_architecture"] == {"residual_block": "official"}

    textbook = BC(residual_block="textbook")
    with caplog.at_level(logging.INFO, logger="gendgrl.models.impala"):
        textbook.on_load_checkpoint(checkpoint)  # the checkpoint's variant wins, with a warning
    assert residual_block_of(textbook) == "official" and "switching the model" in caplog.text

    caplog.clear()
    with caplog.at_level(logging.INFO, logger="gendgrl.models.impala"):
        bc.on_load_checkpoint({})  # written before the record existed
    assert residual_block_of(bc) == "textbook" and "no residual-block record" in caplog.text


@torch.no_grad()
def test_shipped_ppo_checkpoint_keeps_its_textbook_function(frames, caplog):
    """The shipped policy was trained with the textbook block: it must load as such (the quickstart's PPO
    score stays what it was), with a log line; new checkpoints record their block."""
    path = shipped_checkpoint("starpilot")
    with caplog.at_level(logging.DEBUG, logger="gendgrl.online.ppo"):  # INFO the first time per path
        policy = ppo.load_policy(path, precision="fp32")
    assert policy.meta["arch"]["residual_block"] == "textbook" and "no residual-block record" in caplog.text
    assert residual_block_of(policy.model) == "textbook"
    logits, _ = policy.model(frames)
    arch = policy.meta["arch"]
    official = ppo.ActorCritic(arch["num_actions"], arch["channels"], arch["hidden"], "official").eval()
    official.load_state_dict(policy.model.state_dict())
    assert not torch.allclose(official(frames)[0], logits, atol=1e-3)  # so the fallback matters


def test_new_ppo_checkpoints_record_their_block(tmp_path, caplog):
    model = ppo.ActorCritic(channels=(4, 8, 8), hidden=16, residual_block="official")
    ppo.save_checkpoint(tmp_path / "m.pt", ppo.checkpoint_payload(model, "miner", "easy"))
    with caplog.at_level(logging.INFO, logger="gendgrl.online.ppo"):
        policy = ppo.load_policy(tmp_path / "m.pt")
    assert residual_block_of(policy.model) == "official" and "no residual-block record" not in caplog.text
    with pytest.raises(ppo.CheckpointError, match="residual_block='official', expected 'textbook'"):
        ppo.load_checkpoint(tmp_path / "m.pt", arch={"residual_block": "textbook"})
