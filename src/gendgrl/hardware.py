"""What this machine does well, decided once at start-up: the accelerator, the training precision and the
torch thread count. Start-up step 2 of a training run (gendgrl.train) is :func:`resolve_run`: all three from
the config, checked, with no file touched and nothing logged yet (the run folder is claimed after it).

    accelerator = resolve_accelerator("auto")  # "gpu" where torch sees one, else "cpu" (NoGpuError: asked
                                               # for a GPU, by the config or the scheduler, and none seen)
    precision = resolve_precision("auto", accelerator=accelerator.resolved, bf16_validated=True)
    precision.resolved, precision.reason     # "32-true", "CPU ... has no AMX or AVX512-BF16: ..."
    threads = resolve_threads(None)           # from the CPU affinity and the cgroup quota

bf16 autocast is 3-4x faster than fp32 on a CPU with AMX and ~10x *slower* on one with AVX2 only, where it is
emulated (`benchmarks/bench_precision.py` measures both); so no precision is right
for every machine. `machine_description()` is what every benchmark result records, so figures from
different machines are never compared by mistake.
"""

from __future__ import annotations

import functools
import math
import os
import platform
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import NamedTuple

from gendgrl.errors import ConfigError

#: Lightning's precision values accepted by `algo.precision` / `trainer.precision`, plus "auto"
PRECISIONS = ("auto", "32-true", "bf16-mixed", "16-mixed", "64-true", "bf16-true", "16-true")
#: a CPU without native bf16 units takes bf16 only if the probe measures at least this speed-up
BF16_PROBE_MIN_SPEEDUP = 1.3
_X86 = ("x86_64", "amd64", "i386", "i686")


class HardwareConfigError(ValueError):
    pass


# ------------------------------------------------------------------------------------------------ the CPU


@dataclass(frozen=True)
class CpuInfo:
    model: str
    arch: str
    capability: str  # torch's dispatch level: "AVX2", "AVX512", "DEFAULT" (ARM: "NO AVX"...)
    avx2: bool
    avx512: bool
    avx512_bf16: bool
    amx: bool

    @property
    def native_bf16(self) -> bool:
        """bf16 matmul/conv units (oneDNN's fast bf16 kernels need AMX or AVX512-BF16)."""
        return self.amx or self.avx512_bf16

    def summary(self) -> str:
        named = (("AVX2", self.avx2), ("AVX-512", self.avx512), ("AVX512-BF16", self.avx512_bf16))
        flags = [name for name, on in (*named, ("AMX", self.amx)) if on]
        return f"{self.model} ({self.arch}; {', '.join(flags) or 'no AVX2/AVX-512/AMX'})"


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(("model name", "Model", "Hardware")):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


@functools.cache
def cpu_info() -> CpuInfo:
    import torch

    def flag(name: str) -> bool:
        fn = getattr(torch.cpu, name, None)
        return bool(fn()) if fn is not None else False

    return CpuInfo(
        model=_cpu_model(),
        arch=platform.machine().lower(),
        capability=torch.backends.cpu.get_cpu_capability(),
        avx2=flag("_is_avx2_supported"),
        avx512=flag("_is_avx512_supported"),
        avx512_bf16=flag("_is_avx512_bf16_supported"),
        amx=flag("_is_amx_tile_supported"),
    )


# ------------------------------------------------------------------------------------------------ the GPU

#: `trainer.accelerator` (train.py) and `device` (PPO, collection); "cuda" is Lightning's other name for "gpu"
ACCELERATORS = ("auto", "cpu", "gpu", "cuda")
#: what SLURM sets in a job given GPUs (--gpus*, --gres=gpu): counts, or lists of GPU indices
_SLURM_GPU_COUNTS = ("SLURM_GPUS", "SLURM_GPUS_ON_NODE", "SLURM_GPUS_PER_NODE", "SLURM_GPUS_PER_TASK")
_SLURM_GPU_LISTS = ("SLURM_JOB_GPUS", "SLURM_STEP_GPUS")
#: CUDA_VISIBLE_DEVICES values that hide every GPU ("NoDevFiles": SLURM's value when a gres has no devices)
_HIDDEN = ("", "-1", "NoDevFiles")


class NoGpuError(HardwareConfigError):
    """A GPU was asked for (explicitly or by the scheduler) but torch sees none."""


