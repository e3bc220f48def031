"""BCT/DT data and evaluation costs: context-window sampling and the per-step cost of acting.

1. Window index at 1M transitions (10k episodes, context 10): the official `OfflineDTDataset.__getitem__`
   finds each draw's episode end with a Python scan over all episode ends; `WindowIndex.bounds` does two array
   lookups per draw, vectorized over a batch. Both are checked to give the same windows. Index arrays only.
2. Full window assembly (frames included) on a smaller synthetic store: the official per-sample path (scan,
   slice, float32 /255 tensor, pad, stack) vs `WindowSampler` (one gather per batch, uint8). The official path
   does the float conversion on the CPU; ours leaves it to the model's device, shown separately.
3. Evaluation cost per environment step, full-size DT (6 layers, 8 heads, 128-d), 16 env slots, steady state
   (full history): `SequenceModel.act` (each frame encoded once, its embedding kept) vs re-encoding every
   frame of the window at every step (what the official evaluation does).

    python -m benchmarks.bench_windows           # full
    python -c "from benchmarks.bench_windows import main; main(quick=True)"
"""

from __future__ import annotations

import tempfile
import time

import numpy as np
import torch

from gendgrl.algos.sequence import DT
from gendgrl.data.synthetic import make_synthetic_store
from gendgrl.data.windows import WindowIndex, WindowSampler


