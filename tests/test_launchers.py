"""The submitit launchers: jobs resume with ckpt_path=last, submitit's signal checkpoints the run and requeues
the job, and a requeued job continues in the same run folder (a real submitit_local job)."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hydra.core.utils import JobReturn, JobStatus
from tiny_runs import TINY

from gendgrl.launchers import (
    ClusterLauncher,
    DeferredRequeue,
    Resources,
    StopForRequeue,
    _Submitted,
    cluster_max_array_size,
    describe_plan,
    plan_arrays,
    run_exited,
    with_resume,
)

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


# ----- sweeps of any size: arrays, lanes, the plan ------------------------------------------------------
@pytest.mark.parametrize(
    "jobs, max_array_size, parallelism",
    [(5, 2, 2), (768, 1001, 64), (41_472, 1001, 64), (10, 4, 100), (7, 1, 3), (1, 1001, 256)],
)
def test_arrays_never_exceed_max_array_size_and_share_the_parallelism(jobs, max_array_size, parallelism):
    arrays = plan_arrays(jobs, max_array_size, parallelism)
    fewest = -(-jobs // max_array_size)
    assert fewest <= len(arrays) <= fewest + min(fewest, parallelism)  # at most one more per lane
    assert all(0 < a.size <= max_array_size for a in arrays)
    assert [a.start for a in arrays] == [0] + [a.stop for a in arrays[:-1]] and arrays[-1].stop == jobs
    lanes = {}  # first array of a lane -> the jobs of the lane
    for i, a in enumerate(arrays):
        first = i
        while arrays[first].after is not None:  # an array waits for the one before it in its lane
            assert arrays[first].after < first and arrays[arrays[first].after].parallelism == a.parallelism
            first = arrays[first].after
        lanes[first] = lanes.get(first, 0) + a.size
    # what can run at once (one array per lane) stays within the parallelism
    assert sum(arrays[f].parallelism for f in lanes) <= parallelism and all(
        a.parallelism >= 1 for a in arrays
    )
    rounds = [-(-jobs_in_lane // arrays[f].parallelism) for f, jobs_in_lane in lanes.items()]
    assert max(rounds) - min(rounds) <= 1  # the lanes take about as long


def test_the_paper_grid_of_41472_runs_runs_64_at_once_in_42_lanes_that_end_together():
    arrays = plan_arrays(41_472, 1001, 64)
    assert len(arrays) == 64 and {a.size for a in arrays} == {648}  # 648 rounds of 64 jobs
    first = [a for a in arrays if a.after is None]
    assert len(first) == 42 and sum(a.parallelism for a in first) == 64
    assert all(a.parallelism == 2 for a in arrays if a.after is not None)  # a lane of 2 has 2 arrays


def test_the_plan_says_jobs_arrays_gpus_and_gpu_hours_at_most():
    res = Resources(
        runs_per_job=3,
        gpus_per_job=1,
        timeout_min=240,
        max_num_timeout=20,
        parallelism=64,
        max_array_size=1001,
        max_array_size_source="from scontrol show config",
    )
    text = describe_plan([480], res)
    assert (
        "480 runs, 3 per job (runs_per_gpu x GPUs per job) -> 160 jobs in 1 array (MaxArraySize 1001" in text
    )
    assert (
        "GPUs: 1 per job, at most 64 in use at once; GPU-hours: at most 640.0 (160 jobs x 1 GPU x 4 h" in text
    )
    batched = describe_plan([7, 3], Resources(1, 0, 30, 0, 2, 2, "hydra.launcher.max_array_size"))
    assert "10 runs, 1 per job -> 10 jobs in 6 arrays (MaxArraySize 2" in batched
    assert "in 2 batches of at most 7 runs (hydra.sweeper.max_batch_size)" in batched
    assert "GPUs: none" in batched and "job-hours: at most 5.0" in batched


def _fake_slurm_commands(folder: Path, max_array_size: int) -> dict:
    """scontrol that reports `max_array_size`, sbatch that leaves a mark: on PATH first."""
    (folder / "scontrol").write_text(f"#!/bin/sh\necho 'MaxArraySize            = {max_array_size}'\n")
    (folder / "sbatch").write_text(f"#!/bin/sh\ntouch {folder / 'sbatch_was_called'}\nexit 1\n")
    for tool in ("scontrol", "sbatch"):
        (folder / tool).chmod(0o755)
    return {**os.environ, "PATH": f"{folder}{os.pathsep}{os.environ['PATH']}"}


def test_max_array_size_is_read_from_scontrol(tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", _fake_slurm_commands(tmp_path, 77)["PATH"])
    assert cluster_max_array_size() == 77


def test_a_dry_run_prints_the_whole_sweeps_plan_and_submits_nothing(tmp_path):
    sweep = tmp_path / "sweep"
    done = _dry_run(
        tmp_path,
        "hydra.launcher.runs_per_gpu=3",
        "hydra.sweeper.max_batch_size=7",
        "~hydra.callbacks.prepare_stores",  # a dry run needs no data
        "dataset=synthetic",
        "seed=range(0,10)",
        max_array_size=2,
    )
    output = done.stdout + done.stderr
    assert done.returncode == 0, output
    # batches of 7 and 3 runs -> 3 + 1 jobs of 3 runs; arrays of at most 2 jobs: 2 + 1
    assert "10 runs, 3 per job (runs_per_gpu x GPUs per job) -> 4 jobs in 3 arrays (MaxArraySize 2" in output
    assert "in 2 batches of at most 7 runs" in output and "GPU-hours: at most 16.0" in output
    assert "dry run (hydra.launcher.dry_run=true): nothing submitted" in output
    assert not (tmp_path / "sbatch_was_called").exists() and not (sweep / ".submitit").exists()


def _dry_run(tmp_path: Path, *overrides: str, max_array_size: int = 1001) -> subprocess.CompletedProcess:
    command = [
        sys.executable,
        str(REPO / "train.py"),
        "-m",
        "hydra/launcher=slurm",
        "hydra.launcher.dry_run=true",
    ]
    command += [f"hydra.sweep.dir={tmp_path / 'sweep'}", *overrides]
    env = _fake_slurm_commands(tmp_path, max_array_size)
    return subprocess.run(command, cwd=REPO, env=env, capture_output=True, text=True, timeout=300)


def test_a_dry_run_of_the_largest_grid_validates_each_swept_value_once_and_estimates_its_gpu_hours(tmp_path):
    gpu = tmp_path / "gpu.json"  # bench_gpu's result: 10,000 samples/s for every algorithm
    rates = {a: {"samples_per_s": 10_000.0} for a in ("bc", "bct", "dt", "bcq", "cql", "iql")}
    gpu.write_text(json.dumps({"device": "NVIDIA H100 80GB HBM3", "machine": {"gpu": {}}, "algos": rates}))
    done = _dry_run(tmp_path, "experiment=expert_1m", f"hydra.launcher.gpu_benchmark={gpu}")
    output = done.stdout + done.stderr
    assert done.returncode == 0, output
    assert "480 runs, 1 per job -> 480 jobs in 1 array (MaxArraySize 1001" in output
    # 6 algorithms x 16 games x 5 seeds: the 16 games need 16 jobs, which also hold every algorithm and seed
    assert "dry run: 16 configs composed and validated, every swept value in one of them" in output
    assert "GPU-hours: at most 1,920.0 (480 jobs x 1 GPU x 4 h time limit" in output
    # 80 runs per algorithm x 1M transitions x max_epochs (cql 1000, bcq 500, bc 100, iql 100, bct 50, dt 50)
    # / 10,000 samples/s: cql 2,222 h ... 4,000 h in all
    assert (
        "GPU-hours: about 4,000 estimated (cql 2,222, bcq 1,111, bc 222, iql 222, bct 111, dt 111)" in output
    )
    assert "on NVIDIA H100 80GB HBM3 (gpu.json)" in output


def test_a_dry_run_stops_at_a_bad_swept_value_and_without_a_gpu_measurement_says_so(tmp_path):
    done = _dry_run(tmp_path, "dataset=synthetic", "env.game=bigfish,notagame", "seed=0,1")
    output = done.stdout + done.stderr
    assert done.returncode == 2, output
    # the value table checks every swept value before any job is composed: one line naming the value
    assert "env.game='notagame': must be one of bigfish," in output
    assert "Traceback" not in output
    ok = _dry_run(
        tmp_path, "dataset=synthetic", "seed=0,1", f"hydra.launcher.gpu_benchmark={tmp_path}/none.json"
    )
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert f"GPU-hours estimate: lacks a GPU measurement: {tmp_path}/none.json does not exist" in ok.stdout


def test_a_job_that_died_fails_its_own_runs_and_the_others_are_still_awaited():
    class Job:
        def __init__(self, out):
            self.out = out

        def results(self):
            if isinstance(self.out, Exception):
                raise self.out
            return [self.out]

    def ok(idx):
        ret = JobReturn(overrides=[f"seed={idx}"], status=JobStatus.COMPLETED)
        ret.return_value = float(idx)
        return ret

    jobs = [Job(ok(0)), Job(RuntimeError("killed: out of memory")), Job([ok(3), ok(4)])]
    submitted = [_Submitted("7", jobs, [[0], [1, 2], [3, 4]])]
    overrides = {i: [f"seed={i}", "algo=bc"] for i in range(5)}
    results = ClusterLauncher._collect(None, submitted, overrides)
    assert [r.status for r in results] == [JobStatus.COMPLETED, JobStatus.FAILED, JobStatus.FAILED] + [
        JobStatus.COMPLETED
    ] * 2
    assert results[4].return_value == 4.0
    with pytest.raises(RuntimeError, match="out of memory"):
        _ = results[2].return_value


def test_a_run_that_exits_names_its_reason():
    try:
        try:
            raise ValueError("algo.module.lr=-1: the learning rate must be in (0, 1]")
        except ValueError:
            raise SystemExit(2) from None
    except SystemExit as exc:
        assert "exited with code 2: ValueError: algo.module.lr=-1" in str(run_exited(3, exc))


@pytest.mark.slow
def test_packed_runs_in_one_local_job_a_failing_one_leaves_the_other_finished(tmp_path):
    sweep = tmp_path / "sweep"
    overrides = [o for o in TINY if not o.startswith("trainer.max_epochs")]
    command = [
        sys.executable,
        str(REPO / "train.py"),
        "-m",
        "hydra/launcher=slurm_local",
        "hydra.launcher.runs_per_gpu=2",
        f"hydra.sweep.dir={sweep}",
        f"paths.data_dir={tmp_path / 'data'}",
        *overrides,
        "trainer.max_epochs=1",
        "logger=none",
        "~callbacks.learning_rate_monitor",
        "final_eval.splits=[train],[nosuch]",  # the second run fails at its start
    ]
    done = subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=300)
    output = done.stdout + done.stderr
    assert done.returncode != 0 and "1 of 2 runs failed" in output, output
    failed = r"#1 final_eval\.splits=\[nosuch\]: .*final_eval\.splits has 'nosuch'"
    assert re.search(failed, output, re.IGNORECASE), output
    (result,) = sweep.rglob("results.json")
    assert result.parent.name == "job0" and json.loads(result.read_text())["epochs_trained"] == 1
    logs = sorted(p.name for p in (sweep / ".submitit").rglob("*_run*_log.out"))
    assert len(logs) == 2  # one log per packed run