@dataclass(frozen=True)
class AcceleratorChoice:
    requested: str
    resolved: str  # Lightning's accelerator: "gpu" or "cpu"
    reason: str

    @property
    def device(self):
        import torch

        return torch.device("cuda" if self.resolved == "gpu" else "cpu")

    @property
    def pin_memory(self) -> bool:
        """Batches go to a GPU through pinned host memory (non-blocking copies, gendgrl.data.transfer)."""
        return self.resolved == "gpu"

    def to_dict(self) -> dict[str, str]:
        return asdict(self)


def check_accelerator(value: str) -> str:
    value = str(value).lower()
    if value not in ACCELERATORS:
        raise HardwareConfigError(
            f"unknown accelerator {value!r}; choose one of auto (a GPU where torch sees one, else the CPU), "
            "cpu, gpu"
        )
    return value


def _gpu_count(value: str) -> int:
    """GPUs in a SLURM count such as "2", "a100:2" or "gpu:a100:2,gpu:v100:1" (unparsable: 1)."""
    total = 0
    for part in value.split(","):
        count = part.rsplit(":", 1)[-1].strip()
        total += int(count) if count.isdigit() else 1
    return total


def gpu_request(environ: Mapping[str, str] | None = None) -> str | None:
    """The variable that says this job was given GPUs (`SLURM_GPUS_ON_NODE=1`, `CUDA_VISIBLE_DEVICES=0`),
    or None: a job that asked the scheduler for GPUs must not quietly train on the CPU."""
    env = os.environ if environ is None else environ
    for name in _SLURM_GPU_COUNTS:
        if env.get(name, "").strip() and _gpu_count(env[name]) > 0:
            return f"{name}={env[name]}"
    for name in (*_SLURM_GPU_LISTS, "CUDA_VISIBLE_DEVICES"):
        if env.get(name, "").strip() not in _HIDDEN:
            return f"{name}={env[name]}"
    return None


def cuda_wheel_command() -> str:
    """The install line of a CUDA build of the torch version installed here (README, "GPU machines")."""
    import torch

    version = torch.__version__.split("+")[0]
    return f"pip install torch=={version} --index-url https://download.pytorch.org/whl/cu130"


def why_no_gpu(environ: Mapping[str, str] | None = None) -> str:
    """The likely reason torch sees no GPU: a CPU-only wheel, CUDA_VISIBLE_DEVICES, or the driver."""
    import torch

    env = os.environ if environ is None else environ
    if torch.version.cuda is None and not getattr(torch.version, "hip", None):
        return (
            f"this torch ({torch.__version__}) is a CPU-only build (torch.version.cuda is None); "
            f"install a CUDA build: {cuda_wheel_command()}"
        )
    hidden = env.get("CUDA_VISIBLE_DEVICES")
    if hidden is not None and hidden.strip() in _HIDDEN:
        return f"CUDA_VISIBLE_DEVICES={hidden!r} hides every GPU from this process"
    return (
        f"torch {torch.__version__} is built for CUDA {torch.version.cuda or torch.version.hip} but finds no "
        "usable GPU: the NVIDIA driver is missing or older than that CUDA needs (check nvidia-smi), or this "
        "node has none"
    )


def gpu_summary() -> str:
    """ "1 CUDA device: NVIDIA H100 80GB HBM3 (compute capability 9.0)" """
    import torch

    n = torch.cuda.device_count()
    try:
        name = torch.cuda.get_device_name(0)
    except (RuntimeError, AssertionError, AttributeError):  # a partly faked or broken CUDA
        name = "GPU 0"
    major, minor = torch.cuda.get_device_capability(0)
    return f"{n} CUDA device{'s' if n != 1 else ''}: {name} (compute capability {major}.{minor})"


def gpu_native_bf16() -> bool:
    """bf16 tensor cores (compute capability >= 8.0, Ampere on; ROCm: torch's answer). Not
    `torch.cuda.is_bf16_supported()` alone: by default it also says yes on older GPUs, where bf16 runs
    emulated and slower than fp32."""
    import torch

    if getattr(torch.version, "hip", None):
        return bool(torch.cuda.is_bf16_supported())
    return tuple(torch.cuda.get_device_capability(0)) >= (8, 0) and bool(
        torch.cuda.is_bf16_supported(including_emulation=False)
    )


