"""Where the IMPALA train step loses to the GEMM: each of its convolutions alone, forward and backward, in
GFLOP/s against a same-thread 2048x2048 GEMM at the same precision, measured side by side in one process.

    python -m benchmarks.bench_conv_layers [--batch 256] [--repeats 3] [--threads 1] [--quick]

writes results/conv_layers_<kind>.json (one file per CPU kind, as bench_step_flops). Each distinct
convolution shape of the encoder (`gendgrl.models.impala.ImpalaEncoder`, channels 16, 32, 32; the shapes
repeat across residual blocks, and `count` says how often) runs at the train step's batch in channels_last,
as training runs: fp32, and bf16 autocast where the CPU has bf16 units. Backward computes the weight
gradient and, except for the first layer (its input is the frames), the input gradient. FLOPs come from
`torch.utils.flop_counter.FlopCounterMode`; the time is this process's CPU time, the best of `repeats`. The
GEMM is timed right before and after each layer, and the ratio uses their mean.

The step's share of each shape (`flops_share`) weighs the ratios: a layer at 40% of the GEMM that holds a
third of the FLOPs costs more than one at 20% that holds 2%.
"""

from __future__ import annotations

import gendgrl  # noqa: F401  (before torch: OpenMP's PASSIVE wait policy, as train.py runs with)

# isort: split
import argparse
import time
from collections import Counter

import torch
from torch import nn
from torch.utils.flop_counter import FlopCounterMode

from benchmarks.bench_step_flops import RESULTS, bf16_units, cpu_kind_slug, gemm_gflops
from gendgrl import hardware
from gendgrl.models.impala import ImpalaEncoder
from gendgrl.utils import atomic_write_json, recorded_path

BATCH = 256


def conv_shapes(batch: int) -> list[dict]:
    """The encoder's convolutions as (in, out, side of the input, first layer or not), with their count."""
    encoder = ImpalaEncoder()
    seen: Counter = Counter()
    sides: dict[nn.Conv2d, int] = {}

    def record(module, inputs, output):
        sides[module] = inputs[0].shape[-1]

    hooks = [m.register_forward_hook(record) for m in encoder.modules() if isinstance(m, nn.Conv2d)]
    with torch.no_grad():
        encoder(torch.zeros(1, 3, 64, 64))
    for hook in hooks:
        hook.remove()
    first = next(m for m in encoder.modules() if isinstance(m, nn.Conv2d))
    for conv, side in sides.items():
        seen[(conv.in_channels, conv.out_channels, side, conv is first)] += 1
    return [{"in": c_in, "out": c_out, "side": side, "first": first, "count": n, "batch": batch}
            for (c_in, c_out, side, first), n in seen.items()]  # fmt: skip


def _best(fn, repeats: int) -> float:
    fn()  # warm-up: oneDNN picks and caches its primitive
    best = float("inf")
    for _ in range(repeats):
        start = time.process_time()
        fn()
        best = min(best, time.process_time() - start)
    return best


def bench_shape(shape: dict, dtype: torch.dtype, repeats: int) -> dict:
    conv = nn.Conv2d(shape["in"], shape["out"], 3, padding=1).to(memory_format=torch.channels_last)
    x = torch.randn(shape["batch"], shape["in"], shape["side"], shape["side"]).to(
        memory_format=torch.channels_last
    )
    x.requires_grad_(not shape["first"])
    autocast = torch.autocast("cpu", dtype=torch.bfloat16, enabled=dtype == torch.bfloat16)

    def forward():
        with autocast:
            return conv(x)

    y = forward()
    grad = torch.randn_like(y)

    def backward():
        out = forward()
        out.backward(grad)

    with FlopCounterMode(display=False) as counter:
        forward()
    forward_flops = counter.get_total_flops()
    with FlopCounterMode(display=False) as counter:
        backward()
    backward_flops = counter.get_total_flops() - forward_flops
    gemm_before = gemm_gflops(dtype)
    forward_s = _best(forward, repeats)
    backward_s = _best(backward, repeats) - forward_s  # backward() runs its own forward
    gemm = (gemm_before + gemm_gflops(dtype)) / 2
    forward_rate, backward_rate = (
        forward_flops / forward_s / 1e9,
        backward_flops / max(backward_s, 1e-9) / 1e9,
    )
    return {
        **shape,
        "forward_gflops": forward_rate,
        "backward_gflops": backward_rate,
        "gemm_gflops": gemm,
        "forward_ratio_to_gemm": forward_rate / gemm,
        "backward_ratio_to_gemm": backward_rate / gemm,
        "flops_per_sample": (forward_flops + backward_flops) / shape["batch"] * shape["count"],
    }


def main(batch: int = BATCH, repeats: int = 3, threads: int = 1, quick: bool = False) -> dict:
    if quick:  # make bench --quick: a smoke run
        batch, repeats = 32, 1
    torch.set_num_threads(threads)
    machine = hardware.machine_description()
    precisions = {"fp32": torch.float32}
    if bf16_units(machine["cpu"]):
        precisions["bf16"] = torch.bfloat16
    shapes = conv_shapes(batch)
    result = {"command": "python -m benchmarks.bench_conv_layers", "machine": machine,
              "cpu_kind": machine["cpu"]["summary"], "threads": threads, "batch": batch,
              "bf16": "measured" if "bf16" in precisions else "not measured: no bf16 units (emulated)",
              "precisions": {}}  # fmt: skip
    for name, dtype in precisions.items():
        rows = [bench_shape(shape, dtype, repeats) for shape in shapes]
        total = sum(r["flops_per_sample"] for r in rows)
        for r in rows:
            r["flops_share"] = r["flops_per_sample"] / total
        result["precisions"][name] = rows
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / f"conv_layers_{cpu_kind_slug(machine['cpu'])}.json"
    if not quick:
        atomic_write_json(path, result)
    print_table(result)
    if not quick:
        print(f"wrote {recorded_path(path)}")
    return result


def print_table(result: dict) -> None:
    print(f"{result['cpu_kind']}, {result['threads']} thread(s), batch {result['batch']}, channels_last")
    for name, rows in result["precisions"].items():
        print(
            f"\n{name}: conv (in->out, input side, count) | FLOP share | forward, backward GFLOP/s (x GEMM)"
        )
        for r in rows:
            print(
                f"  {r['in']:>2}->{r['out']:<2} {r['side']:>2}px x{r['count']} | {r['flops_share']:5.1%} | "
                f"{r['forward_gflops']:6.1f} ({r['forward_ratio_to_gemm']:.2f}), "
                f"{r['backward_gflops']:6.1f} ({r['backward_ratio_to_gemm']:.2f}) "
                f"| GEMM {r['gemm_gflops']:.0f}"
            )


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--batch", type=int, default=BATCH)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--quick", action="store_true", help="batch 32, one repeat, nothing written")
    args = parser.parse_args()
    main(args.batch, args.repeats, args.threads, args.quick)
