"""The GPU path, measured: train samples/s per algorithm, the data path's share of a step, evaluation
episodes/s. A user with a GPU runs it in under 5 minutes:

    python -m benchmarks.bench_gpu                  # cuda when torch sees one, else cpu (with a note)
    python -m benchmarks.bench_gpu --device cpu     # the same measurements on the CPU (a degraded mode)
    python -m benchmarks.bench_gpu --quick          # a smoke run

Training runs through Lightning and the project's DataModule, as `train.py` does: uint8 batches from the
store's vectorized sampler, moved through pinned memory with non-blocking copies (gendgrl.data.transfer)
and converted to float on the device, in the precision `auto` resolves to for each algorithm on this device.
The data path's share = (sampler gather + host-to-device copy of a batch) / (one training step), both
measured on this device. Evaluation rolls the trained policy out on that device too (the environments step on
the CPU), as train.py's validation and final evaluation do. Results go to benchmarks/results/gpu.json (or
gpu_cpu.json in cpu mode, whose figures are CPU figures, not GPU ones).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import lightning as L
import numpy as np
import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from benchmarks.timing_trainer import timing_trainer
from gendgrl import hardware
from gendgrl.data.modules import OfflineDataModule
from gendgrl.data.synthetic import make_synthetic_store
from gendgrl.data.transfer import move_batch
from gendgrl.envs import procgen

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"
RESULTS = Path(__file__).parent / "results"
ALGOS = ("bc", "bcq", "cql", "iql", "bct", "dt")


class _StepTimer(L.Callback):
    """Wall time of the batches after `warmup`, synchronized with the device at both ends; stops training
    after `batches` (counted in batches, not optimizer steps: IQL steps 4 optimizers per batch)."""

    def __init__(self, warmup: int, batches: int):
        self.warmup, self.batches, self.start, self.end, self.seen, self.timed = (
            warmup,
            batches,
            None,
            None,
            0,
            0,
        )

    def _sync(self, module) -> None:
        if module.device.type == "cuda":
            torch.cuda.synchronize(module.device)

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx):
        if batch_idx == self.warmup:
            self._sync(pl_module)
            self.start, self.seen = time.perf_counter(), 0

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        if self.start is not None:
            self._sync(pl_module)
            self.seen += len(batch["actions"])
            self.timed += 1
            self.end = time.perf_counter()
        if batch_idx + 1 >= self.batches:
            trainer.should_stop = True


def _algo_config(algo: str, batch_size: int):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(
            config_name="train",
            overrides=[f"algo={algo}", "dataset=synthetic", f"algo.batch_size={batch_size}"],
        ).algo


def _data_path_seconds(datamodule: OfflineDataModule, device: torch.device, batches: int) -> float:
    """Seconds per batch of the sampler's gather plus the copy to `device` (synchronized)."""
    it = iter(datamodule.make_sampler())
    move_batch(next(it), device)  # warm-up: the pinned-memory allocator, the first gather
    start = time.perf_counter()
    for _ in range(batches):
        move_batch(next(it), device)
    if device.type == "cuda":
        torch.cuda.synchronize(device)
    return (time.perf_counter() - start) / batches