def resolve_accelerator(
    requested: str = "auto", setting: str = "trainer.accelerator", environ: Mapping[str, str] | None = None
) -> AcceleratorChoice:
    """`auto` -> a GPU where torch sees one (torch.cuda.is_available()), else the CPU; an explicit value wins.

    Fails with one line (NoGpuError) when a GPU is asked for but torch sees none: `gpu` set explicitly, or
    `auto` in a job the scheduler gave GPUs (`gpu_request`), which would otherwise train on the CPU
    unnoticed. `setting` names the config key in the messages."""
    import torch

    requested = check_accelerator(requested)
    visible = torch.cuda.is_available()
    if requested == "cpu":
        unused = " (the GPU torch sees stays unused)" if visible else ""
        return AcceleratorChoice(requested, "cpu", f"set explicitly{unused}")
    if visible:
        how = "set explicitly" if requested != "auto" else "torch sees a GPU"
        return AcceleratorChoice(requested, "gpu", f"{how}: {gpu_summary()}")
    asked = f"{setting}={requested}" if requested != "auto" else gpu_request(environ)
    if asked:
        raise NoGpuError(
            f"a GPU was asked for ({asked}) but torch sees none: {why_no_gpu(environ)}; "
            f"or pass {setting}=cpu to run on the CPU"
        )
    return AcceleratorChoice(requested, "cpu", "torch sees no GPU (torch.cuda.is_available() is False)")


# ------------------------------------------------------------------------------------------------ precision


@dataclass(frozen=True)
class PrecisionChoice:
    requested: str
    resolved: str
    reason: str

    def to_dict(self) -> dict[str, str]:
        return asdict(self)


#: Lightning's short spellings
_ALIASES = {"32": "32-true", "16": "16-mixed", "bf16": "bf16-mixed", "64": "64-true", "fp32": "32-true"}


def check_precision(value: str) -> str:
    value = _ALIASES.get(str(value), str(value))
    if value not in PRECISIONS:
        raise HardwareConfigError(
            f"unknown precision {value!r}; choose one of {', '.join(PRECISIONS)} (auto = from the hardware)"
        )
    return value


def _uses_cuda(accelerator: str) -> bool:
    if accelerator in ("gpu", "cuda"):
        return True
    if accelerator == "auto":
        import torch

        return torch.cuda.is_available()
    return False


def resolve_precision(
    requested: str,
    accelerator: str = "cpu",
    bf16_validated: bool = False,
    cpu: CpuInfo | None = None,
    probe: Callable[[], float] | None = None,
    gpu_bf16: Callable[[], bool] | None = None,
) -> PrecisionChoice:
    """`auto` -> the fastest precision this device runs well and the algorithm is validated in.

    GPU: bf16-mixed where the device has bf16 units and the algorithm is validated in bf16 (else 16-mixed,
    fp16 autocast with a loss scaler, for a validated algorithm; else 32-true). CPU: bf16-mixed only for a
    validated algorithm on a CPU with native bf16 (AMX or AVX512-BF16); on x86 without them bf16 is emulated
    (10x slower), so 32-true; on other CPUs (ARM) a ~1 s `probe` of the train step decides. `cpu`, `probe` and
    `gpu_bf16` are injectable so both kinds of machine can be tested anywhere.
    """
    requested = check_precision(requested)
    if requested != "auto":
        return PrecisionChoice(requested, requested, "set explicitly")
    if _uses_cuda(accelerator):
        if not bf16_validated:
            return PrecisionChoice(requested, "32-true", "GPU; the algorithm is not validated in bf16")
        if (gpu_bf16 or gpu_native_bf16)():
            return PrecisionChoice(
                requested, "bf16-mixed", "GPU with bf16 units; the algorithm is validated in bf16"
            )
        return PrecisionChoice(
            requested,
            "16-mixed",
            "GPU without bf16 units (compute capability < 8.0, bf16 would be emulated): fp16 autocast "
            "with a loss scaler",
        )
    if accelerator not in ("cpu", "auto"):
        return PrecisionChoice(requested, "32-true", f"accelerator {accelerator!r}: bf16 not measured there")
    cpu = cpu or cpu_info()
    if not bf16_validated:
        return PrecisionChoice(
            requested, "32-true", "the algorithm is not validated in bf16 (bf16_validated)"
        )
    if cpu.native_bf16:
        units = "AMX" if cpu.amx else "AVX512-BF16"
        return PrecisionChoice(requested, "bf16-mixed", f"CPU {cpu.model} has {units}: native bf16 is faster")
    if cpu.arch in _X86:
        return PrecisionChoice(
            requested,
            "32-true",
            f"CPU {cpu.model} has no AMX or AVX512-BF16 ({cpu.capability}): "
            "bf16 would be emulated, ~10x slower",
        )
    speedup = (probe or _probe_once)()
    resolved = "bf16-mixed" if speedup >= BF16_PROBE_MIN_SPEEDUP else "32-true"
    return PrecisionChoice(
        requested,
        resolved,
        f"CPU {cpu.model}: a train-step probe measured bf16 at {speedup:.2f}x fp32 "
        f"(bf16 needs >= {BF16_PROBE_MIN_SPEEDUP}x)",
    )


