"""The IMPALA train step on the CPU: today's default against channels-last, torch.compile, oneDNN off and
another thread count, side by side in one process, with a check that every variant computes the same losses.

    python -m benchmarks.bench_cpu_step [--quick] [--threads N] [--precision P] [bc cql bct]

writes results/cpu_step_<kind>[_<precision>].json, one file per CPU kind (avx2, avx512, avx512_bf16, amx).
Every variant runs with train.py's CPU allocator setting (`hardware.keep_freed_memory`).

Workloads: BC and CQL as conf/algo configures them (batch 256 of 64x64x3 uint8 frames from a synthetic store,
through the algorithm's own `preprocess`; forward + backward + optimizer step, and CQL's target update) and,
in full mode, BCT (a smaller batch of windows: 16 x context 16 = 256 frames, Nature CNN + GPT). The step is
a bare loop (`compute_loss`, `backward`, the module's own optimizer): Lightning's overhead is
bench_train's topic. Precision is what `precision: auto` resolves to for the algorithm on this machine.

Variants (one module each, built from the same seed):
  default          conf/algo's `channels_last`, eager, oneDNN on, the comparison's thread count
  channels_last=X  the other value of conf/algo's `channels_last` (model weights in that memory format; the
                   input is channels-last either way: `frames_to_float` is a permute of HWC frames)
  threads=N        the default at the other thread count (1 <-> 2; quick: BC only)
  mkldnn off       torch.backends.mkldnn.enabled = False, ATen's own conv kernels (BC, BCT: CQL runs BC's
                   conv kernels, so the rows that are slow everywhere are paid for once)
  NCHW input       weights and input both contiguous NCHW (`.contiguous()` after the permute): what the
                   free channels-last strides of `frames_to_float` are worth (full mode, BC)
  torch.compile    `torch.compile(module.compute_loss)`, default mode (full mode, BC and CQL; compiling
                   costs ~15 s with inductor's on-disk cache, minutes without it on a busy 2-core machine)
  compile TD target  CQL with only its no-grad double-DQN target compiled (full mode)

Method (a shared, noisy machine): every round restores every module to the same initial weights, makes a
fresh optimizer and runs the same `steps` batches through each variant in turn (order reversed every other
round). Round 0 is a one-step warm-up (and where torch.compile compiles). Per round a variant's speed is
divided by the default's in that round; the table shows the median of those paired ratios, by the wall
clock and by this process's CPU time. At one thread CPU time is the step's cost without the preemption by
other jobs (wall-clock ratios on a loaded 2-core machine swing +-30% round to round), so the verdict uses
it; the threads row can only be compared by the wall clock. "Same losses":
every step's loss of a variant equals the default's within `LOSS_RTOL` (relative), reported as the max abs
difference over all rounds and steps. Comparisons run at one thread by default: on a shared 2-core machine
two OpenMP threads stall whenever another process runs, which would swamp the ratios; the threads row says
what two threads give. oneDNN graph fusion (`torch.jit.enable_onednn_fusion`) applies to TorchScript
inference graphs only; the training path uses none, so it is not measured.

The rule per CPU kind: a variant becomes a default only where this benchmark, run on that kind of CPU,
finds it clearly faster (median >= CLEARLY_FASTER, faster in three rounds of four) with the same losses.
On an AMX / AVX512-BF16 CPU `precision: auto` gives bf16-validated algorithms bf16-mixed, and every variant
here then runs under bf16 autocast: the same command measures that kind as it trains.
"""

from __future__ import annotations

import gendgrl  # noqa: F401  (before torch: OpenMP's PASSIVE wait policy, as train.py runs with)

# isort: split
import argparse
import copy
import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from gendgrl import hardware
from gendgrl.algos.qlearning import QLearningAlgorithm
from gendgrl.data.sampler import TransitionSampler
from gendgrl.data.synthetic import make_synthetic_store
from gendgrl.data.windows import WindowSampler

CONF_DIR = Path(__file__).resolve().parents[1] / "conf"
RESULTS = Path(__file__).parent / "results"
#: fp32 sums in another order differ in the last bits; after a few Adam steps that stays far below this
LOSS_RTOL = 1e-3
#: a variant is "clearly faster" (worth a default) from this median paired ratio, with the same losses and
#: faster than the default in at least three rounds of four (lower quartile of the ratios >= 1)
CLEARLY_FASTER = 1.15
BCT_WINDOWS, BCT_CONTEXT = 16, 16


@dataclass(frozen=True)
class Variant:
    name: str
    channels_last: bool | None = None  # None: conf/algo's value
    threads: int | None = None  # None: the comparison's thread count
    mkldnn: bool = True
    compile: str | None = None  # "loss": torch.compile(compute_loss); "target": the no-grad TD target only
    nchw_input: bool = False


