"""The accelerator from the hardware: what a GPU machine gets, and a job given GPUs that sees none.

There is no GPU here, so torch's CUDA queries are faked (`fake_gpu`): the accelerator, precision and
pinned-memory choices a GPU machine would make, with the code paths it would run.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from tiny_runs import CONF_DIR, TINY, tiny_config

from gendgrl import hardware
from gendgrl.data.transfer import move_batch
from gendgrl.hardware import resolve_run
from gendgrl.online import ppo
from gendgrl.train import ConfigError, train

ROOT = Path(__file__).resolve().parents[1]
GPU_VARIABLES = (
    "CUDA_VISIBLE_DEVICES",
    "SLURM_GPUS",
    "SLURM_GPUS_ON_NODE",
    "SLURM_GPUS_PER_NODE",
    "SLURM_GPUS_PER_TASK",
    "SLURM_JOB_GPUS",
    "SLURM_STEP_GPUS",
)


@pytest.fixture(autouse=True)
def no_scheduler_gpus(monkeypatch):
    """Every test starts outside a GPU job, whatever the machine running the tests sets."""
    for name in GPU_VARIABLES:
        monkeypatch.delenv(name, raising=False)


def fake_gpu(monkeypatch, capability=(9, 0), name="NVIDIA H100 80GB HBM3", count=1):
    """torch as a CUDA build on a machine with `count` GPUs of `capability` (8.0 on: bf16 units)."""
    monkeypatch.setattr(torch.version, "cuda", "13.0")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: count)
    monkeypatch.setattr(torch.cuda, "get_device_name", lambda device=None: name)
    monkeypatch.setattr(torch.cuda, "get_device_capability", lambda device=None: capability)
    # torch's own answer counts emulation: yes on every GPU unless asked for native support only
    monkeypatch.setattr(
        torch.cuda,
        "is_bf16_supported",
        lambda including_emulation=True: including_emulation or capability[0] >= 8,
    )


def no_gpu(monkeypatch, cuda_build: str | None = None):
    """torch that sees no GPU: a CPU-only wheel (cuda_build None) or a CUDA build without a usable GPU."""
    monkeypatch.setattr(torch.version, "cuda", cuda_build)
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 0)


# ------------------------------------------------------------------------------------------- the rule


def test_a_gpu_machine_trains_on_the_gpu_in_bf16_with_pinned_batches(monkeypatch):
    fake_gpu(monkeypatch)
    choice = hardware.resolve_accelerator("auto")
    assert (choice.requested, choice.resolved, choice.device.type) == ("auto", "gpu", "cuda")
    assert "NVIDIA H100" in choice.reason and "compute capability 9.0" in choice.reason
    assert choice.pin_memory
    validated = hardware.resolve_precision("auto", choice.resolved, bf16_validated=True)
    assert validated.resolved == "bf16-mixed"
    assert hardware.resolve_precision("auto", choice.resolved, bf16_validated=False).resolved == "32-true"


def test_an_older_gpu_whose_bf16_is_emulated_gets_fp16_not_bf16(monkeypatch):
    fake_gpu(monkeypatch, capability=(7, 0), name="Tesla V100-SXM2-32GB")
    assert torch.cuda.is_bf16_supported()  # what torch says by default: emulated bf16 counts
    choice = hardware.resolve_precision("auto", "gpu", bf16_validated=True)
    assert choice.resolved == "16-mixed" and "emulated" in choice.reason
    assert ppo.resolve_precision("auto", "cuda") == "fp32"  # PPO has no loss scaler: fp32 there
    fake_gpu(monkeypatch, capability=(8, 0), name="NVIDIA A100-SXM4-40GB")
    assert ppo.resolve_precision("auto", "cuda") == "bf16"


def test_a_machine_without_a_gpu_trains_on_the_cpu_unpinned(monkeypatch):
    no_gpu(monkeypatch)
    choice = hardware.resolve_accelerator("auto")
    assert (choice.resolved, choice.device.type, choice.pin_memory) == ("cpu", "cpu", False)
    assert "torch sees no GPU" in choice.reason


def test_an_explicit_accelerator_wins(monkeypatch):
    fake_gpu(monkeypatch)
    monkeypatch.setenv("SLURM_GPUS_ON_NODE", "1")
    cpu = hardware.resolve_accelerator("cpu")  # even in a GPU job, on a GPU machine
    assert cpu.resolved == "cpu" and cpu.reason.startswith("set explicitly")
    for name in ("gpu", "cuda"):  # Lightning's two spellings
        assert hardware.resolve_accelerator(name).resolved == "gpu"
    with pytest.raises(hardware.HardwareConfigError, match="unknown accelerator 'tpu'; choose one of auto"):
        hardware.resolve_accelerator("tpu")


def test_gpu_set_explicitly_without_a_gpu_names_the_cpu_only_wheel(monkeypatch):
    no_gpu(monkeypatch)
    with pytest.raises(hardware.NoGpuError) as err:
        hardware.resolve_accelerator("gpu")
    message = str(err.value)
    assert "trainer.accelerator=gpu" in message and "CPU-only build" in message
    assert f"pip install torch=={torch.__version__.split('+')[0]} --index-url" in message
    assert "trainer.accelerator=cpu" in message and "\n" not in message


@pytest.mark.parametrize(
    ("variable", "value"),
    [
        ("SLURM_GPUS_ON_NODE", "1"),
        ("SLURM_GPUS_PER_NODE", "a100:2"),
        ("SLURM_GPUS", "4"),
        ("SLURM_JOB_GPUS", "0"),
        ("CUDA_VISIBLE_DEVICES", "0,1"),
    ],
)
def test_a_job_given_gpus_that_sees_none_fails_instead_of_training_on_the_cpu(monkeypatch, variable, value):
    no_gpu(monkeypatch)
    monkeypatch.setenv(variable, value)
    with pytest.raises(hardware.NoGpuError, match=f"asked for \\({variable}={value}\\).*CPU-only build"):
        hardware.resolve_accelerator("auto")


@pytest.mark.parametrize(
    ("variable", "value"),
    [("CUDA_VISIBLE_DEVICES", ""), ("CUDA_VISIBLE_DEVICES", "-1"), ("SLURM_GPUS_ON_NODE", "0")],
)
def test_settings_that_give_no_gpu_are_not_a_request(monkeypatch, variable, value):
    no_gpu(monkeypatch)
    monkeypatch.setenv(variable, value)
    assert hardware.resolve_accelerator("auto").resolved == "cpu"


def test_the_error_names_cuda_visible_devices_or_the_driver_for_a_cuda_build(monkeypatch):
    no_gpu(monkeypatch, cuda_build="13.0")
    monkeypatch.setenv("SLURM_GPUS_ON_NODE", "1")
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "-1")
    with pytest.raises(hardware.NoGpuError, match="CUDA_VISIBLE_DEVICES='-1' hides every GPU"):
        hardware.resolve_accelerator("auto")
    monkeypatch.delenv("CUDA_VISIBLE_DEVICES")
    with pytest.raises(hardware.NoGpuError, match="built for CUDA 13.0 .*driver.*nvidia-smi"):
        hardware.resolve_accelerator("auto", setting="device")
    with pytest.raises(hardware.NoGpuError, match="pass device=cpu"):
        hardware.resolve_accelerator("auto", setting="device")


def test_batches_for_a_gpu_travel_through_pinned_memory(monkeypatch):
    moves = []

    def pin_memory(self):
        moves.append("pinned")
        return self

    def to(self, device, non_blocking=False):
        moves.append((torch.device(device).type, non_blocking))
        return self

    monkeypatch.setattr(torch.Tensor, "pin_memory", pin_memory)
    monkeypatch.setattr(torch.Tensor, "to", to)
    batch = {"observations": torch.zeros(2, 64, 64, 3, dtype=torch.uint8), "actions": torch.zeros(2)}
    move_batch(batch, torch.device("cuda"))
    assert moves == ["pinned", ("cuda", True)] * 2


# ------------------------------------------------------------------------------------------- entry points


def test_training_resolves_the_gpu_and_trainer_gpu_still_forces_it(tmp_path, monkeypatch):
    fake_gpu(monkeypatch)
    accelerator, precision, _ = resolve_run(tiny_config(tmp_path))  # BC: bf16-validated
    assert (accelerator.resolved, precision.resolved) == ("gpu", "bf16-mixed")
    accelerator, precision, _ = resolve_run(tiny_config(tmp_path, "algo=cql", "trainer=gpu"))
    assert (accelerator.requested, accelerator.resolved, precision.resolved) == ("gpu", "gpu", "32-true")
    accelerator, _, _ = resolve_run(tiny_config(tmp_path, "trainer.accelerator=cpu"))
    assert accelerator.resolved == "cpu"


def test_trainer_gpu_without_a_gpu_stops_before_any_data_is_read(tmp_path, monkeypatch):
    no_gpu(monkeypatch)
    with pytest.raises(ConfigError, match="trainer.accelerator=gpu.*CPU-only build"):
        train(tiny_config(tmp_path, "trainer=gpu"))
    assert not (tmp_path / "data").exists() and not (tmp_path / "run").exists()


def test_the_readme_cluster_command_trains_on_the_gpu_its_jobs_are_given(tmp_path, monkeypatch):
    # one job of `python train.py -m experiment=expert_1m hydra/launcher=slurm hydra.launcher.partition=gpu`
    job = ["experiment=expert_1m", "hydra/launcher=slurm", "hydra.launcher.partition=gpu"]
    job += ["algo=bc", "env.game=miner", "seed=0", f"paths.output_dir={tmp_path / 'run'}"]
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(config_name="train", overrides=job, return_hydra_config=True)
    assert cfg.hydra.launcher.gpus_per_node >= 1 and cfg.trainer.accelerator == "auto"
    monkeypatch.setenv("SLURM_GPUS_ON_NODE", str(cfg.hydra.launcher.gpus_per_node))  # what SLURM sets
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "0")
    fake_gpu(monkeypatch, capability=(8, 0), name="NVIDIA A100-SXM4-80GB")
    accelerator, precision, _ = resolve_run(cfg)
    assert (accelerator.resolved, precision.resolved) == ("gpu", "bf16-mixed")
    assert "NVIDIA A100" in accelerator.reason
    no_gpu(monkeypatch)  # the same job where the cluster's python has the CPU-only wheel
    with pytest.raises(ConfigError, match="SLURM_GPUS_ON_NODE=1.*CPU-only build"):
        resolve_run(cfg)


def test_ppo_and_collection_resolve_their_device_the_same_way(monkeypatch):
    fake_gpu(monkeypatch)
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        ppo_cfg = compose(config_name="ppo")
        collect_cfg = compose(config_name="collect")
    assert ppo_cfg.device == collect_cfg.device == "auto"
    assert ppo.resolve_device(ppo_cfg).device.type == "cuda"
    ppo_cfg.device = "cpu"
    assert ppo.resolve_device(ppo_cfg).device.type == "cpu"
    no_gpu(monkeypatch)
    monkeypatch.setenv("SLURM_JOB_GPUS", "3")
    with pytest.raises(hardware.NoGpuError, match="pass device=cpu"):
        ppo.resolve_device(collect_cfg)


def test_the_command_line_stops_a_gpu_job_without_a_gpu_with_one_line(tmp_path):
    """The real CPU-only torch of this machine, in a job that SLURM gave a GPU: exit 2, one line."""
    if torch.version.cuda is not None:
        pytest.skip("this torch is a CUDA build: the CPU-only-wheel message does not apply")
    env = {k: v for k, v in os.environ.items() if k not in GPU_VARIABLES}
    env["SLURM_GPUS_ON_NODE"] = "1"
    args = [*TINY, f"paths.data_dir={tmp_path / 'data'}", f"hydra.run.dir={tmp_path / 'run'}", "logger=none"]
    out = subprocess.run(
        [sys.executable, str(ROOT / "train.py"), *args],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    text = out.stdout + out.stderr
    assert out.returncode == 2, text
    errors = [line for line in text.splitlines() if "asked for (SLURM_GPUS_ON_NODE=1)" in line]
    assert len(errors) == 1 and "CPU-only build" in errors[0] and "Traceback" not in text
    assert not (tmp_path / "data").exists()
