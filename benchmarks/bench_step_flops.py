"""Each algorithm's train step against the CPU's limit: FLOPs per sample, achieved GFLOP/s, and the ratio to
a 2048x2048 GEMM on the same thread at the same precision, measured side by side in one process.

    python -m benchmarks.bench_step_flops [--quick] [--steps N] [--threads N] [algo ...]

writes results/step_flops_<kind>.json, one file per CPU kind (avx2, avx512, avx512_bf16, amx).

Every train step is the project's own (conf/algo's module, through Lightning and the OfflineDataModule of a
synthetic store, as train.py runs it: uint8 batches, the algorithm's `preprocess`, forward, backward, the
optimizer step(s); IQL's four manual optimizers). FLOPs are counted by `torch.utils.flop_counter.
FlopCounterMode` over one whole step (matmuls and convolutions, forward and backward; elementwise work and
the optimizer count zero FLOPs, so the ratio says how close the step's time gets to its matmul content).
A sample is what the DataModule counts: a transition (BC, BCQ, CQL, IQL) or a window of `context_len`
frames (BCT, DT). Transition algorithms run at batch 256 (BC's and CQL's paper batch), window algorithms at
`WINDOW_FRAMES` frames per batch (256 // context_len windows), so every step is about as large.

The allocator: train.py runs CPU training with `hardware.keep_freed_memory()` (glibc keeps freed blocks
instead of unmapping them, so a step's activations reuse pages rather than faulting in fresh ones); every
row here runs with it. Because it changes the whole process, the before/after comparison (`allocator`
in the result: BC with glibc's default malloc against the kept memory) runs in child processes, two rounds
in alternating order, each child with its own GEMM, and reports both ratios and the speed-up side by side
(not in --quick, whose batch of 32 is too small for the allocator to matter).

Timing is this process's CPU time (`time.process_time`) at one thread: on a shared machine the wall clock
includes other jobs' turns, CPU time does not. The GEMM is timed right before and right after each
algorithm's steps and the ratio uses their mean, so both rates come from the same minutes of the same
machine. bf16 (autocast, `bf16-mixed`) is measured only where the CPU has bf16 units (AVX512-BF16 or AMX);
elsewhere bf16 is emulated and the result says so.
"""

from __future__ import annotations

import gendgrl  # noqa: F401  (before torch: OpenMP's PASSIVE wait policy, as train.py runs with)

# isort: split
import argparse
import json
import logging
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import lightning as L
import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate
from torch.utils.flop_counter import FlopCounterMode

from benchmarks.timing_trainer import timing_trainer
from gendgrl import hardware
from gendgrl.data.modules import OfflineDataModule
from gendgrl.data.synthetic import make_synthetic_store

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"
RESULTS = Path(__file__).parent / "results"
ALGOS = ("bc", "bcq", "cql", "iql", "bct", "dt")
GEMM_N = 2048
TRANSITION_BATCH = 256
WINDOW_FRAMES = 256
PRECISIONS = {"fp32": ("32-true", torch.float32), "bf16": ("bf16-mixed", torch.bfloat16)}


def gemm_gflops(dtype: torch.dtype, n: int = GEMM_N, repeats: int = 3) -> float:
    """The best of `repeats` n x n GEMMs on this thread, in GFLOP/s of CPU time."""
    a, b = torch.randn(n, n).to(dtype), torch.randn(n, n).to(dtype)
    torch.mm(a, b)  # warm-up: oneDNN / BLAS picks its kernel
    best = float("inf")
    for _ in range(repeats):
        start = time.process_time()
        torch.mm(a, b)
        best = min(best, time.process_time() - start)
    return 2 * n**3 / best / 1e9


class _StepMeter(L.Callback):
    """Counts the FLOPs of batch 0 (also the warm-up) and times batches 1..steps in CPU and wall seconds;
    stops training after them."""

    def __init__(self, steps: int):
        self.steps, self.counter, self.cpu, self.wall, self.samples = steps, None, [], [], 0
        self.flops, self.batch_samples = 0, 0

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx):
        if batch_idx == 0:
            self.counter = FlopCounterMode(display=False)
            self.counter.__enter__()
        self._cpu, self._wall = time.process_time(), time.perf_counter()

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        cpu, wall = time.process_time() - self._cpu, time.perf_counter() - self._wall
        if batch_idx == 0:
            self.counter.__exit__(None, None, None)
            self.flops, self.batch_samples = self.counter.get_total_flops(), len(batch["actions"])
        else:
            self.cpu.append(cpu)
            self.wall.append(wall)
        if batch_idx >= self.steps:
            trainer.should_stop = True


