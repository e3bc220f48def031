"""Preemption and exact resume: a signal mid-epoch saves a checkpoint and stops non-zero; the resumed run
ends with the same weights, bit for bit, as an uninterrupted one."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import lightning as L
import numpy as np
import pytest
import torch
from tiny_runs import TINY, tiny_config

import gendgrl.train as train_mod
from gendgrl.callbacks.preemption import ExactResume, Preempted, parse_signals
from gendgrl.train import train

REPO = Path(__file__).resolve().parents[1]
# 2 epochs of 3 batches (the synthetic store holds ~700 transitions); no final evaluation to speak of
RUN = (
    "trainer.max_epochs=2",
    "dataset.steps_per_epoch=null",
    "algo.batch_size=256",
    "final_eval.splits=[val]",
)


class Noise(L.Callback):
    """Draws from the global torch RNG every step and folds it into the weights, so an exact resume
    needs the RNG states restored, not only the weights and the data order."""

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        with torch.no_grad():
            first = next(pl_module.parameters())
            first.add_(torch.randn_like(first) * 1e-4)


class SignalAtBatch(L.Callback):
    """Sends `signum` to this process at the start of the `batch`-th training batch (a scheduler's notice)."""

    def __init__(self, batch: int, signum: int):
        self.batch, self.signum, self.seen = batch, signum, 0

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx):
        if self.seen == self.batch:
            os.kill(os.getpid(), self.signum)
        self.seen += 1


def _train_with(monkeypatch, cfg, *extra_callbacks):
    real = train_mod.instantiate

    def instantiate(config, *args, **kwargs):
        obj = real(config, *args, **kwargs)
        if isinstance(obj, L.Trainer):
            obj.callbacks[:0] = list(extra_callbacks)
        return obj

    monkeypatch.setattr(train_mod, "instantiate", instantiate)
    try:
        return train(cfg)
    finally:
        monkeypatch.setattr(train_mod, "instantiate", real)


def _weights(run: Path) -> dict[str, torch.Tensor]:
    return torch.load(run / "checkpoints" / "last.ckpt", weights_only=False)["state_dict"]


ALGOS = {
    # four optimizers, and target networks updated in the module's own batch-end hook
    "iql": ("algo=iql", "algo.module.encoder=small", "algo.module.hidden=32",
            "algo.module.target_update_freq=2"),
    # dropout: draws from the global torch RNG inside every step
    "dt": ("algo=dt", "dataset.steps_per_epoch=3", "algo.batch_size=8", "algo.module.n_layer=1",
           "algo.module.n_head=2", "algo.module.n_embd=32"),
}  # fmt: skip


@pytest.mark.parametrize("algo", sorted(ALGOS))
def test_sigterm_at_a_random_step_checkpoints_mid_epoch_and_resume_is_bit_identical(
    tmp_path, monkeypatch, algo
):
    run = (*RUN, *ALGOS[algo])
    data = tmp_path / "data"
    _train_with(monkeypatch, tiny_config(tmp_path, *run, run="straight", data_dir=data), Noise())

    batch = int(np.random.default_rng().integers(1, 6))  # any of the 6 batches but the first
    cfg = tiny_config(tmp_path, *run, run="killed", data_dir=data)
    with pytest.raises(Preempted) as stopped:
        _train_with(monkeypatch, cfg, Noise(), SignalAtBatch(batch, signal.SIGTERM))
    assert stopped.value.exit_code == 128 + signal.SIGTERM
    assert "ckpt_path=last" in str(stopped.value) and "SIGTERM" in str(stopped.value)
    killed = tmp_path / "killed"
    assert not (killed / "results.json").exists()
    saved = torch.load(killed / "checkpoints" / "last.ckpt", weights_only=False)
    (position,) = saved["loops"]["fit_loop"]["state_dict"]["combined_loader"]
    assert position["epoch"] * 3 + position["batches_done"] == batch + 1, f"saved after batch {batch}"

    resume = tiny_config(tmp_path, *run, "ckpt_path=last", run="killed", data_dir=data)
    _train_with(monkeypatch, resume, Noise())
    straight, resumed = _weights(tmp_path / "straight"), _weights(killed)
    differ = [k for k in straight if not torch.equal(straight[k], resumed[k])]
    assert not differ, f"killed at batch {batch}: weights differ in {differ[:3]}"
    assert (killed / "results.json").exists()


def test_a_previous_handler_runs_after_the_checkpoint(tmp_path, monkeypatch):
    calls = []

    def launcher_handler(signum, frame):  # e.g. submitit's requeue
        calls.append((signum, (tmp_path / "run" / "checkpoints" / "last.ckpt").exists()))

    previous = signal.signal(signal.SIGUSR1, launcher_handler)
    try:
        cfg = tiny_config(tmp_path, *RUN)
        with pytest.raises(Preempted) as stopped:
            _train_with(monkeypatch, cfg, SignalAtBatch(4, signal.SIGUSR1))
        assert signal.getsignal(signal.SIGUSR1) is launcher_handler, "restored after fit"
    finally:
        signal.signal(signal.SIGUSR1, previous)
    assert calls == [(signal.SIGUSR1, True)]
    assert stopped.value.exit_code == 128 + signal.SIGUSR1


def test_the_signals_are_configurable_and_checked():
    assert parse_signals(["SIGTERM", "usr2"]) == [signal.SIGTERM, signal.SIGUSR2]
    assert parse_signals([]) == []
    with pytest.raises(ValueError, match="SIGFOO"):
        parse_signals(["SIGFOO"])
    with pytest.raises(ValueError, match="SIGKILL"):
        parse_signals(["SIGKILL"])


def test_rng_states_round_trip():
    callback = ExactResume()
    state = callback.state_dict()
    expected = (torch.rand(3), np.random.rand(3))
    torch.rand(5), np.random.rand(5)  # advance both
    callback.load_state_dict(state)
    assert torch.equal(torch.rand(3), expected[0]) and np.array_equal(np.random.rand(3), expected[1])


def test_command_line_run_on_sigterm_exits_143_with_a_resume_command(tmp_path):
    logs = tmp_path / "logs"
    cmd = [sys.executable, str(REPO / "train.py"), *TINY, "trainer.max_epochs=200", "final_eval.splits=[val]"]
    cmd += [
        f"paths.data_dir={tmp_path / 'data'}",
        f"paths.log_dir={logs}",
        "callbacks.online_evaluation.every_n_epochs=1000",
    ]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 300
        while not list(logs.rglob("last.ckpt")):  # training is under way once an epoch was saved
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()[0][-3000:]
            time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        output, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, output[-3000:]
    assert "received SIGTERM" in output and "ckpt_path=last" in output
    assert not list(logs.rglob("results.json"))