@dataclass
class Run:
    """One variant of one workload: its module, compiled loss (if any), timings and losses per round."""

    variant: Variant
    module: torch.nn.Module
    loss_fn: Callable | None = None
    wall: list[float] = field(default_factory=list)  # seconds per timed round
    cpu: list[float] = field(default_factory=list)  # this process's CPU seconds per timed round
    losses: list[list[float]] = field(default_factory=list)  # per round (warm-up included)
    first_call_s: float | None = None
    skipped: str | None = None


def _module_config(algo: str):
    overrides = [f"algo={algo}", "dataset=synthetic"]
    if algo == "bct":
        overrides.append(f"algo.module.context_len={BCT_CONTEXT}")
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose(config_name="train", overrides=overrides).algo


def _build(algo_cfg, channels_last: bool) -> torch.nn.Module:
    torch.manual_seed(0)  # every variant starts from the same weights
    module = instantiate(algo_cfg.module, channels_last=channels_last, _convert_="all")
    if hasattr(module, "configure_from_data"):  # BCT: its LR schedule comes from the data; fixed here
        warmup = module.hparams.warmup_tokens / (BCT_WINDOWS * BCT_CONTEXT)
        module._schedule = (warmup, 1e9)
    module.setup("fit")  # what Lightning calls: the memory format, fp32 score heads
    return module


def _optimizer(module):
    """The module's own optimizer (and per-step LR schedule, BCT)."""
    conf = module.configure_optimizers()
    if isinstance(conf, dict):
        return conf["optimizer"], conf["lr_scheduler"]["scheduler"]
    return conf, None


def _train_steps(run: Run, batches: list[dict], bf16: bool) -> tuple[float, float, list[float]]:
    """Wall and CPU seconds and losses of `batches` train steps from the module's current weights and a
    fresh optimizer."""
    module, loss_fn = run.module, run.loss_fn or run.module.compute_loss
    optimizer, scheduler = _optimizer(module)
    clip = getattr(module, "hparams", {}).get("grad_clip")
    losses, start, cpu_start = [], time.perf_counter(), time.process_time()
    for batch in batches:
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            loss = loss_fn(batch)["loss"]
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if clip:  # BCT clips in Lightning's hook; the same call here
            torch.nn.utils.clip_grad_norm_(module.parameters(), clip)
        optimizer.step()
        if scheduler is not None:
            scheduler.step()
        if isinstance(module, QLearningAlgorithm):
            module.update_targets()  # part of each Q-learning update (Lightning's on_train_batch_end)
        losses.append(float(loss.detach()))
    return time.perf_counter() - start, time.process_time() - cpu_start, losses


def _run_variant(run: Run, batches: list[dict], initial: dict, base_threads: int, seed: int, bf16: bool):
    run.module.load_state_dict(initial)  # the same weights (and target nets, update counter) every round
    torch.manual_seed(seed)  # the same dropout masks (BCT)
    torch.set_num_threads(run.variant.threads or base_threads)
    try:
        with torch.backends.mkldnn.flags(enabled=run.variant.mkldnn):
            return _train_steps(run, batches, bf16)
    finally:
        torch.set_num_threads(base_threads)


def _batches(algo: str, store, count: int, seed: int) -> list[dict]:
    if algo == "bct":
        sampler = WindowSampler(store, batch_size=BCT_WINDOWS, context_len=BCT_CONTEXT, seed=seed)
    else:
        sampler = TransitionSampler(store, batch_size=256, seed=seed)
    it = iter(sampler)
    return [next(it) for _ in range(count)]


def _variants(default_cl: bool, base_threads: int, quick: bool, algo: str) -> list[Variant]:
    """What each workload compares. CQL's step runs the same conv kernels as BC's (plus two no-grad
    forwards), so the rows that are slow everywhere (oneDNN off, NCHW input) are paid for once, on BC."""
    other_threads = 2 if base_threads == 1 else 1
    variants = [Variant("default"), Variant(f"channels_last={not default_cl}", channels_last=not default_cl)]
    if not quick or algo == "bc":
        today = " (today's)" if hardware.resolve_threads(None).resolved == other_threads else ""
        variants.append(Variant(f"threads={other_threads}{today}", threads=other_threads))
    if algo in ("bc", "bct"):
        variants.append(Variant("mkldnn off", mkldnn=False))
    if algo == "bc" and not quick:
        variants.append(Variant("NCHW input", channels_last=False, nchw_input=True))
    if algo != "bct" and not quick:
        variants.append(Variant("torch.compile", compile="loss"))
    if algo == "cql" and not quick:  # inference-mode graphs compile better than training ones (perf notes)
        variants.append(Variant("compile TD target", compile="target"))
    return variants