def probe_bf16_speedup(seconds: float = 0.5, batch: int = 32) -> float:
    """bf16-autocast / fp32 speed of an IMPALA-encoder train step (forward, backward, SGD), ~2 x `seconds`."""
    import torch

    from gendgrl.models.impala import ImpalaEncoder

    def rate(bf16: bool) -> float:
        torch.manual_seed(0)
        net = ImpalaEncoder().to(memory_format=torch.channels_last)
        opt = torch.optim.SGD(net.parameters(), lr=1e-3)
        x = torch.rand(batch, 3, 64, 64).contiguous(memory_format=torch.channels_last)
        steps, start = 0, None
        while start is None or time.perf_counter() - start < seconds:
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                loss = net(x).float().square().mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            if start is None:  # the first step warms up (allocations, kernel selection)
                start = time.perf_counter()
            else:
                steps += 1
        return steps / (time.perf_counter() - start)

    return rate(True) / max(rate(False), 1e-9)


_probe_once = functools.cache(probe_bf16_speedup)  # one probe per process, however often `auto` is resolved


def cpu_bf16_is_fast() -> bool:
    """Whether `auto` gives bf16 to a bf16-validated model on this CPU (PPO rollouts, collection)."""
    return resolve_precision("auto", "cpu", bf16_validated=True).resolved.startswith("bf16")


def bf16_is_fast(device_type: str) -> bool:
    """Whether `auto` gives bf16 autocast to PPO and collection on this device ("cpu" or "cuda")."""
    return gpu_native_bf16() if device_type == "cuda" else cpu_bf16_is_fast()


# ------------------------------------------------------------------------------------------------ threads


@dataclass(frozen=True)
class ThreadChoice:
    requested: int | None
    resolved: int
    reason: str

    def to_dict(self) -> dict:
        return asdict(self)


def _cgroup_cpu_limit(root: Path = Path("/sys/fs/cgroup")) -> float | None:
    """CPUs allowed by the cgroup quota (v2 cpu.max or v1 cfs_quota_us / cfs_period_us); None = no quota."""
    try:
        quota, period = (root / "cpu.max").read_text().split()[:2]
        return None if quota == "max" else int(quota) / int(period)
    except (OSError, ValueError):
        pass
    try:
        quota = int((root / "cpu" / "cpu.cfs_quota_us").read_text())
        period = int((root / "cpu" / "cpu.cfs_period_us").read_text())
        return None if quota <= 0 else quota / period
    except (OSError, ValueError):
        return None


def available_cpus(cgroup_root: Path = Path("/sys/fs/cgroup")) -> tuple[int, str]:
    """(CPUs this process may use, how that was found): its affinity mask, capped by a cgroup quota."""
    affinity = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    quota = _cgroup_cpu_limit(cgroup_root)
    if quota is not None and quota < affinity:
        n = max(1, math.floor(quota))
        return n, f"cgroup CPU quota {quota:g} of {affinity} CPUs in the affinity mask"
    return affinity, f"{affinity} CPUs in the process's affinity mask" + (
        "" if quota is None else f" (quota {quota:g})"
    )


def resolve_threads(requested: int | None, cgroup_root: Path = Path("/sys/fs/cgroup")) -> ThreadChoice:
    """Torch intra-op threads: an explicit value, else one per CPU this process may really use (torch's own
    default counts the host's cores, so a container with a 2-CPU quota on a 64-core node got 64 threads)."""
    if requested is not None:
        if int(requested) < 1:
            raise HardwareConfigError(f"threads must be >= 1 or null (from the hardware), got {requested}")
        return ThreadChoice(int(requested), int(requested), "set explicitly")
    n, why = available_cpus(cgroup_root)
    return ThreadChoice(None, n, why)


def omp_wait_policy() -> str:
    """OpenMP's wait policy in effect (gendgrl sets PASSIVE before torch loads, unless the user chose one)."""
    import gendgrl

    policy = os.environ.get("OMP_WAIT_POLICY", "libgomp default (spin, then sleep)")
    if gendgrl.TORCH_LOADED_BEFORE_GENDGRL:
        return f"{policy} (torch was loaded before gendgrl: gendgrl's PASSIVE default not applied)"
    return policy


def apply_threads(choice: ThreadChoice) -> None:
    import torch

    torch.set_num_threads(choice.resolved)


