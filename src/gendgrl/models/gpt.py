"""The GPT behind BCT and DT (minGPT / Decision-Transformer-Atari sizes, as in the official gen_dgrl code).

A window of L <= context_len steps becomes tokens, interleaved per step:
  DT  (return_conditioned=True):  [R_1, s_1, a_1, R_2, s_2, a_2, ...]   3 tokens per step
  BCT (return_conditioned=False): [s_1, a_1, s_2, a_2, ...]             2 tokens per step
Each state token predicts its own action (logits read at the state positions).

Embeddings (all 128-d): state = Nature CNN -> Linear(1024, 128) -> tanh; return-to-go = Linear(1, 128) ->
tanh; action = Embedding(num_actions + 1, 128) -> tanh, the extra row being the padding token. To every token
we add a learned per-token position (its slot in the window) and a learned episode-timestep embedding (the
timestep of that token's own step, clamped to `max_timestep`).

Padding: `mask` (B, L) marks real steps. It is expanded per token *interleaved* (each step's mask repeated for
its 2 or 3 tokens; the official code tiled it, zeroing the wrong tokens), padded tokens get a zero input,
their keys are hidden from every query, and token positions count real tokens only. So a window padded at
either end gives its real tokens exactly the outputs of the same short window unpadded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn


@dataclass(frozen=True)
class GPTConfig:
    num_actions: int = 15
    context_len: int = 10
    return_conditioned: bool = True  # DT (R, s, a) tokens; False = BCT (s, a)
    n_layer: int = 6
    n_head: int = 8
    n_embd: int = 128
    dropout: float = 0.1
    max_timestep: int = 1000  # episode timesteps beyond this share the last embedding row
    predict_return: bool = False  # an extra head reading the next return-to-go off each action token
    cnn_channels: tuple[int, int, int] = (32, 64, 64)  # the Nature CNN's; smaller = a cheap model for tests

    @property
    def tokens_per_step(self) -> int:
        return 3 if self.return_conditioned else 2

    @property
    def block_size(self) -> int:
        return self.tokens_per_step * self.context_len


class NatureEncoder(nn.Module):
    """Float frames (N, 3, 64, 64) -> (N, n_embd) in [-1, 1]: the DQN Nature CNN, then Linear and tanh."""

    def __init__(
        self,
        n_embd: int = 128,
        channels: tuple[int, int, int] = (32, 64, 64),
        in_channels: int = 3,
        image_size: int = 64,
    ):
        super().__init__()
        c1, c2, c3 = channels
        self.conv = nn.Sequential(
            nn.Conv2d(in_channels, c1, 8, stride=4),
            nn.ReLU(),
            nn.Conv2d(c1, c2, 4, stride=2),
            nn.ReLU(),
            nn.Conv2d(c2, c3, 3, stride=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        side = ((image_size - 8) // 4 + 1 - 4) // 2 + 1 - 2  # 64 -> 15 -> 6 -> 4
        self.fc = nn.Linear(c3 * side * side, n_embd)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.fc(self.conv(x)))


class CausalSelfAttention(nn.Module):
    def __init__(self, cfg: GPTConfig):
        super().__init__()
        self.n_head = cfg.n_head
        self.qkv = nn.Linear(cfg.n_embd, 3 * cfg.n_embd)
        self.proj = nn.Linear(cfg.n_embd, cfg.n_embd)
        self.attn_dropout = cfg.dropout
        self.resid_dropout = nn.Dropout(cfg.dropout)

    def forward(self, x: torch.Tensor, attn_mask: torch.Tensor) -> torch.Tensor:
        b, t, c = x.shape
        q, k, v = self.qkv(x).view(b, t, 3, self.n_head, c // self.n_head).permute(2, 0, 3, 1, 4)
        dropout = self.attn_dropout if self.training else 0.0
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=attn_mask, dropout_p=dropout)
        return self.resid_dropout(self.proj(y.transpose(1, 2).reshape(b, t, c)))


class Block(nn.Module):
    """Pre-LayerNorm transformer block: x + attn(ln(x)), then x + mlp(ln(x)) with a 4x GELU MLP."""

    def __init__(self, cfg: GPTConfig):
        super().__init__()
        self.ln1 = nn.LayerNorm(cfg.n_embd)
        self.attn = CausalSelfAttention(cfg)
        self.ln2 = nn.LayerNorm(cfg.n_embd)
        self.mlp = nn.Sequential(
            nn.Linear(cfg.n_embd, 4 * cfg.n_embd),
            nn.GELU(),
            nn.Linear(4 * cfg.n_embd, cfg.n_embd),
            nn.Dropout(cfg.dropout),
        )

    def forward(self, x: torch.Tensor, attn_mask: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(self.ln1(x), attn_mask)
        return x + self.mlp(self.ln2(x))


class GPT(nn.Module):
    def __init__(self, cfg: GPTConfig):
        super().__init__()
        self.cfg = cfg
        self.pad_action = cfg.num_actions  # the extra embedding row; never an output class
        self.action_emb = nn.Embedding(cfg.num_actions + 1, cfg.n_embd)
        self.pos_emb = nn.Parameter(torch.zeros(1, cfg.block_size, cfg.n_embd))
        self.timestep_emb = nn.Embedding(cfg.max_timestep + 1, cfg.n_embd)
        self.drop = nn.Dropout(cfg.dropout)
        self.blocks = nn.ModuleList(Block(cfg) for _ in range(cfg.n_layer))
        self.ln_f = nn.LayerNorm(cfg.n_embd)
        # only the real actions: the padding token cannot be predicted, so it can never be emitted
        self.action_head = nn.Linear(cfg.n_embd, cfg.num_actions, bias=False)
        self.return_head = nn.Linear(cfg.n_embd, 1) if cfg.predict_return else None
        self.apply(_init_weights)
        nn.init.zeros_(self.timestep_emb.weight)  # like the official global_pos_emb, starts at zero
        # Created after the 0.02 init, as in the official code: they keep PyTorch's default init.
        self.state_encoder = NatureEncoder(cfg.n_embd, tuple(cfg.cnn_channels))
        self.return_emb = nn.Linear(1, cfg.n_embd) if cfg.return_conditioned else None

    def encode_states(self, frames: torch.Tensor) -> torch.Tensor:
        """Float frames (..., 3, 64, 64) -> state embeddings (..., n_embd). Separate so that evaluation can
        encode each frame once and keep its embedding in the history."""
        lead = frames.shape[:-3]
        return self.state_encoder(frames.reshape(-1, *frames.shape[-3:])).view(*lead, self.cfg.n_embd)

    def forward(
        self,
        state_emb: torch.Tensor,
        actions: torch.Tensor,
        timesteps: torch.Tensor,
        mask: torch.Tensor,
        returns_to_go: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """state_emb (B, L, E), actions int (B, L) (any value where padded), timesteps int (B, L),
        mask bool (B, L), returns_to_go float (B, L) for DT. Returns action logits (B, L, num_actions), read
        at each state token, and (if predict_return) next-return predictions (B, L) read at each action token.
        """
        cfg = self.cfg
        b, steps = mask.shape
        if steps > cfg.context_len:
            raise ValueError(f"window of {steps} steps is longer than context_len={cfg.context_len}")
        if cfg.return_conditioned and returns_to_go is None:
            raise ValueError("a return-conditioned GPT (DT) needs returns_to_go")
        m = mask.unsqueeze(-1).to(state_emb.dtype)
        actions = torch.where(mask, actions, torch.full_like(actions, self.pad_action))
        tokens = [state_emb * m, torch.tanh(self.action_emb(actions)) * m]
        if cfg.return_conditioned:
            rtg = torch.tanh(self.return_emb(returns_to_go.unsqueeze(-1).to(state_emb.dtype)))
            tokens.insert(0, rtg * m)
        k = cfg.tokens_per_step
        x = torch.stack(tokens, dim=2).reshape(b, steps * k, cfg.n_embd)  # interleaved per step
        token_mask = mask.repeat_interleave(k, dim=1)  # (B, L*k): [m1, m1, m1, m2, m2, m2, ...]

        # positions count real tokens, so padding in front does not shift the real tokens' positions
        positions = (token_mask.long().cumsum(1) - 1).clamp(min=0)
        step_time = timesteps.clamp(0, cfg.max_timestep).repeat_interleave(k, dim=1)
        x = x + self.pos_emb[0, positions] + self.timestep_emb(step_time)
        x = self.drop(x * token_mask.unsqueeze(-1).to(x.dtype))

        n = steps * k
        causal = torch.ones(n, n, dtype=torch.bool, device=x.device).tril()
        # a query sees earlier real tokens, and itself (so a padded query's row is never empty)
        attn_mask = (causal & token_mask[:, None, :]) | torch.eye(n, dtype=torch.bool, device=x.device)
        attn_mask = attn_mask.unsqueeze(1)  # (B, 1, n, n), broadcast over heads
        for block in self.blocks:
            x = block(x, attn_mask)
        x = self.ln_f(x).view(b, steps, k, cfg.n_embd)
        state_pos = 1 if cfg.return_conditioned else 0
        logits = self.action_head(x[:, :, state_pos])
        returns = self.return_head(x[:, :, -1]).squeeze(-1) if self.return_head is not None else None
        return logits, returns


def _init_weights(module: nn.Module) -> None:
    if isinstance(module, nn.Linear | nn.Embedding):
        nn.init.normal_(module.weight, mean=0.0, std=0.02)
        if isinstance(module, nn.Linear) and module.bias is not None:
            nn.init.zeros_(module.bias)
    elif isinstance(module, nn.LayerNorm):
        nn.init.ones_(module.weight)
        nn.init.zeros_(module.bias)


def decay_groups(model: nn.Module, weight_decay: float) -> list[dict]:
    """AdamW parameter groups: weight decay on Linear and Conv weights only (not on biases, LayerNorm,
    embeddings or the position table), as in minGPT and the official code."""
    decay, no_decay = [], []
    for module in model.modules():
        for name, param in module.named_parameters(recurse=False):
            if name == "weight" and isinstance(module, nn.Linear | nn.Conv2d):
                decay.append(param)
            else:
                no_decay.append(param)
    return [
        {"params": decay, "weight_decay": weight_decay},
        {"params": no_decay, "weight_decay": 0.0},
    ]


def warmup_cosine(step: int, warmup_steps: float, decay_steps: float, floor: float = 0.1) -> float:
    """LR multiplier: linear warmup to 1, cosine decay to `floor` at `decay_steps`, then `floor` for good
    (the official schedule did not clamp its progress, so its LR rose again every ~12 epochs)."""
    if step < warmup_steps:
        return (step + 1) / max(warmup_steps, 1.0)
    progress = min(1.0, (step - warmup_steps) / max(decay_steps - warmup_steps, 1.0))
    return max(floor, 0.5 * (1.0 + math.cos(math.pi * progress)))