def bench_algo(
    algo: str, store_dir: Path, device: torch.device, steps: int, warmup: int, batch_size: int
) -> tuple[L.LightningModule, dict]:
    cfg = _algo_config(algo, batch_size)
    accelerator = "gpu" if device.type == "cuda" else "cpu"
    precision = hardware.resolve_precision(
        str(cfg.precision), accelerator, bool(cfg.bf16_validated)
    )  # what train.py's `precision: auto` gives this algorithm on this device
    module = instantiate(cfg.module, _convert_="all")
    datamodule = OfflineDataModule(
        name="synthetic",
        store_dir=str(store_dir),
        batch_size=batch_size,
        batch_kind=type(module).batch_kind,
        context_len=cfg.module.get("context_len"),
        seed=0,
    )
    datamodule.setup()
    if hasattr(module, "configure_from_data"):
        module.configure_from_data(datamodule)
    timer = _StepTimer(warmup, steps)
    trainer = timing_trainer(timer, precision.resolved, accelerator)
    trainer.fit(module, datamodule=datamodule)
    module.to(device)  # Lightning's teardown moved it to the CPU; evaluation runs on the device
    step_seconds = (timer.end - timer.start) / timer.timed
    data_seconds = _data_path_seconds(datamodule, device, batches=max(3, steps - warmup))
    result = {
        "precision": precision.to_dict(),
        "batch_size": batch_size,
        "samples_per_s": timer.seen / (timer.end - timer.start),
        "step_ms": 1000 * step_seconds,
        "data_path_ms": 1000 * data_seconds,
        "data_path_share_of_step": data_seconds / step_seconds,
    }
    print(
        f"  {algo}: {result['samples_per_s']:8.1f} samples/s ({precision.resolved}), step "
        f"{result['step_ms']:.1f} ms, data path {result['data_path_ms']:.1f} ms "
        f"({100 * result['data_path_share_of_step']:.0f}% of a step)",
        flush=True,
    )
    return module, result


def bench_eval(module, episodes: int, num_envs: int, max_steps: int) -> dict:
    start = time.perf_counter()
    result = procgen.evaluate(
        module,
        "bigfish",
        procgen.LevelSplit("val", 200, 250),
        episodes=episodes,
        num_envs=num_envs,
        seed=0,
        max_episode_steps=max_steps,
    )
    seconds = time.perf_counter() - start
    steps = int(np.sum(result.lengths))
    return {"episodes": episodes, "episodes_per_s": episodes / seconds, "env_steps_per_s": steps / seconds}


def main(
    quick: bool = False, device: str | None = None, algos: tuple[str, ...] = ALGOS, write: bool = False
) -> dict:
    # the device train.py's `trainer.accelerator: auto` would take (a job given GPUs that sees none stops)
    try:
        choice = hardware.resolve_accelerator("auto" if device is None else device, setting="--device")
    except hardware.NoGpuError as exc:
        raise SystemExit(str(exc)) from None
    device = choice.device
    on_gpu = device.type == "cuda"
    if not on_gpu:
        print(
            f"NOTE: no GPU used ({choice.reason}): measuring on the CPU (degraded mode). These are CPU "
            "figures, not GPU ones.",
            flush=True,
        )
    # GPU: paper batch sizes, enough steps for stable rates; CPU (degraded mode): small, so it stays short
    steps, warmup, batch = (6, 2, 16) if quick else ((60, 10, 256) if on_gpu else (12, 3, 32))
    episodes, max_steps = (2, 20) if quick else ((64, 500) if on_gpu else (8, 100))
    with tempfile.TemporaryDirectory() as tmp:
        make_synthetic_store(tmp, num_episodes=40 if quick else 400, levels=200, min_len=50, max_len=150)
        result = {
            "machine": hardware.machine_description(precision="auto, per algorithm (see each entry)"),
            "device": torch.cuda.get_device_name(device) if on_gpu else "cpu (degraded mode: no GPU used)",
            "accelerator": choice.to_dict(),
            "algos": {},
        }
        for algo in algos:
            module, entry = bench_algo(algo, Path(tmp) / "store", device, steps, warmup, batch)
            entry["evaluation"] = bench_eval(
                module, episodes, num_envs=min(32, episodes), max_steps=max_steps
            )
            print(f"  {algo} evaluation: {entry['evaluation']['episodes_per_s']:.2f} episodes/s", flush=True)
            result["algos"][algo] = entry
    if write:
        from gendgrl.utils import atomic_write_json

        name = ("gpu" if on_gpu else "gpu_cpu") + ("_quick" if quick else "")
        atomic_write_json(RESULTS / f"{name}.json", result)
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("algos", nargs="*", help=f"default: {' '.join(ALGOS)}")
    parser.add_argument("--device", choices=["cuda", "cpu"], default=None)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    unknown = set(args.algos) - set(ALGOS)
    if unknown:
        parser.error(f"unknown algorithm(s) {sorted(unknown)}; choose from {', '.join(ALGOS)}")
    main(quick=args.quick, device=args.device, algos=tuple(args.algos) or ALGOS, write=True)
