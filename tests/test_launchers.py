"""The submitit launchers: jobs resume with ckpt_path=last, submitit's signal checkpoints the run and requeues
the job, and a requeued job continues in the same run folder (a real submitit_local job)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from tiny_runs import TINY

from gendgrl.launchers import DeferredRequeue, StopForRequeue, with_resume

REPO = Path(__file__).resolve().parents[1]


def test_jobs_resume_from_last_and_handle_submitits_signal_unless_told_otherwise():
    assert with_resume(["algo=bc"], "SIGUSR2") == [
        "algo=bc",
        "ckpt_path=last",
        "preemption.signals=[SIGTERM,SIGUSR1,SIGUSR2]",
    ]
    assert with_resume(["ckpt_path=/x.ckpt", "preemption.signals=[]"], "SIGUSR2") == [
        "ckpt_path=/x.ckpt",
        "preemption.signals=[]",
    ]
    assert with_resume([], "SIGUSR1")[-1] == "preemption.signals=[SIGTERM,SIGUSR1]"


@pytest.fixture
def submitit_handler():
    """Stands in for the handler submitit installs for its signal inside a job."""
    calls = []
    signum = signal.SIGUSR2
    previous = signal.signal(signum, lambda s, f: calls.append(s))
    yield calls
    signal.signal(signum, previous)


def test_the_signal_stops_a_run_without_a_handler_then_submitit_requeues(submitit_handler):
    requeue = DeferredRequeue()
    with pytest.raises(StopForRequeue):
        os.kill(os.getpid(), signal.SIGUSR2)
        time.sleep(1)  # the handler runs at the next bytecode
    assert requeue.received and submitit_handler == []  # nothing requeued from inside the handler
    requeue.requeue()
    assert submitit_handler == [signal.SIGUSR2]
    requeue.restore()


def test_a_runs_own_handler_checkpoints_first_and_the_signal_is_only_noted(submitit_handler):
    requeue = DeferredRequeue()
    previous = signal.getsignal(signal.SIGUSR2)
    seen = []

    def runs_handler(signum, frame):  # like gendgrl.callbacks.preemption: act, then chain
        seen.append(signum)
        previous(signum, None)

    signal.signal(signal.SIGUSR2, runs_handler)
    os.kill(os.getpid(), signal.SIGUSR2)
    time.sleep(0.2)
    assert seen == [signal.SIGUSR2] and requeue.received and submitit_handler == []
    requeue.restore()


def _task_pids(marker: str) -> list[int]:
    """Processes started by submitit's local executor for the sweep folder `marker`."""
    pids = []
    for proc in Path("/proc").iterdir():
        try:
            env = (proc / "environ").read_bytes().split(b"\0")
        except (OSError, ValueError):
            continue
        # the controller passes the task its command (with the sweep folder) and rank in the environment
        if any(e.startswith(b"SUBMITIT_LOCAL_GLOBALID=") for e in env) and any(
            e.startswith(b"SUBMITIT_LOCAL_COMMAND=") and marker.encode() in e for e in env
        ):
            pids.append(int(proc.name))
    return pids


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="finds the job's process through /proc")
def test_a_submitit_local_job_requeued_after_the_signal_resumes_in_the_same_run_folder(tmp_path):
    sweep = tmp_path / "sweep"
    overrides = [o for o in TINY if not o.startswith("trainer.max_epochs")]
    command = [
        sys.executable,
        str(REPO / "train.py"),
        "-m",
        "hydra/launcher=slurm_local",
        f"hydra.sweep.dir={sweep}",
        f"paths.data_dir={tmp_path / 'data'}",
        *overrides,
        "trainer.max_epochs=10",
        "~callbacks.early_stopping",
        "logger=none",
        "~callbacks.learning_rate_monitor",
    ]
    process = subprocess.Popen(command, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    run = sweep / "bigfish" / "synthetic" / "bc" / "seed0" / "job0"
    try:
        deadline = time.monotonic() + 240
        while not (run / "checkpoints" / "last.ckpt").exists():  # the job is training
            assert process.poll() is None, process.stdout.read()
            assert time.monotonic() < deadline, "the job did not start training"
            time.sleep(0.2)
        (pid,) = _task_pids(str(sweep))
        os.kill(pid, signal.SIGUSR2)  # what SLURM sends signal_delay_s before the time limit
        output, _ = process.communicate(timeout=240)
    finally:
        process.kill()
    assert process.returncode == 0, output
    logs = "".join(p.read_text() for p in (sweep / ".submitit").rglob("*_log.*"))
    assert "received SIGUSR2" in logs and "saved" in logs  # the run's mid-epoch checkpoint
    assert "Requeued job" in logs  # submitit's protocol: checkpoint() + requeue
    assert f"Restored all states from the checkpoint at {run / 'checkpoints' / 'last.ckpt'}" in logs
    results = json.loads((run / "results.json").read_text())
    assert results["epochs_trained"] == 10
    assert [p.parent for p in sweep.rglob("results.json")] == [run]  # one run folder, resumed in place