def _algo_config(algo: str):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="train", overrides=[f"algo={algo}", "dataset=synthetic"]).algo


def bench_step(algo: str, store_dir: Path, precision: str, steps: int, frames: int) -> dict:
    """One algorithm's train step at one precision: FLOPs per sample, CPU seconds per step."""
    cfg = _algo_config(algo)
    context = cfg.module.get("context_len")
    batch_size = max(1, frames // context) if context else frames
    torch.manual_seed(0)
    module = instantiate(cfg.module, _convert_="all")
    datamodule = OfflineDataModule(
        name="synthetic",
        store_dir=str(store_dir),
        batch_size=batch_size,
        batch_kind=type(module).batch_kind,
        context_len=context,
        seed=0,
    )
    datamodule.setup()
    if hasattr(module, "configure_from_data"):  # BCT, DT: the LR schedule and return scale
        module.configure_from_data(datamodule)
    meter = _StepMeter(steps)
    trainer = timing_trainer(meter, precision)
    trainer.fit(module, datamodule=datamodule)
    cpu_s, wall_s = statistics.median(meter.cpu), statistics.median(meter.wall)
    samples = meter.batch_samples
    return {
        "sample": f"window of {context} frames" if context else "transition",
        "batch_size": samples,
        "flops_per_sample": meter.flops / samples,
        "cpu_seconds_per_step": cpu_s,
        "wall_seconds_per_step": wall_s,
        "samples_per_cpu_second": samples / cpu_s,
        "gflops": meter.flops / cpu_s / 1e9,
        "steps_timed": len(meter.cpu),
    }


def bf16_units(cpu: dict) -> bool:
    return bool(cpu["avx512_bf16"] or cpu["amx"])


def cpu_kind_slug(cpu: dict) -> str:
    """The CPU kind in a result file's name, one file per kind: amx, avx512_bf16, avx512, avx2 or the arch."""
    for flag in ("amx", "avx512_bf16", "avx512", "avx2"):
        if cpu.get(flag):
            return flag
    return str(cpu.get("arch", "cpu"))


def compare_allocators(algo: str, steps: int, quick: bool, rounds: int = 2) -> dict:
    """`algo`'s step with glibc's default malloc ("before") and with `keep_freed_memory` ("after"), each in
    its own child process (the setting is process-wide), `rounds` rounds in alternating order."""
    runs: dict[str, list[dict]] = {"glibc default": [], "kept (train.py's)": []}
    flags = {"glibc default": "glibc", "kept (train.py's)": "kept"}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(rounds):
            for name in list(runs) if r % 2 == 0 else list(runs)[::-1]:
                out = Path(tmp) / f"{flags[name]}{r}.json"
                command = [sys.executable, "-m", "benchmarks.bench_step_flops", algo, "--steps", str(steps)]
                command += ["--allocator", flags[name], "--no-compare", "--out", str(out)]
                subprocess.run(command + (["--quick"] if quick else []), check=True, capture_output=True)
                runs[name].append(json.loads(out.read_text())["precisions"]["fp32"][algo])
    rows = {
        name: {
            "cpu_seconds_per_step": statistics.median(r["cpu_seconds_per_step"] for r in rs),
            "gflops": statistics.median(r["gflops"] for r in rs),
            "gemm_gflops": statistics.median(r["gemm_gflops"] for r in rs),
            "ratio_to_gemm": statistics.median(r["ratio_to_gemm"] for r in rs),
            "rounds": rs,
        }
        for name, rs in runs.items()
    }
    speedup = [b["cpu_seconds_per_step"] / a["cpu_seconds_per_step"] for b, a in zip(*runs.values())]
    return {"algo": algo, "precision": "fp32", "variants": rows, "speedup_per_round": speedup}


def main(
    quick: bool = False,
    steps: int | None = None,
    threads: int = 1,
    algos: tuple[str, ...] = ALGOS,
    allocator: str = "kept",
    compare: bool = True,
) -> dict:
    warnings.filterwarnings("ignore", message=".*(TF32|does not have many workers|GPU available).*")
    logging.getLogger("lightning.pytorch").setLevel(logging.WARNING)  # "GPU available: False" x 6
    allocation = hardware.keep_freed_memory() if allocator == "kept" else "glibc's default malloc"
    torch.set_num_threads(threads)
    steps = steps or (1 if quick else 3)
    frames = 32 if quick else TRANSITION_BATCH
    machine = hardware.machine_description(precision="fp32 and, with bf16 units, bf16-mixed")
    cpu = machine["cpu"]
    precisions = ["fp32", "bf16"] if bf16_units(cpu) else ["fp32"]
    result = {
        "command": "python -m benchmarks.bench_step_flops" + (" --quick" if quick else ""),
        "machine": machine,
        "cpu_kind": cpu["summary"],
        "threads": threads,
        "steps_timed_per_algo": steps,
        "gemm": f"{GEMM_N}x{GEMM_N} torch.mm, best of 3, timed before and after each algorithm",
        "bf16": "measured" if "bf16" in precisions else f"not measured: no bf16 units ({cpu['capability']})",
        "allocator": allocation,
        "precisions": {},
    }
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        make_synthetic_store(tmp, num_episodes=40, levels=200, min_len=50, max_len=150)
        for name in precisions:
            trainer_precision, dtype = PRECISIONS[name]
            rows = {}
            for algo in algos:
                before = gemm_gflops(dtype)
                row = bench_step(algo, Path(tmp) / "store", trainer_precision, steps, frames)
                after = gemm_gflops(dtype)
                row["gemm_gflops"] = (before + after) / 2
                row["ratio_to_gemm"] = row["gflops"] / row["gemm_gflops"]
                rows[algo] = row
                print(
                    f"  {name} {algo}: {row['flops_per_sample'] / 1e6:.0f} MFLOP/sample, "
                    f"{row['gflops']:.1f} GFLOP/s = {100 * row['ratio_to_gemm']:.0f}% of the GEMM's "
                    f"{row['gemm_gflops']:.1f}",
                    flush=True,
                )
            result["precisions"][name] = rows
    if compare and not quick:  # a smoke run skips the child processes (their start-up dominates)
        result["allocator_before_after"] = compare_allocators("bc", steps, quick)
    result["seconds"] = time.perf_counter() - start
    print_table(result)
    return result


def print_table(result: dict) -> None:
    print(f"\n{result['cpu_kind']}, {result['threads']} thread(s), CPU time; bf16: {result['bf16']}")
    print(
        f"{'precision':9s} {'algo':5s} {'sample':22s} {'MFLOP/sample':>12s} {'s/step':>7s} {'GFLOP/s':>8s} "
        f"{'GEMM GFLOP/s':>12s} {'ratio':>6s}"
    )
    for name, rows in result["precisions"].items():
        for algo, r in rows.items():
            print(
                f"{name:9s} {algo:5s} {r['sample']:22s} {r['flops_per_sample'] / 1e6:12.1f} "
                f"{r['cpu_seconds_per_step']:7.2f} {r['gflops']:8.1f} {r['gemm_gflops']:12.1f} "
                f"{100 * r['ratio_to_gemm']:5.0f}%"
            )
    cmp = result.get("allocator_before_after")
    if cmp:
        print(f"\n{cmp['algo']} {cmp['precision']} before/after, side by side (child processes in turn):")
        for name, r in cmp["variants"].items():
            print(
                f"  {name:18s} {r['cpu_seconds_per_step']:6.2f} s/step {r['gflops']:6.1f} GFLOP/s, GEMM "
                f"{r['gemm_gflops']:5.1f}: {100 * r['ratio_to_gemm']:3.0f}% of the GEMM"
            )
        rounds = ", ".join(f"{x:.2f}x" for x in cmp["speedup_per_round"])
        print(f"  speed-up per round: {rounds}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("algos", nargs="*", help=f"default: {' '.join(ALGOS)}")
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--steps", type=int, default=None, help="timed steps per algorithm (default 3)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument(
        "--allocator", choices=["kept", "glibc"], default="kept", help="kept: train.py's (default)"
    )
    parser.add_argument("--no-compare", action="store_true", help="skip BC's allocator before/after")
    parser.add_argument("--out", type=Path, default=None, help="result file (default: results/)")
    args = parser.parse_args()
    unknown = set(args.algos) - set(ALGOS)
    if unknown:
        parser.error(f"unknown algorithm(s) {sorted(unknown)}; choose from {', '.join(ALGOS)}")
    from gendgrl.utils import atomic_write_json

    algos = tuple(args.algos) or ALGOS
    out = main(args.quick, args.steps, args.threads, algos, args.allocator, not args.no_compare)
    kind = cpu_kind_slug(out["machine"]["cpu"])
    default = RESULTS / f"step_flops_{kind}{'_quick' if args.quick else ''}.json"
    atomic_write_json(args.out or default, out)