def bench_workload(
    algo: str, store, rounds: int, steps: int, base_threads: int, quick: bool, precision_setting: str = "auto"
) -> dict:
    algo_cfg = _module_config(algo)
    default_cl = bool(algo_cfg.module.channels_last)
    setting = algo_cfg.precision if precision_setting == "auto" else precision_setting
    precision = hardware.resolve_precision(
        setting,
        accelerator="cpu",
        bf16_validated=bool(algo_cfg.bf16_validated),
    )
    bf16 = precision.resolved.startswith("bf16")
    runs = []
    for v in _variants(default_cl, base_threads, quick, algo):
        run = Run(v, _build(algo_cfg, default_cl if v.channels_last is None else v.channels_last))
        if v.nchw_input:
            permuted = run.module.preprocess
            run.module.preprocess = lambda frames, permuted=permuted: permuted(frames).contiguous()
        if v.compile == "loss":
            run.loss_fn = torch.compile(run.module.compute_loss)
        elif v.compile == "target":  # an instance attribute: compute_loss finds it through self
            run.module.double_dqn_target = torch.compile(run.module.double_dqn_target)
        runs.append(run)
    initial = copy.deepcopy(runs[0].module.state_dict())
    frames_per_step = BCT_WINDOWS * BCT_CONTEXT if algo == "bct" else 256
    print(
        f"{algo}: channels_last={default_cl} in conf/algo, precision {precision.resolved}; "
        f"{rounds} timed rounds x {steps} steps after a 1-step warm-up",
        flush=True,
    )
    for r in range(rounds + 1):
        batches = _batches(algo, store, 1 if r == 0 else steps, seed=r)
        order = runs if r % 2 == 0 else runs[::-1]
        for run in order:
            if run.skipped:
                continue
            try:
                wall, cpu, losses = _run_variant(run, batches, initial, base_threads, seed=r, bf16=bf16)
            except Exception as error:  # torch.compile needs a C++ compiler and may fail on a machine
                if not run.variant.compile:
                    raise
                run.skipped = f"torch.compile failed here: {type(error).__name__}: {str(error)[:200]}"
                print(f"  {run.variant.name}: {run.skipped}", flush=True)
                continue
            run.losses.append(losses)
            if r == 0:
                run.first_call_s = wall
            else:
                run.wall.append(wall)
                run.cpu.append(cpu)
        done = [x for x in runs if not x.skipped and len(x.wall) == r and r > 0]
        if done:
            line = "  ".join(f"{x.variant.name} {frames_per_step * steps / x.wall[-1]:.0f}" for x in done)
            print(f"  round {r}: {line} frames/s", flush=True)
    summary = _summarize(algo, runs, default_cl, precision, frames_per_step * steps)
    return {**summary, "frames_per_step": frames_per_step}


def _ratios(mine: list[float], default: list[float]) -> dict:
    """Paired speed ratios (default's seconds / mine, round by round): median, range, lower quartile."""
    r = np.array(default) / np.array(mine)
    return {
        "median": float(np.median(r)),
        "range": [float(r.min()), float(r.max())],
        "q25": float(np.percentile(r, 25)),
    }


def _summarize(algo, runs: list[Run], default_cl: bool, precision, frames_per_round: int) -> dict:
    base = runs[0]
    rows = {}
    for run in runs:
        if run.skipped:
            rows[run.variant.name] = {"skipped": run.skipped}
            continue
        diffs = [abs(a - b) for mine, ref in zip(run.losses, base.losses) for a, b in zip(mine, ref)]
        scale = max(abs(x) for ref in base.losses for x in ref)
        wall, cpu = _ratios(run.wall, base.wall), _ratios(run.cpu, base.cpu)
        # at the same thread count the process's CPU time is the speed without the other jobs' preemption;
        # across thread counts only the wall clock says which is faster
        speed = wall if run.variant.threads else cpu
        row = {
            "frames_per_s_median": float(np.median(frames_per_round / np.array(run.wall))),
            "wall_ratio_vs_default": wall,
            "cpu_ratio_vs_default": cpu,
            "speed_ratio": "wall" if run.variant.threads else "cpu",
            "max_abs_loss_difference": float(max(diffs)),
            "same_losses": bool(max(diffs) <= LOSS_RTOL * scale),
            "losses": run.losses,
        }
        # threads are not a candidate: `threads: null` already resolves them from the CPUs this process may
        # use (gendgrl.hardware); the row says what that choice is worth against the other count
        row["clearly_faster"] = bool(
            not run.variant.threads
            and row["same_losses"]
            and speed["median"] >= CLEARLY_FASTER
            and speed["q25"] >= 1.0
        )
        if run.variant.compile:  # compile + first step, minus an eager first step
            row["compile_seconds"] = float(run.first_call_s - base.first_call_s)
        rows[run.variant.name] = row
    return {
        "conf_channels_last": default_cl,
        # the rule: a variant replaces the default only where it is clearly faster with the same losses
        "clearly_faster_with_same_losses": [n for n, row in rows.items() if row.get("clearly_faster")],
        "precision": precision.resolved,
        "precision_reason": precision.reason,
        "variants": rows,
    }