#: glibc's mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD, _M_MMAP_MAX = -1, -4
#: a user's own glibc malloc tuning (its environment variables) wins over keep_freed_memory
_MALLOC_ENV = ("MALLOC_MMAP_MAX_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_", "GLIBC_TUNABLES")


def keep_freed_memory() -> str:
    """Let glibc's malloc reuse the memory a CPU train step frees instead of handing it back to the kernel.

    By default glibc serves every block above its mmap threshold (at most 32 MB) with a fresh mmap and unmaps
    it on free, and trims the heap's top: a batch-256 IMPALA step allocates ~300 MB of activations and
    gradients (up to 67 MB each), so every step faulted in ~70,000 fresh zeroed pages (most of the time of
    ReLU, add and max-pool backward's zero fill). With mmap off and trimming at 1 GiB, the pages stay mapped
    and are reused: the same computation, the same losses, 1.2-1.8x less CPU time per BC step on a 2-core
    EPYC (benchmarks/bench_step_flops.py). The process keeps its peak heap until it exits. Returns what was
    done, for the log; nothing on other C libraries or when the user tunes malloc through its environment."""
    import ctypes

    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return "malloc left as it is (not glibc)"
    if any(name in os.environ for name in _MALLOC_ENV):
        return "malloc left as it is (tuned through the environment)"
    libc = ctypes.CDLL(None)
    if libc.mallopt(_M_MMAP_MAX, 0) != 1 or libc.mallopt(_M_TRIM_THRESHOLD, 1 << 30) != 1:
        return "malloc left as it is (mallopt refused)"
    return "glibc malloc keeps freed memory (no mmap per block, trim at 1 GiB): no page faults per step"


# ------------------------------------------------------------------------------------------- a training run


class RunHardware(NamedTuple):
    """What a training run runs on: each choice as requested, resolved and why (results.json records it)."""

    accelerator: AcceleratorChoice
    precision: PrecisionChoice
    threads: ThreadChoice

    def record(self) -> dict:
        return {
            "accelerator": self.accelerator.to_dict(),
            "precision": self.precision.to_dict(),
            "threads": self.threads.to_dict(),
            "cpu": cpu_info().summary(),  # every number names its CPU kind and precision
        }

    def describe(self) -> str:
        a, p, t = self
        return (
            f"accelerator {a.resolved} (requested {a.requested}: {a.reason}); "
            f"precision {p.resolved} (requested {p.requested}: {p.reason}); "
            f"torch threads {t.resolved} ({t.reason}); OpenMP wait policy {omp_wait_policy()}"
        )


def resolve_run(cfg) -> RunHardware:
    """Start-up step 2: `trainer.accelerator` (`auto` = a GPU where torch sees one), `trainer.precision`
    (= `algo.precision`; `auto` = from the hardware) and `threads` (null = from the CPU affinity / cgroup
    quota), resolved once. A bad value, or a job given GPUs that sees none, is a ConfigError."""
    try:
        accelerator = resolve_accelerator(str(cfg.trainer.accelerator))
        precision = resolve_precision(
            str(cfg.trainer.precision),
            accelerator=accelerator.resolved,
            bf16_validated=bool(cfg.algo.get("bf16_validated", False)),
        )
        threads = resolve_threads(cfg.get("threads"))
    except NoGpuError as err:
        raise ConfigError(str(err)) from err
    except HardwareConfigError as err:
        keys = "trainer.accelerator, trainer.precision / algo.precision, threads"
        raise ConfigError(f"{err} ({keys})") from err
    return RunHardware(accelerator, precision, threads)


# ------------------------------------------------------------------------------------------------ reports


def machine_description(precision: str | None = None) -> dict:
    """What every benchmark result file records: CPU model and capabilities, torch threads, precision."""
    import torch

    cpu = cpu_info()
    auto = resolve_precision("auto", accelerator="cpu", bf16_validated=True, cpu=cpu)
    return {
        "cpu": {**asdict(cpu), "summary": cpu.summary()},
        "available_cpus": available_cpus()[0],
        "torch_threads": torch.get_num_threads(),
        "omp_wait_policy": omp_wait_policy(),
        "torch": torch.__version__,
        "torch_cuda": torch.version.cuda,  # None: a CPU-only build of torch
        "gpu": gpu_summary() if torch.cuda.is_available() else None,
        # what `precision: auto` gives a bf16-validated algorithm here, and what this benchmark ran in
        "auto_precision": {"resolved": auto.resolved, "reason": auto.reason},
        "precision": precision or auto.resolved,
    }
