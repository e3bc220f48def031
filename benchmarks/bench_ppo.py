"""PPO training and data collection throughput on CPU (the paper's IMPALA actor-critic, random weights).

Rows:
  ppo bf16 / ppo fp32   env steps per second of the whole PPO loop (rollout + 3-epoch update), and its parts
  collect uint8 HWC     transitions per second written as episode files (gendgrl default: uint8, compressed)
  collect float32 CHW   the official collector's files (float32 CHW, compressed)
Both pairs run side by side in one process, so their ratio is meaningful on a busy machine; absolute numbers
are not (other processes share the cores).

    python -m benchmarks.bench_ppo          # 32 envs x 128 steps, 2 updates; 20k collected transitions
    python -c "from benchmarks.bench_ppo import main; main(quick=True)"
"""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from gendgrl.envs import procgen
from gendgrl.online import ppo
from gendgrl.online.collect import collect_episodes

GAME = "starpilot"


def bench_ppo_loop(
    precision: str, num_envs: int, num_steps: int, updates: int, seed: int = 0
) -> dict[str, float]:
    torch.manual_seed(seed)
    hp = ppo.PPOHyperparameters(num_envs=num_envs, num_steps=num_steps, num_minibatches=4)
    model = ppo.ActorCritic()
    optimizer = torch.optim.Adam(model.parameters(), lr=hp.lr, eps=hp.adam_eps)
    env = procgen.ProcgenVecEnv(GAME, num_envs, 0, 200, rand_seed=seed)
    rollout = ppo.Rollout(env, hp, precision)
    rng = np.random.default_rng(seed)
    rollout_s = update_s = 0.0
    for i in range(updates + 1):  # the first update warms up oneDNN kernels and is not timed
        t0 = time.perf_counter()
        batch = rollout.collect(model)
        t1 = time.perf_counter()
        ppo.ppo_update(model, optimizer, batch, hp, precision, rng)
        t2 = time.perf_counter()
        if i:
            rollout_s += t1 - t0
            update_s += t2 - t1
    env.close()
    steps = updates * hp.batch_size
    return {
        "env_steps_per_s": steps / (rollout_s + update_s),
        "rollout_steps_per_s": steps / rollout_s,
        "update_samples_per_s": steps * hp.update_epochs / update_s,
        "minutes_per_1M_steps": (rollout_s + update_s) / steps * 1e6 / 60,
    }


def bench_collect(
    num_transitions: int, obs_layout: str, obs_dtype: str, precision: str = "bf16"
) -> dict[str, float]:
    torch.manual_seed(0)
    policy = ppo.PPOPolicy(ppo.ActorCritic(), "sample", precision, seed=0)
    out = Path(tempfile.mkdtemp(prefix="bench_collect_"))
    try:
        policy.act(np.zeros((32, 64, 64, 3), np.uint8))  # warm-up
        stats = collect_episodes(
            policy,
            GAME,
            procgen.LevelSplit("train", 0, 200),
            out,
            num_transitions=num_transitions,
            num_envs=32,
            obs_layout=obs_layout,
            obs_dtype=obs_dtype,
        )
        size = sum(p.stat().st_size for p in out.iterdir())
    finally:
        shutil.rmtree(out, ignore_errors=True)
    return {
        "transitions_per_s": stats.transitions / stats.seconds,
        "minutes_per_1M": stats.seconds / stats.transitions * 1e6 / 60,
        "bytes_per_transition": size / stats.transitions,
    }


def main(quick: bool = False) -> dict[str, dict[str, float]]:
    num_envs, num_steps, updates = (8, 64, 1) if quick else (32, 128, 2)
    transitions = 2_000 if quick else 20_000
    results = {
        "ppo bf16": bench_ppo_loop("bf16", num_envs, num_steps, updates),
        "ppo fp32": bench_ppo_loop("fp32", num_envs, num_steps, updates),
        "collect uint8 HWC": bench_collect(transitions, "hwc", "uint8"),
        "collect float32 CHW": bench_collect(transitions, "chw", "float32"),
    }
    print(
        f"\nPPO on {GAME}: {num_envs} envs x {num_steps} steps, {updates} timed update(s), "
        f"{torch.get_num_threads()} torch threads"
    )
    print(f"{'setting':<22}{'env steps/s':>12}{'rollout/s':>11}{'update samples/s':>18}{'min per 1M':>12}")
    for name in ("ppo bf16", "ppo fp32"):
        r = results[name]
        print(
            f"{name:<22}{r['env_steps_per_s']:>12.0f}{r['rollout_steps_per_s']:>11.0f}"
            f"{r['update_samples_per_s']:>18.0f}{r['minutes_per_1M_steps']:>12.0f}"
        )
    print(f"\ncollection: {transitions} transitions, 32 envs, bf16 policy, sampled actions")
    print(f"{'format':<22}{'transitions/s':>14}{'min per 1M':>12}{'bytes/transition':>18}")
    for name in ("collect uint8 HWC", "collect float32 CHW"):
        r = results[name]
        print(
            f"{name:<22}{r['transitions_per_s']:>14.0f}{r['minutes_per_1M']:>12.1f}{r['bytes_per_transition']:>18.0f}"
        )
    ratio = results["ppo bf16"]["env_steps_per_s"] / results["ppo fp32"]["env_steps_per_s"]
    ratio_c = (
        results["collect uint8 HWC"]["transitions_per_s"]
        / results["collect float32 CHW"]["transitions_per_s"]
    )
    print(f"\nbf16 / fp32 PPO speed: {ratio:.2f}x; uint8 HWC / float32 CHW collection speed: {ratio_c:.2f}x")
    results["ratios"] = {"ppo_bf16_over_fp32": ratio, "collect_uint8_over_float32": ratio_c}
    return results


if __name__ == "__main__":
    main()
