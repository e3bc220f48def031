"""Precision and threads from the hardware, tested with the CPU faked both ways (AVX2 only, and AMX)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
import torch
from tiny_runs import tiny_config

from gendgrl import hardware
from gendgrl.algos.base import keep_scores_fp32
from gendgrl.algos.cql import CQL
from gendgrl.data.transfer import move_batch
from gendgrl.hardware import resolve_run
from gendgrl.train import ConfigError, train

AVX2_EPYC = hardware.CpuInfo("AMD EPYC 7763", "x86_64", "AVX2", True, False, False, False)
AMX_XEON = hardware.CpuInfo("Intel Xeon Platinum 8480", "x86_64", "AVX512", True, True, True, True)
ARM = hardware.CpuInfo("Neoverse-V1", "aarch64", "DEFAULT", False, False, False, False)


def _never_probe() -> float:
    raise AssertionError("x86 CPUs are decided by their flags, without a probe")


@pytest.mark.parametrize(
    ("cpu", "validated", "resolved", "why"),
    [
        (AVX2_EPYC, True, "32-true", "no AMX or AVX512-BF16"),
        (AMX_XEON, True, "bf16-mixed", "has AMX"),
        (AMX_XEON, False, "32-true", "not validated"),
        (AVX2_EPYC, False, "32-true", "not validated"),
    ],
)
def test_auto_precision_on_cpu_follows_the_bf16_units_and_the_validation(cpu, validated, resolved, why):
    choice = hardware.resolve_precision("auto", "cpu", bf16_validated=validated, cpu=cpu, probe=_never_probe)
    assert (choice.requested, choice.resolved) == ("auto", resolved)
    assert why in choice.reason


def test_avx512_bf16_without_amx_counts_as_native_bf16():
    cpu = hardware.CpuInfo("Xeon (Cooper Lake)", "x86_64", "AVX512", True, True, True, False)
    choice = hardware.resolve_precision("auto", "cpu", bf16_validated=True, cpu=cpu, probe=_never_probe)
    assert choice.resolved == "bf16-mixed" and "AVX512-BF16" in choice.reason


@pytest.mark.parametrize(("speedup", "resolved"), [(2.0, "bf16-mixed"), (1.1, "32-true")])
def test_a_cpu_of_unknown_kind_is_decided_by_the_probe(speedup, resolved):
    choice = hardware.resolve_precision("auto", "cpu", bf16_validated=True, cpu=ARM, probe=lambda: speedup)
    assert choice.resolved == resolved and f"{speedup:.2f}x" in choice.reason


@pytest.mark.parametrize(
    ("validated", "has_bf16", "resolved"),
    [(True, True, "bf16-mixed"), (True, False, "16-mixed"), (False, True, "32-true")],
)
def test_auto_precision_on_gpu(validated, has_bf16, resolved):
    choice = hardware.resolve_precision("auto", "gpu", bf16_validated=validated, gpu_bf16=lambda: has_bf16)
    assert choice.resolved == resolved


def test_an_explicit_precision_wins_and_a_bad_one_names_the_choices():
    choice = hardware.resolve_precision("bf16-mixed", "cpu", bf16_validated=False, cpu=AVX2_EPYC)
    assert (choice.resolved, choice.reason) == ("bf16-mixed", "set explicitly")
    assert hardware.resolve_precision(32).resolved == "32-true"  # Lightning's short spelling
    with pytest.raises(hardware.HardwareConfigError, match="'float32'.*32-true"):
        hardware.resolve_precision("float32")


def test_the_probe_measures_a_real_speed_ratio():
    ratio = hardware.probe_bf16_speedup(seconds=0.05, batch=2)
    assert 0.01 < ratio < 100


def test_threads_come_from_the_affinity_mask_capped_by_the_cgroup_quota(tmp_path):
    affinity = len(os.sched_getaffinity(0))
    (tmp_path / "cpu.max").write_text("max 100000\n")
    assert hardware.resolve_threads(None, tmp_path).resolved == affinity
    (tmp_path / "cpu.max").write_text("150000 100000\n")  # 1.5 CPUs
    choice = hardware.resolve_threads(None, tmp_path)
    assert choice.resolved == min(1, affinity) and "quota 1.5" in choice.reason
    (tmp_path / "cpu.max").unlink()  # cgroup v1
    (tmp_path / "cpu").mkdir()
    (tmp_path / "cpu" / "cpu.cfs_quota_us").write_text("50000\n")
    (tmp_path / "cpu" / "cpu.cfs_period_us").write_text("100000\n")
    assert hardware.resolve_threads(None, tmp_path).resolved == 1
    assert hardware.resolve_threads(3, tmp_path).to_dict() == {
        "requested": 3,
        "resolved": 3,
        "reason": "set explicitly",
    }
    with pytest.raises(hardware.HardwareConfigError, match="threads must be >= 1"):
        hardware.resolve_threads(0)


def test_importing_gendgrl_before_torch_makes_openmp_passive_unless_the_user_chose():
    code = (
        "import gendgrl, torch, os; "
        "print(os.environ.get('OMP_WAIT_POLICY'), gendgrl.TORCH_LOADED_BEFORE_GENDGRL)"
    )
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["PASSIVE", "False"]
    env["OMP_WAIT_POLICY"] = "ACTIVE"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["ACTIVE", "False"]


def test_q_values_stay_fp32_under_bf16_autocast():
    torch.manual_seed(0)
    module = CQL(encoder="small", hidden=32)
    frames = torch.randint(0, 256, (4, 64, 64, 3), dtype=torch.uint8)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        assert module.action_scores(module.preprocess(frames)).dtype == torch.bfloat16
        keep_scores_fp32(module, module.num_actions)
        scores = module.action_scores(module.preprocess(frames))
    assert scores.dtype == torch.float32
    assert module.state_dict().keys() == CQL(encoder="small", hidden=32).state_dict().keys()


def test_batches_stay_as_they_are_on_the_cpu():
    batch = {"observations": torch.zeros(2, 64, 64, 3, dtype=torch.uint8), "actions": torch.zeros(2)}
    moved = move_batch(batch, torch.device("cpu"))
    assert moved["observations"] is batch["observations"]


def test_a_training_run_records_the_resolved_precision_and_why(tmp_path, monkeypatch):
    monkeypatch.setattr(hardware, "cpu_info", lambda: AVX2_EPYC)
    results = train(tiny_config(tmp_path))  # BC: bf16_validated, precision auto
    on_disk = json.loads((tmp_path / "run" / "results.json").read_text())
    assert results["precision"]["resolved"] == on_disk["precision"]["resolved"] == "32-true"
    assert on_disk["precision"]["requested"] == "auto"
    assert "AMD EPYC 7763 has no AMX" in on_disk["precision"]["reason"]
    assert on_disk["threads"] == {"requested": 1, "resolved": 1, "reason": "set explicitly"}
    # no GPU here: `trainer.accelerator: auto` resolved to the CPU, recorded beside precision and threads
    assert on_disk["accelerator"]["requested"] == "auto"
    assert on_disk["accelerator"]["resolved"] == results["accelerator"]["resolved"] == "cpu"


def test_the_same_config_resolves_to_bf16_on_an_amx_cpu_and_rejects_a_bad_precision(tmp_path, monkeypatch):
    monkeypatch.setattr(hardware, "cpu_info", lambda: AMX_XEON)
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)  # the CPU decides (GPUs: test_accelerator)
    for name in ("CUDA_VISIBLE_DEVICES", "SLURM_GPUS_ON_NODE", "SLURM_JOB_GPUS"):
        monkeypatch.delenv(name, raising=False)
    _, precision, threads = resolve_run(tiny_config(tmp_path, "threads=null"))
    assert precision.resolved == "bf16-mixed" and threads.requested is None and threads.resolved >= 1
    _, precision, _ = resolve_run(tiny_config(tmp_path, "algo=cql", "algo.bf16_validated=false"))
    assert precision.resolved == "32-true"
    with pytest.raises(ConfigError, match="unknown precision 'bf17'"):
        resolve_run(tiny_config(tmp_path, "algo.precision=bf17"))


_BC_STEPS = """
import sys, torch
from gendgrl import hardware
from gendgrl.algos.bc import BC
if sys.argv[1] == "kept":
    print(hardware.keep_freed_memory(), file=sys.stderr)
