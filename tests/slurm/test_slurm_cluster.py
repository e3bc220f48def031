"""`hydra/launcher=slurm` against a real one-node SLURM cluster (conftest.py: MaxArraySize=2, 8 CPUs, no
accounting): a sweep larger than MaxArraySize, a job that hits its time limit twice, `scontrol requeue` of a
running job, and a packed job with one failing run.

The four sweeps are submitted together when the module starts and run side by side (SLURM checks time limits
on a ~30-60 s timer, so the time-limit jobs take minutes); each test waits for its own. The tiny runs behave
like long ones until their job has been requeued (slurm_jobs.HoldUntilRequeued)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from tiny_runs import TINY

REPO = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
pytestmark = [pytest.mark.slurm, pytest.mark.slow]
WAIT_S = 480  # for any one sweep; they run at the same time, the slowest takes about 3-4 minutes

RUN = [o for o in TINY if not o.startswith(("trainer.max_epochs", "dataset.steps_per_epoch"))] + [
    "logger=none",
    "~callbacks.learning_rate_monitor",
    "~callbacks.early_stopping",  # every run trains its max_epochs
]
LAUNCHER = [
    "hydra/launcher=slurm",
    "hydra.launcher.gpus_per_node=null",
    "hydra.launcher.cpus_per_task=1",
    "hydra.launcher.mem_gb=null",
]
# A time limit of 3 min, its signal 90 s before: SLURM's ~30 s timer sends it 60-90 s after the start, once
# the job has started Python (on a loaded machine that takes up to ~45 s; a signal before submitit's handler
# is installed would kill the job without a result)
TIME_LIMIT = [
    "hydra.launcher.timeout_min=3",
    "hydra.launcher.signal_delay_s=90",
    "hydra.launcher.max_num_timeout=3",
]


def hold(restarts: int, seconds: float) -> list[str]:
    return [
        "+callbacks.hold._target_=slurm_jobs.HoldUntilRequeued",
        f"+callbacks.hold.restarts={restarts}",
        f"+callbacks.hold.seconds={seconds}",
    ]


class Sweep:
    """`python train.py -m ... hydra/launcher=slurm` running in the background, its output in a file."""

    def __init__(self, root: Path, name: str, env: dict, *overrides: str):
        self.dir, self.output = root / name, root / f"{name}.log"
        command = [
            sys.executable,
            str(REPO / "train.py"),
            "-m",
            *LAUNCHER,
            f"hydra.sweep.dir={self.dir}",
            f"paths.data_dir={root / f'{name}_data'}",  # each sweep writes its own synthetic store
            *RUN,
            *overrides,
        ]
        with open(self.output, "w") as out:
            self.process = subprocess.Popen(command, cwd=REPO, env=env, stdout=out, stderr=subprocess.STDOUT)
        self.env, self.started = env, time.monotonic()

    def wait(self) -> tuple[int, str]:
        try:
            code = self.process.wait(timeout=max(1.0, self.started + WAIT_S - time.monotonic()))
        except subprocess.TimeoutExpired:
            self.process.kill()
            pytest.fail(
                f"the sweep did not finish in {WAIT_S} s:\n{self.text()[-4000:]}\n{self.logs()[-4000:]}"
            )
        print(
            f"\n{self.dir.name}: the launcher ended {time.monotonic() - self.started:.0f} s after it started"
        )
        return code, self.text()

    def text(self) -> str:
        return self.output.read_text()

    def logs(self) -> str:
        """Every job's and packed run's log (submitit appends across requeues)."""
        return "".join(p.read_text() for p in sorted((self.dir / ".submitit").rglob("*_log.*")))

    def arrays(self) -> list[dict]:
        return json.loads((self.dir / "slurm_jobs.json").read_text())["arrays"]

    def job_ids(self) -> list[str]:
        return [j["job"] for a in self.arrays() for j in a["jobs"]]

    def run(self, num: int) -> Path | None:
        """The run folder of Hydra's job `num` (<game>/<dataset>/<algo>/seed<s>/job<num>), once it exists."""
        found = [p for p in self.dir.rglob(f"job{num}") if p.is_dir() and ".submitit" not in p.parts]
        return found[0] if found else None

    def results(self) -> dict[Path, dict]:
        return {p.parent: json.loads(p.read_text()) for p in sorted(self.dir.rglob("results.json"))}

    def scontrol(self, job: str) -> str:
        out = subprocess.run(
            ["scontrol", "-o", "show", "job", job], env=self.env, capture_output=True, text=True
        )
        return out.stdout

    def restarts(self, job: str) -> int:
        return int(re.search(r"\bRestarts=(\d+)", self.scontrol(job)).group(1))


