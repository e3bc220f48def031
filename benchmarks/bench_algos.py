"""Training throughput of BC, BCQ, CQL and IQL relative to BC, on the same batches.

Every algorithm uses its default (the paper's) networks and trains through Lightning on the same synthetic
uint8 batches (64x64x3 frames, 15 actions). Rounds interleave the algorithms (order rotated each round);
each round's time per update is divided by BC's in the same round, so machine load cancels in the ratio,
and the table shows the median over rounds.

Expected from the network passes per update, counting a backward as two forwards (BC: forward + backward of
one IMPALA net = 3): CQL 5/3 ~ 1.7x (plus online and target forwards on s'), BCQ a little more (its two
2048->256 heads), IQL 15/3 = 5x (V, Q1, Q2 and the actor each forward + backward, two target-Q forwards and
V(s')).

    python -m benchmarks.bench_algos
    python -c "from benchmarks.bench_algos import main; main(quick=True)"
"""

from __future__ import annotations

import statistics
import time

import lightning as L
import torch

from gendgrl.algos.bc import BC
from gendgrl.algos.bcq import BCQ
from gendgrl.algos.cql import CQL
from gendgrl.algos.iql import IQL

ALGOS = {"bc": BC, "bcq": BCQ, "cql": CQL, "iql": IQL}


def synthetic_batches(n: int, batch_size: int, seed: int = 0) -> list[dict[str, torch.Tensor]]:
    g = torch.Generator().manual_seed(seed)
    batches = []
    for _ in range(n):
        dones = (torch.rand(batch_size, generator=g) < 0.05).float()
        obs, next_obs = torch.randint(0, 256, (2, batch_size, 64, 64, 3), dtype=torch.uint8, generator=g)
        batches.append(
            {
                "observations": obs,
                "next_observations": next_obs * (1 - dones.to(torch.uint8))[:, None, None, None],
                "actions": torch.randint(0, 15, (batch_size,), generator=g),
                "rewards": torch.randn(batch_size, generator=g),
                "dones": dones,
            }
        )
    return batches


class _Iterable:
    def __init__(self, items):
        self.items = items

    def __iter__(self):
        return iter(self.items)

    def __len__(self):
        return len(self.items)


class _StepTimer(L.Callback):
    """Wall time between consecutive batch starts: one whole update, target-network rule included."""

    def __init__(self):
        self.starts: list[float] = []

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx):
        self.starts.append(time.perf_counter())

    def on_train_epoch_end(self, trainer, pl_module):
        self.starts.append(time.perf_counter())


def seconds_per_update(module: L.LightningModule, batches: list, warmup: int) -> float:
    timer = _StepTimer()
    trainer = L.Trainer(
        accelerator="cpu",
        max_epochs=1,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        callbacks=[timer],
    )
    trainer.fit(module, train_dataloaders=_Iterable(batches))
    steps = [b - a for a, b in zip(timer.starts, timer.starts[1:])][warmup:]
    return statistics.median(steps)


def main(quick: bool = False, threads: int | None = 1) -> dict:
    """`threads`: torch CPU threads (None = leave as is). One by default: on a shared 2-core machine a second
    thread mostly adds contention, and what this reports is the ratio to BC."""
    previous = torch.get_num_threads()
    if threads:
        torch.set_num_threads(threads)
    try:
        return _run(quick)
    finally:
        torch.set_num_threads(previous)


def _run(quick: bool) -> dict:
    batch_size, rounds, steps, warmup = (64, 2, 3, 1) if quick else (256, 3, 3, 1)
    batches = synthetic_batches(steps, batch_size)
    modules = {}
    for name, cls in ALGOS.items():
        torch.manual_seed(0)
        modules[name] = cls()
    times: dict[str, list[float]] = {name: [] for name in ALGOS}
    names = list(ALGOS)
    for r in range(rounds):
        for name in names[r % len(names) :] + names[: r % len(names)]:
            times[name].append(seconds_per_update(modules[name], batches, warmup))
    ratios = {name: statistics.median(t / b for t, b in zip(times[name], times["bc"])) for name in ALGOS}

    print(f"training throughput, batch {batch_size}, {torch.get_num_threads()} threads, {rounds} rounds")
    print(f"{'algo':6} {'s/update':>9} {'samples/s':>10} {'time vs BC':>11} {'throughput vs BC':>17}")
    results = {"batch_size": batch_size, "rounds": rounds, "threads": torch.get_num_threads(), "algos": {}}
    for name in ALGOS:
        sec = statistics.median(times[name])
        results["algos"][name] = {
            "seconds_per_update": sec,
            "samples_per_second": batch_size / sec,
            "time_ratio_vs_bc": ratios[name],
            "throughput_vs_bc": 1.0 / ratios[name],
        }
        print(f"{name:6} {sec:9.3f} {batch_size / sec:10.1f} {ratios[name]:10.2f}x {1 / ratios[name]:16.2f}x")
    return results


if __name__ == "__main__":
    main()