def _episode_lengths(total: int, episodes: int, rng: np.random.Generator) -> np.ndarray:
    lengths = rng.integers(20, 2 * total // episodes - 20, size=episodes)
    lengths[-1] += total - lengths.sum()  # exact total
    return lengths


def official_bounds(idx: int, done_idxs: np.ndarray, ctx: int) -> tuple[int, int]:
    """The official rule, as written there: scan the episode ends (a numpy array) for the first one > idx."""
    done_idx = idx + ctx
    i = 0
    for i, j in enumerate(done_idxs):  # noqa: B007 (i is read after the loop)
        if j > idx:
            done_idx = min(int(j), done_idx)
            break
    episode_len = done_idxs[i] - done_idxs[i - 1] if i > 0 else done_idxs[0]
    if episode_len < ctx:
        start = int(done_idxs[i - 1]) if i > 0 else 0
    else:
        start = done_idx - ctx
    return start, done_idx - start


def bench_index(transitions: int, episodes: int, ctx: int, batch: int, official_samples: int) -> dict:
    rng = np.random.default_rng(0)
    lengths = _episode_lengths(transitions, episodes, rng)
    done_idxs = np.cumsum(lengths)
    index = WindowIndex(lengths, ctx)
    draws = rng.integers(0, transitions, size=official_samples)

    t = time.perf_counter()
    official = [official_bounds(int(i), done_idxs, ctx) for i in draws]
    official_s = (time.perf_counter() - t) / official_samples

    begin, length = index.bounds(draws)
    assert [(int(b), int(n)) for b, n in zip(begin, length)] == official, "the two rules disagree"
    batches = [rng.integers(0, transitions, size=batch) for _ in range(200)]
    t = time.perf_counter()
    for positions in batches:
        index.bounds(positions)
    ours_s = (time.perf_counter() - t) / (200 * batch)
    return {
        "transitions": transitions,
        "episodes": episodes,
        "official_us_per_window": official_s * 1e6,
        "ours_us_per_window": ours_s * 1e6,
        "speedup": official_s / ours_s,
    }


def _official_window(obs_chw, actions, rtgs, timesteps, done_idxs, idx, ctx, pad_action):
    start, n = official_bounds(idx, done_idxs, ctx)
    states = torch.tensor(np.array(obs_chw[start : start + n]), dtype=torch.float32)
    states = torch.cat([states, torch.zeros(ctx - n, *states.shape[1:])]).reshape(ctx, -1) / 255.0
    acts = torch.tensor(actions[start : start + n], dtype=torch.long).unsqueeze(1)
    acts = torch.cat([acts, torch.zeros(ctx - n, 1, dtype=torch.long) + pad_action])
    r = torch.tensor(np.pad(rtgs[start : start + n], (0, ctx - n)), dtype=torch.float32).unsqueeze(1)
    ts = torch.tensor(timesteps[start : start + 1], dtype=torch.int64).unsqueeze(1)
    mask = torch.cat([torch.ones(n), torch.zeros(ctx - n)])
    return states, acts, r, ts, mask


def bench_assembly(transitions: int, ctx: int, batch: int, batches: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        store = make_synthetic_store(tmp, num_episodes=transitions // 100, levels=10, min_len=50, max_len=150)
        sampler = WindowSampler(store, None, batch_size=batch, context_len=ctx)
        n = store.num_transitions
        # the official loader's in-RAM arrays (CHW frames, per-transition returns-to-go)
        obs_chw = np.ascontiguousarray(np.asarray(store.frames).transpose(0, 3, 1, 2))
        done_idxs = (store.episodes.start + store.episodes.length).astype(np.int64)
        rtgs = sampler.returns_to_go.astype(np.float32)  # the same values, positions == rows here
        rng = np.random.default_rng(0)
        draws = [rng.integers(0, n, size=batch) for _ in range(batches)]

        t = time.perf_counter()
        for positions in draws:
            items = [
                _official_window(obs_chw, store.actions, rtgs, store.timesteps, done_idxs, int(i), ctx, 15)
                for i in positions
            ]
            [torch.stack(column) for column in zip(*items)]  # default_collate
        official_s = (time.perf_counter() - t) / (batches * batch)

        sampler.gather_positions(draws[0])  # warm the page cache equally
        t = time.perf_counter()
        for positions in draws:
            sampler.gather_positions(positions)
        ours_s = (time.perf_counter() - t) / (batches * batch)
        t = time.perf_counter()
        for positions in draws:
            sampler.gather_positions(positions)["observations"].float().div_(255)
        ours_float_s = (time.perf_counter() - t) / (batches * batch)
    return {
        "transitions": n,
        "batch": batch,
        "official_windows_per_s": 1 / official_s,
        "ours_windows_per_s": 1 / ours_s,
        "ours_plus_cpu_float_windows_per_s": 1 / ours_float_s,
        "speedup": official_s / ours_s,
        "speedup_with_cpu_float": official_s / ours_float_s,
    }


def bench_eval_step(ctx: int, num_envs: int, steps: int) -> dict:
    torch.manual_seed(0)
    module = DT(context_len=ctx, target_return=10.0).eval()
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (num_envs, 64, 64, 3), dtype=np.uint8) for _ in range(ctx + steps)]
    slots, reward = np.arange(num_envs), np.zeros(num_envs, np.float32)
    state = module.initial_state(num_envs)
    for t in range(ctx):  # fill the history
        _, state = module.act(frames[t], state, np.full(num_envs, t == 0), reward, slots=slots)
    t0 = time.perf_counter()
    for t in range(ctx, ctx + steps):
        _, state = module.act(frames[t], state, np.zeros(num_envs, bool), reward, slots=slots)
    ours_s = (time.perf_counter() - t0) / (steps * num_envs)

    # re-encode the whole window every step (official evaluation; its list rebuilding not counted)
    window = torch.as_tensor(np.stack(frames[:ctx], axis=1))  # (B, ctx, 64, 64, 3)
    mask = torch.ones(num_envs, ctx, dtype=torch.bool)
    acts = torch.zeros(num_envs, ctx, dtype=torch.long)
    ts = torch.arange(ctx).expand(num_envs, ctx)
    rtg = torch.full((num_envs, ctx), 10.0)
    t0 = time.perf_counter()
    with torch.no_grad():
        for _ in range(steps):
            emb = module.model.encode_states(module.preprocess(window.reshape(-1, 64, 64, 3)))
            logits, _ = module.model(emb.view(num_envs, ctx, -1), acts, ts, mask, rtg)
            torch.multinomial(torch.softmax(logits[:, -1], -1), 1)
    reencode_s = (time.perf_counter() - t0) / (steps * num_envs)
    return {
        "context": ctx,
        "num_envs": num_envs,
        "ours_ms_per_env_step": ours_s * 1e3,
        "reencode_ms_per_env_step": reencode_s * 1e3,
        "speedup": reencode_s / ours_s,
    }


def main(quick: bool = False, threads: int = 1) -> dict:
    """`threads`: torch intra-op threads while measuring (1: per-core numbers, steadier on a busy box)."""
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        results = _run(quick)
    finally:
        torch.set_num_threads(previous)
    results["torch_threads"] = threads
    _print(results)
    return results


def _run(quick: bool) -> dict:
    return {
        "index": bench_index(1_000_000, 10_000, ctx=10, batch=512, official_samples=300 if quick else 3000),
        "assembly": bench_assembly(
            3_000 if quick else 20_000, ctx=10, batch=128 if quick else 512, batches=2 if quick else 5
        ),
        "eval": [bench_eval_step(ctx, num_envs=16, steps=5 if quick else 30) for ctx in (10, 30)],
    }


def _print(results: dict) -> None:
    i, a = results["index"], results["assembly"]
    print(f"torch threads: {results['torch_threads']}")
    print(f"\nwindow index, {i['transitions']:,} transitions / {i['episodes']:,} episodes, context 10")
    print(f"  {'':22}{'us/window':>12}")
    print(f"  {'official linear scan':22}{i['official_us_per_window']:>12.2f}")
    print(f"  {'WindowIndex.bounds':22}{i['ours_us_per_window']:>12.4f}")
    print(f"  speedup {i['speedup']:,.0f}x")
    print(f"\nwindow assembly with frames, {a['transitions']:,} transitions, batch {a['batch']}, context 10")
    print(f"  {'':30}{'windows/s':>12}")
    print(f"  {'official per-sample':30}{a['official_windows_per_s']:>12,.0f}")
    print(f"  {'WindowSampler (uint8)':30}{a['ours_windows_per_s']:>12,.0f}")
    print(f"  {'WindowSampler + CPU float /255':30}{a['ours_plus_cpu_float_windows_per_s']:>12,.0f}")
    print(f"  speedup {a['speedup']:.1f}x ({a['speedup_with_cpu_float']:.1f}x with the float conversion)")
    print("\nevaluation, full-size DT, 16 env slots, ms per environment step")
    print(f"  {'context':>8}{'act (cached emb)':>18}{'re-encode window':>18}{'speedup':>9}")
    for e in results["eval"]:
        print(
            f"  {e['context']:>8}{e['ours_ms_per_env_step']:>18.2f}{e['reencode_ms_per_env_step']:>18.2f}"
            f"{e['speedup']:>8.1f}x"
        )


if __name__ == "__main__":
    main()
