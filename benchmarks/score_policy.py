"""Score a PPO behaviour policy against a random policy on the same seeded levels (assets/README.md).

    python -m benchmarks.score_policy src/gendgrl/assets/ppo_coinrun.pt
    python -m benchmarks.score_policy outputs/ppo/miner/levels0-200/seed0/final.pt --episodes 200
    python -m benchmarks.score_policy src/gendgrl/assets/ppo_coinrun.pt --levels 1 2   # level 1 only

Sampled actions (the policy's own behaviour, what collection records), fp32, 100 episodes per split by
default: the checkpoint's training levels (`train_levels`; [0, 200) if it records none), or `--levels START
STOP`, with seed 0, and test levels [250, 2^31) with seed 1. Prints JSON.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from gendgrl.envs import procgen
from gendgrl.online.ppo import CheckpointError, load_checkpoint, load_policy
from gendgrl.utils import recorded_path

TEST_LEVELS = procgen.LevelSplit("test", 250, None)


def score(path: str, episodes: int = 100, levels: tuple[int, int] | None = None) -> dict:
    if episodes < 1:
        raise SystemExit(f"--episodes {episodes}: must be >= 1")
    if levels is not None and not 0 <= levels[0] < levels[1] <= procgen.MAX_LEVEL:
        raise SystemExit(f"--levels {levels[0]} {levels[1]}: give 0 <= START < STOP <= 2^31 - 1")
    try:
        meta = load_checkpoint(path)
    except CheckpointError as exc:
        raise SystemExit(str(exc)) from None
    game = meta["game"]
    train = meta.get("train_levels") or {"name": "train", "start": 0, "stop": 200}
    if levels is not None:
        train = {"name": "train", "start": levels[0], "stop": levels[1]}
    splits = ((procgen.LevelSplit.from_config(dict(train)), 0), (TEST_LEVELS, 1))
    out = {"checkpoint": recorded_path(path), "game": game, "env_steps": meta.get("env_steps"),
           "update": meta.get("update"), "episodes": episodes}  # fmt: skip
    for split, seed in splits:
        policy = load_policy(path, game, precision="fp32", seed=seed)
        result = procgen.evaluate(policy, game, split, episodes, num_envs=32, seed=seed)
        random = procgen.evaluate(procgen.RandomPolicy(seed), game, split, episodes, num_envs=32, seed=seed)
        out[split.name] = {
            "levels": [split.start, split.stop],
            "policy_mean": result.mean,
            "policy_std": float(np.std(result.returns)),
            "random_mean": random.mean,
        }
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="python -m benchmarks.score_policy", description=__doc__)
    parser.add_argument("checkpoint")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--levels", type=int, nargs=2, metavar=("START", "STOP"), default=None)
    args = parser.parse_args()
    print(json.dumps(score(args.checkpoint, args.episodes, args.levels), indent=2))
