"""Where the BC train step's time goes, per op: convolutions forward and backward, pooling, the linear
layers, elementwise work, the loss, the optimizer and data preparation, by `torch.profiler` at one thread.

    python -m benchmarks.profile_step [--steps N] [--threads N]

The step is bench_cpu_step's (conf/algo/bc, batch 256 of 64x64x3 uint8 frames from a synthetic store,
`compute_loss`, backward, Adam), run with train.py's CPU allocator setting (`hardware.keep_freed_memory`), in
fp32 and, where the CPU has bf16 units, under bf16 autocast. Phases (data preparation: the sampler's batch
and `preprocess`; forward; backward; optimizer) are `record_function` ranges; ops are grouped by name
(:data:`GROUPS`, first match) and their *self* CPU time summed, so every microsecond is counted once.
The profiler's op times are its own clock (on a loaded machine they include other jobs' turns) and it adds
overhead per op: the shares are what to read, not the absolute times (bench_step_flops has those, in CPU
time). Writes results/profile_step_<kind>.json.
"""

from __future__ import annotations

import gendgrl  # noqa: F401  (before torch: OpenMP's PASSIVE wait policy, as train.py runs with)

# isort: split
import argparse
import tempfile
import time
import warnings
from collections import defaultdict
from pathlib import Path

import torch
import torch.nn.functional as F
from torch.profiler import ProfilerActivity, profile, record_function

from benchmarks.bench_cpu_step import _build, _module_config, _optimizer
from gendgrl import hardware
from gendgrl.data.sampler import TransitionSampler
from gendgrl.data.synthetic import make_synthetic_store

RESULTS = Path(__file__).parent / "results"
PHASES = ("data prep", "forward", "backward", "optimizer")
#: (group, substrings of the aten op name); the first group that matches takes the op
GROUPS = (
    ("conv backward", ("convolution_backward",)),
    ("conv forward", ("convolution",)),
    ("pooling backward", ("max_pool2d_with_indices_backward",)),
    ("pooling forward", ("max_pool2d",)),
    ("optimizer (Adam)", ("_foreach", "adam", "lerp", "addcdiv", "addcmul")),
    ("linear layers", ("addmm", "aten::mm", "aten::bmm", "aten::t", "aten::linear")),
    ("loss", ("log_softmax", "nll_loss", "cross_entropy")),
    ("dtype casts and copies", ("copy_", "_to_copy", "aten::to", "contiguous", "clone")),
    ("zero fill", ("fill_", "zero_", "zeros", "empty")),
    ("elementwise (relu, add, div, ...)", ("relu", "threshold", "add", "mul", "div", "sum", "where")),
)


def group_of(name: str) -> str:
    lowered = name.lower()
    for group, needles in GROUPS:
        if any(n in lowered for n in needles):
            return group
    return "other"


def profile_bc(bf16: bool, steps: int, store) -> dict:
    module = _build(_module_config("bc"), channels_last=bool(_module_config("bc").module.channels_last))
    optimizer, _ = _optimizer(module)
    sampler = TransitionSampler(store, batch_size=256, seed=0)
    batches = iter(sampler)

    def step() -> None:
        with record_function("data prep"):  # the sampler's batch (store read, gather) and `preprocess`
            batch = next(batches)
            frames = module.preprocess(batch["observations"])
        with record_function("forward"), torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            loss = F.cross_entropy(module.action_scores(frames), batch["actions"])  # BC.compute_loss
        with record_function("backward"):
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
        with record_function("optimizer"):
            optimizer.step()

    step()  # warm-up: oneDNN picks its kernels, the allocator reaches its peak
    cpu_start = time.process_time()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(steps):
            step()
    cpu_s = time.process_time() - cpu_start
    phase_us: dict[str, float] = defaultdict(float)
    group_us: dict[str, float] = defaultdict(float)
    for evt in prof.events():
        if evt.name in PHASES:
            phase_us[evt.name] += evt.cpu_time_total
        elif not evt.name.startswith(("autograd::", "Optimizer.", "ProfilerStep")):
            group_us[group_of(evt.name)] += evt.self_cpu_time_total
    total = sum(group_us.values())
    phase_total = sum(phase_us.values())
    return {
        "precision": "bf16-mixed" if bf16 else "32-true",
        "steps_profiled": steps,
        "cpu_seconds_per_step_under_profiler": cpu_s / steps,
        "phases_share": {p: phase_us[p] / phase_total for p in PHASES},
        "ops_share": dict(sorted(((g, u / total) for g, u in group_us.items()), key=lambda x: -x[1])),
        "top_ops": [
            {
                "op": e.key,
                "self_ms_per_step_profiler_clock": e.self_cpu_time_total / 1000 / steps,
                "calls": e.count,
            }
            for e in sorted(prof.key_averages(), key=lambda e: -e.self_cpu_time_total)[:12]
        ],
    }


def main(steps: int = 3, threads: int = 1) -> dict:
    warnings.filterwarnings("ignore", message=".*TF32 acceleration on top of oneDNN.*")
    allocation = hardware.keep_freed_memory()
    torch.set_num_threads(threads)
    machine = hardware.machine_description()
    cpu = machine["cpu"]
    precisions = [False] + ([True] if cpu["avx512_bf16"] or cpu["amx"] else [])
    with tempfile.TemporaryDirectory() as tmp:
        store = make_synthetic_store(tmp, num_episodes=40, levels=200, min_len=50, max_len=150)
        rows = [profile_bc(bf16, steps, store) for bf16 in precisions]
    result = {
        "command": f"python -m benchmarks.profile_step --steps {steps} --threads {threads}",
        "machine": machine,
        "cpu_kind": cpu["summary"],
        "allocator": allocation,
        "threads": threads,
        "profiles": {r["precision"]: r for r in rows},
    }
    for r in rows:
        print(f"\nBC step, {r['precision']}, {cpu['summary']}, {threads} thread(s):")
        print(f"  {r['cpu_seconds_per_step_under_profiler']:.2f} CPU s/step under the profiler")
        print("  phases: " + ", ".join(f"{p} {100 * s:.0f}%" for p, s in r["phases_share"].items()))
        for group, share in r["ops_share"].items():
            print(f"  {group:36s} {100 * share:5.1f}%")
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    from gendgrl.utils import atomic_write_json

    out = main(args.steps, args.threads)
    kind = next((f for f in ("amx", "avx512_bf16", "avx512", "avx2") if out["machine"]["cpu"].get(f)), "cpu")
    atomic_write_json(RESULTS / f"profile_step_{kind}.json", out)