def _print_table(result: dict) -> None:
    print(
        f"\n{'workload':8s} {'variant':20s} {'frames/s':>8s} {'wall ratio':>10s} {'CPU ratio (range)':>19s} "
        f"{'max|dloss|':>10s} same  note"
    )
    for algo, w in result["workloads"].items():
        for name, row in w["variants"].items():
            if "skipped" in row:
                print(f"{algo:8s} {name:20s} {'-':>8s} {'':>10s} {'':>19s} {'':>10s}  -    {row['skipped']}")
                continue
            cpu, wall = row["cpu_ratio_vs_default"], row["wall_ratio_vs_default"]
            lo, hi = cpu["range"]
            note = f"compile {row['compile_seconds']:.0f} s" if "compile_seconds" in row else ""
            if row["speed_ratio"] == "wall":
                note = "compare wall (threads)"
            print(
                f"{algo:8s} {name:20s} {row['frames_per_s_median']:8.1f} {wall['median']:9.2f}x "
                f"{cpu['median']:6.2f}x ({lo:4.2f}-{hi:4.2f}) {row['max_abs_loss_difference']:10.2e} "
                f"{'yes ' if row['same_losses'] else 'NO  '} {note}"
            )


def main(quick: bool = False, threads: int = 1, precision: str = "auto", algos: tuple[str, ...] = ()) -> dict:
    warnings.filterwarnings("ignore", message=".*TF32 acceleration on top of oneDNN.*")
    rounds, steps = (1, 2) if quick else (4, 2)
    algos = algos or (("bc", "cql") if quick else ("bc", "cql", "bct"))
    allocation = hardware.keep_freed_memory()  # as train.py runs CPU training
    torch.set_num_threads(threads)
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        store = make_synthetic_store(tmp, num_episodes=40, levels=200, min_len=50, max_len=150)
        workloads = {a: bench_workload(a, store, rounds, steps, threads, quick, precision) for a in algos}
    flags = f"{' --quick' if quick else ''} --threads {threads} --precision {precision} {' '.join(algos)}"
    result = {
        "command": f"python -m benchmarks.bench_cpu_step{flags}",
        "machine": hardware.machine_description(),
        "allocator": allocation,
        "threads_compared_at": threads,
        "default_threads_here": hardware.resolve_threads(None).resolved,
        "rounds": rounds,
        "steps_per_round": steps,
        "loss_rtol": LOSS_RTOL,
        "workloads": workloads,
        "seconds": time.perf_counter() - start,
    }
    _print_table(result)
    for algo, w in workloads.items():
        better = w["clearly_faster_with_same_losses"]
        verdict = f"faster: {', '.join(better)}" if better else "keep today's default"
        print(
            f"{algo}: {verdict} (a variant needs a median >= {CLEARLY_FASTER}x, faster in 3 rounds of 4, "
            "and the same losses)"
        )
    print(
        f"({result['seconds']:.0f} s; ratio = median over rounds of the variant's speed / the default's in "
        "the same round; CPU = this process's CPU time)"
    )
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--threads", type=int, default=1, help="thread count of the comparison (default 1)")
    parser.add_argument(
        "--precision", choices=["auto", "32-true", "bf16-mixed"], default="auto", help="auto: as train.py"
    )
    parser.add_argument("algos", nargs="*", help="default: bc cql bct")
    args = parser.parse_args()
    unknown = sorted(set(args.algos) - {"bc", "cql", "bct"})
    if unknown:
        parser.error(f"unknown workload(s) {unknown}; choose from bc, cql, bct")
    from gendgrl.utils import atomic_write_json

    out = main(args.quick, args.threads, args.precision, tuple(args.algos))
    kind = next((f for f in ("amx", "avx512_bf16", "avx512", "avx2") if out["machine"]["cpu"].get(f)), "cpu")
    name = f"cpu_step_{kind}" + ("" if args.precision == "auto" else f"_{args.precision.split('-')[0]}")
    atomic_write_json(RESULTS / f"{name}{'_quick' if args.quick else ''}.json", out)
