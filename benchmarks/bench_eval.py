"""Evaluation throughput: 100 episodes one env at a time (the official protocol) vs vectorized slots.

Policy: an IMPALA-sized CNN (channels 16-32-32, hidden 256, 15 logits; ~626k parameters) with random weights
and argmax actions, so it is deterministic and per-level returns can be compared across settings. Every
setting plays the same level list (`gendgrl.envs.procgen.evaluate`, same seed), capped at `max_steps`.

Rows: N=1 fp32 (official-like: batch 1), N=16/N=32 fp32 (same numerics, so returns should match N=1),
N=32 bf16 autocast (faster on CPUs with AMX; different numerics, so returns may differ).

    python -m benchmarks.bench_eval          # full: bigfish + fruitbot, 100 episodes each, 200-step cap
    python -c "from benchmarks.bench_eval import main; main(quick=True)"
"""

from __future__ import annotations

import contextlib
import time

import numpy as np
import torch
from torch import nn

from gendgrl.envs.procgen import NUM_ACTIONS, evaluate, paper_splits


class _ResidualBlock(nn.Module):
    def __init__(self, channels: int):
        super().__init__()
        self.conv0 = nn.Conv2d(channels, channels, 3, padding=1)
        self.conv1 = nn.Conv2d(channels, channels, 3, padding=1)

    def forward(self, x):
        return x + self.conv1(torch.relu(self.conv0(torch.relu(x))))


class LocalImpalaEncoder(nn.Module):
    """Stand-in for gendgrl.models.impala.ImpalaEncoder: 3 stages (conv, max-pool /2, 2 residual blocks)."""

    def __init__(self, in_channels: int = 3, hidden: int = 256, channels=(16, 32, 32)):
        super().__init__()
        layers = []
        for out in channels:
            layers += [
                nn.Conv2d(in_channels, out, 3, padding=1),
                nn.MaxPool2d(3, stride=2, padding=1),
                _ResidualBlock(out),
                _ResidualBlock(out),
            ]
            in_channels = out
        self.stages = nn.Sequential(*layers)
        self.fc = nn.Linear(channels[-1] * 8 * 8, hidden)

    def forward(self, x):
        return torch.relu(self.fc(torch.relu(self.stages(x)).flatten(1)))


def make_encoder() -> tuple[nn.Module, str]:
    """The project's encoder when it exists and takes NCHW floats, else the local equivalent."""
    try:
        from gendgrl.models.impala import ImpalaEncoder

        encoder = ImpalaEncoder(in_channels=3, hidden=256)
        with torch.inference_mode():
            out = encoder(torch.zeros(2, 3, 64, 64))
        if tuple(out.shape) == (2, 256):
            return encoder, "gendgrl.models.impala.ImpalaEncoder"
    except Exception:  # not written yet, or another signature: the benchmark still runs
        pass
    return LocalImpalaEncoder(3, 256), "local IMPALA CNN"


class ArgmaxCNNPolicy:
    """Deterministic policy: argmax of CNN logits; counts time spent in inference."""

    def __init__(self, net: nn.Module, bf16: bool = False):
        self.net, self.bf16, self.seconds = net.eval(), bf16, 0.0

    def initial_state(self, num_envs):
        return None

    def act(self, observations, state, episode_start, last_reward, *, slots):
        t0 = time.perf_counter()
        # HWC uint8 -> NCHW view with channels_last strides, the fast layout for oneDNN
        x = torch.from_numpy(observations).permute(0, 3, 1, 2).float().div_(255.0)
        autocast = torch.autocast("cpu", dtype=torch.bfloat16) if self.bf16 else contextlib.nullcontext()
        with torch.inference_mode(), autocast:
            actions = self.net(x).argmax(dim=1).numpy()
        self.seconds += time.perf_counter() - t0
        return actions, state


def _run(net, game, episodes, num_envs, bf16, max_steps):
    policy = ArgmaxCNNPolicy(net, bf16=bf16)
    split = paper_splits()["test"]
    t0 = time.perf_counter()
    result = evaluate(
        policy, game, split, episodes=episodes, num_envs=num_envs, seed=0, max_episode_steps=max_steps
    )
    return result, time.perf_counter() - t0, policy.seconds


def main(quick: bool = False) -> dict:
    # bigfish and fruitbot give this untrained policy varied returns (coinrun: 0 on every level, always
    # capped), so "same" compares something
    games = ("bigfish",) if quick else ("bigfish", "fruitbot")
    episodes, max_steps = (20, 30) if quick else (100, 200)
    torch.manual_seed(0)
    encoder, encoder_name = make_encoder()
    net = nn.Sequential(encoder, nn.Linear(256, NUM_ACTIONS))
    settings = [
        ("N=1 fp32", 1, False),
        ("N=16 fp32", 16, False),
        ("N=32 fp32", 32, False),
        ("N=32 bf16", 32, True),
    ]
    with torch.inference_mode():  # warm up oneDNN primitives for the main batch sizes
        for b in (1, 16, 32):
            net(torch.zeros(b, 3, 64, 64))
    # procgen's first env pays ~2 s of library and asset loading: keep it out of the timing
    for game in games:
        evaluate(ArgmaxCNNPolicy(net), game, paper_splits()["test"], episodes=1, max_episode_steps=1)
    print(
        f"bench_eval: {episodes} episodes on test-split levels (seed 0), cap {max_steps} steps, "
        f"{encoder_name}, torch threads {torch.get_num_threads()}"
    )
    header = ("game", "setting", "wall s", "policy s", "steps", "steps/s", "speedup", "return")
    print("{:<8} {:<10} {:>7} {:>8} {:>6} {:>8} {:>7} {:>6}  same".format(*header))
    results: dict = {"episodes": episodes, "max_episode_steps": max_steps, "encoder": encoder_name}
    for game in games:
        base = None
        for name, num_envs, bf16 in settings:
            result, wall, policy_s = _run(net, game, episodes, num_envs, bf16, max_steps)
            if base is None:
                base = (result, wall)
            steps = int(result.lengths.sum())
            same = float(np.mean(result.returns == base[0].returns))  # fraction of levels with equal return
            row = {
                "wall_s": wall,
                "policy_s": policy_s,
                "env_steps": steps,
                "steps_per_s": steps / wall,
                "speedup": base[1] / wall,
                "identical_returns": bool(same == 1.0),
                "fraction_levels_equal": same,
                "return_mean": result.mean,
            }
            results.setdefault(game, {})[name] = row
            print(
                f"{game:<8} {name:<10} {wall:7.1f} {policy_s:8.1f} {steps:6d} {steps / wall:8.0f} "
                f"{row['speedup']:6.1f}x {result.mean:6.2f}  {'yes' if same == 1.0 else f'{same:.0%}'}"
            )
    return results


if __name__ == "__main__":
    main()