def attempts(run: Path) -> list[tuple[int, int, int]]:
    """(restarts, epoch, step) at each start of training (slurm_jobs.HoldUntilRequeued)."""
    return [tuple(map(int, line.split())) for line in (run / "attempts.txt").read_text().splitlines()]


def resumed(tries: list[tuple[int, int, int]], restarts: int) -> None:
    """The attempts of a run requeued `restarts` times resumed where the previous ones stopped. (An attempt
    stopped before training started, or one that starts after training has ended, leaves no line.)"""
    assert tries[0] == (0, 0, 0) and len(tries) >= 2
    assert [t[0] for t in tries] == sorted({t[0] for t in tries}) and tries[-1][0] <= restarts
    assert [t[2] for t in tries] == sorted(t[2] for t in tries) and tries[-1][2] > 0  # never from scratch


@pytest.fixture(scope="module")
def sweeps(slurm_cluster, tmp_path_factory):
    root = tmp_path_factory.mktemp("sweeps")
    env = {**slurm_cluster, "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])}
    started = {
        # scontrol requeue: held until the job has been requeued once; no time limit within reach
        "requeue": Sweep(
            root, "requeue", env, "trainer.max_epochs=3", "dataset.steps_per_epoch=3", *hold(1, 4),
            "hydra.launcher.timeout_min=10",
        ),
        # 7 runs in Hydra batches of 5 and 2, MaxArraySize 2, array_parallelism 2: the first batch in
        # arrays of 1, 2 (waits for the first) and 2, the second in one array of 2
        "large": Sweep(
            root, "large", env, "seed=range(0,7)", "hydra.sweeper.max_batch_size=5",
            "trainer.max_epochs=1", "dataset.steps_per_epoch=2", "hydra.launcher.array_parallelism=2",
            "hydra.launcher.timeout_min=10",
        ),
        # held (10 s a batch: 200 s of training, more than two attempts get) until requeued twice
        "time_limit": Sweep(
            root, "time_limit", env, "trainer.max_epochs=5", "dataset.steps_per_epoch=4", *hold(2, 10),
            *TIME_LIMIT,
        ),
        # 3 runs in one job, the second selecting levels its store does not have (refused when the run opens
        # the store: a bad value would stop the whole sweep at start-up); one time limit
        "packed": Sweep(
            root, "packed", env, "dataset.selection.levels=null,[100000],null", "trainer.max_epochs=4",
            "dataset.steps_per_epoch=3", *hold(1, 10), *TIME_LIMIT,
            "hydra.launcher.runs_per_gpu=3", "hydra.launcher.cpus_per_task=3",
        ),
    }  # fmt: skip
    yield started
    for sweep in started.values():
        if sweep.process.poll() is None:
            sweep.process.kill()
            sweep.process.wait()


def test_scontrol_requeue_of_a_running_job_resumes_it_in_its_run_folder(sweeps):
    sweep = sweeps["requeue"]
    deadline = time.monotonic() + 240
    while not (sweep.run(0) and (sweep.run(0) / "checkpoints" / "last.ckpt").exists()):  # epoch 1 is done
        assert sweep.process.poll() is None, sweep.text()[-4000:]
        assert time.monotonic() < deadline, f"the job did not start training:\n{sweep.text()[-4000:]}"
        time.sleep(1)
    run, (job,) = sweep.run(0), sweep.job_ids()
    subprocess.run(["scontrol", "requeue", job], env=sweep.env, check=True)  # what a preemption does
    code, output = sweep.wait()
    assert code == 0, output[-4000:]
    logs = sweep.logs()
    assert "received SIGTERM" in logs  # the run saved a mid-epoch checkpoint before SLURM stopped it
    assert f"Restored all states from the checkpoint at {run / 'checkpoints' / 'last.ckpt'}" in logs
    assert sweep.restarts(job) == 1
    (first, second) = attempts(run)
    assert (first[0], second[0]) == (0, 1) and second[2] > first[2] > -1  # resumed, not started again
    assert list(sweep.results()) == [run] and sweep.results()[run]["epochs_trained"] == 3
    print(
        f"\n{time.monotonic() - sweep.started:.0f} s, scontrol requeue: job {job}, restarts 1, "
        f"attempts (restarts, epoch, step) {attempts(run)}"
    )


def test_a_sweep_larger_than_max_array_size_is_split_and_every_run_completes(sweeps):
    sweep = sweeps["large"]
    code, output = sweep.wait()
    assert code == 0, output[-4000:]
    assert "7 runs, 1 per job -> 7 jobs in 4 arrays (MaxArraySize 2, from scontrol show config)" in output
    assert "in 2 batches of at most 5 runs" in output
    arrays = sweep.arrays()
    assert [len(a["jobs"]) for a in arrays] == [1, 2, 2, 2]  # none larger than MaxArraySize
    assert [a["parallelism"] for a in arrays] == [1, 1, 1, 2]  # 2 running at once across the arrays
    assert [a["after"] for a in arrays] == [None, arrays[0]["array"], None, None]
    assert [j["runs"] for a in arrays for j in a["jobs"]] == [[n] for n in range(7)]  # Hydra's job numbers
    for a in arrays:  # what SLURM was told (submitit submits an array of one job as a plain job)
        throttle = f"ArrayTaskThrottle={a['parallelism']}"
        assert len(a["jobs"]) == 1 or throttle in sweep.scontrol(a["jobs"][0]["job"])
    results = sweep.results()
    assert sorted(results) == sorted(sweep.run(n) for n in range(7))
    assert all(r["epochs_trained"] == 1 for r in results.values())
    print(
        f"\n{time.monotonic() - sweep.started:.0f} s, large sweep: arrays (id, jobs, after) "
        f"{[(a['array'], len(a['jobs']), a['after']) for a in arrays]}"
    )


def test_a_job_at_its_time_limit_twice_checkpoints_is_requeued_and_finishes_in_one_run_folder(sweeps):
    sweep = sweeps["time_limit"]
    code, output = sweep.wait()
    assert code == 0, output[-4000:]
    run, (job,) = sweep.run(0), sweep.job_ids()
    logs = sweep.logs()
    assert "received SIGUSR2" in logs  # the time limit's signal: a mid-epoch checkpoint
    # twice at least: on a loaded machine the run after the second requeue may need a third
    restarts = sweep.restarts(job)
    assert restarts >= 2
    assert logs.count(f"Restored all states from the checkpoint at {run / 'checkpoints' / 'last.ckpt'}") >= 2
    resumed(attempts(run), restarts)
    assert list(sweep.results()) == [run] and sweep.results()[run]["epochs_trained"] == 5
    print(
        f"\n{time.monotonic() - sweep.started:.0f} s, time limit: job {job}, restarts {restarts}, "
        f"attempts (restarts, epoch, step) {attempts(run)}"
    )


def test_a_packed_job_with_a_failing_run_finishes_the_others(sweeps):
    sweep = sweeps["packed"]
    code, output = sweep.wait()
    assert code != 0  # the sweep reports the failed run
    assert "3 runs, 3 per job" in output and "1 of 3 runs failed" in output
    # the run's own reason
    failed = re.search(r"#1 dataset\.selection\.levels=\[100000\]: .*no episode on levels", output)
    assert failed, output[-4000:]
    (job,) = sweep.job_ids()
    restarts = sweep.restarts(job)  # one time limit for the whole job (two on a loaded machine)
    assert restarts >= 1
    results = sweep.results()
    assert sorted(results) == [sweep.run(0), sweep.run(2)] and sweep.run(1) is not None
    assert all(r["epochs_trained"] == 4 for r in results.values())
    for run in results:
        resumed(attempts(run), restarts)
        assert "threads=1" in (run / ".hydra" / "overrides.yaml").read_text()  # 3 CPUs shared by 3 runs
    # the failed run's result travelled with the requeued job: only the two others ran again
    logs = sweep.logs()
    assert [logs.count(f"run #{i} in process") for i in range(3)] == [restarts + 1, 1, restarts + 1]
    print(
        f"\n{time.monotonic() - sweep.started:.0f} s, packed: job {job}, restarts {restarts}, "
        f"attempts {[attempts(r) for r in results]}"
    )