torch.set_num_threads(1)
torch.manual_seed(0)
module = BC()
module.setup("fit")
optimizer = module.configure_optimizers()
for step in range(3):  # 128 frames: activations above glibc's default mmap threshold, as in training
    batch = {"observations": torch.randint(0, 256, (128, 64, 64, 3), dtype=torch.uint8),
             "actions": torch.randint(0, 15, (128,))}
    loss = module.compute_loss(batch)["loss"]
    optimizer.zero_grad()
    loss.backward()
    optimizer.step()
    print(repr(loss.item()))
"""


def test_keeping_freed_memory_leaves_the_bc_steps_losses_bit_for_bit_the_same():
    """train.py's CPU allocator setting (process-wide, so each in its own process) changes where a step's
    memory comes from, not what it computes."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("MALLOC_", "GLIBC_TUNABLES"))}

    def losses(allocator: str) -> tuple[list[str], str]:
        done = subprocess.run(
            [sys.executable, "-c", _BC_STEPS, allocator], env=env, capture_output=True, text=True, check=True
        )
        return done.stdout.split(), done.stderr

    kept, said = losses("kept")
    assert kept == losses("glibc")[0] and len(kept) == 3
    if sys.platform == "linux":
        assert "glibc malloc keeps freed memory" in said


@pytest.mark.skipif(sys.platform != "linux", reason="glibc's malloc")
def test_a_users_own_malloc_tuning_is_left_alone(monkeypatch):
    monkeypatch.setenv("GLIBC_TUNABLES", "glibc.malloc.mmap_threshold=65536")
    assert hardware.keep_freed_memory() == "malloc left as it is (tuned through the environment)"
