"""Hydra's submitit launchers for sweeps of any size on SLURM (conf/hydra/launcher/slurm*.yaml).

On top of hydra-submitit-launcher:

- **Resume.** Every job runs with `ckpt_path=last` (unless the command sets ckpt_path): a requeued job trains
  on from `checkpoints/last.ckpt` in its own run folder (the run folder depends only on the job's overrides
  and the sweep folder), and a job whose results.json exists returns at once.
- **Time limits and preemption.** submitit's signal (USR2 unless $SUBMITIT_PREEMPT_SIGNAL says otherwise;
  SLURM sends it `signal_delay_s` before the time limit) joins the run's `preemption.signals`, so the
  training's own handler (gendgrl.callbacks.preemption) saves a mid-epoch last.ckpt at the next batch and
  stops the run. Once the run has unwound, submitit's handler checkpoints the job (the same callable with the
  same overrides), requeues it (`scontrol requeue`, or exit code 3 under the local executor) and exits.
  SIGTERM (scancel, `scontrol requeue`, preemption, which SLURM requeues by itself) checkpoints and stops the
  run without a result, so a requeued job's next run is the one awaited.
- **Sweeps of any size** (:func:`plan_arrays`): SLURM refuses an array larger than its MaxArraySize (read
  from `scontrol show config`, or `max_array_size`), so a sweep is submitted as several arrays. They share
  `array_parallelism`: with at least A arrays needed and a parallelism of P, they run in L = min(A, P)
  lanes; lane i gets P // L (+1 for the first P % L lanes) of the parallelism as its arrays' `%` limit and
  jobs in proportion to it (so every lane takes about as long), and an array starts only after the previous
  array of its lane has ended (`--dependency=afterany:`). At most P jobs run at once, and every array is
  submitted (and listed in `<sweep>/slurm_jobs.json`) right away.
- **Several runs per GPU** (`runs_per_gpu`, :class:`PackedRuns`): k runs share one job, each in its own
  process with its own run folder, seed, checkpoint and log; one failing does not stop the others; a signal
  reaches all of them, and the job is requeued once every run has stopped (the finished runs' results
  travel with it, so only the stopped ones run again).
- **A plan first**: how many runs, jobs, arrays, GPUs and GPU-hours at most (the time-limit bound) and
  estimated (from the runs' sizes and bench_gpu's measured rates: gendgrl.sweep_plan), printed before anything
  is submitted; `dry_run=true` prints it and submits nothing, after composing and validating one job per
  distinct swept value (:class:`PlanningSweeper`) rather than every job.
- Every job is awaited; a job that failed outside Python (killed, out of memory) is reported as its runs'
  failure after all the others have finished.
"""

from __future__ import annotations

import logging
import math
import os
import re
import signal
import subprocess
import sys
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydra.core.utils import JobReturn, JobStatus

log = logging.getLogger(__name__)
RESUME = "ckpt_path=last"
SLURM_DEFAULT_MAX_ARRAY_SIZE = 1001
STOPPED = 75  # a packed run's exit code when it stopped on a signal (EX_TEMPFAIL): run it again


class StopForRequeue(BaseException):
    """Raised from the signal handler to stop a job that has no handler of its own for the signal (a
    BaseException, so that neither Hydra's job runner nor an `except Exception` swallows it)."""


class RunExited(RuntimeError):
    """A run ended with `SystemExit` (a bad input or a NaN loss)."""


def run_exited(idx: Any, exc: SystemExit) -> RunExited:
    """What a run that exited says: gendgrl-train logs the reason and exits 2 `from None`, so the reason is
    the exit's context."""
    reason = exc.__context__
    why = f": {type(reason).__name__}: {reason}" if reason is not None else ": see its log"
    return RunExited(f"run #{idx} exited with code {exc.code}{why}")


def _sets(overrides: Sequence[str], key: str) -> bool:
    return any(o.split("=", 1)[0].lstrip("+~") == key for o in overrides)


def with_resume(overrides: Sequence[str], signal_name: str) -> list[str]:
    """The job's overrides plus `ckpt_path=last` and a `preemption.signals` that has `signal_name`, unless
    they set those keys themselves."""
    out = list(overrides)
    if not _sets(out, "ckpt_path"):
        out.append(RESUME)
    if not _sets(out, "preemption.signals"):
        signals = dict.fromkeys(["SIGTERM", "SIGUSR1", signal_name])  # conf/train.yaml's, plus submitit's
        out.append(f"preemption.signals=[{','.join(signals)}]")
    return out


def submitit_signal_name() -> str:
    import submitit

    return submitit.JobEnvironment._usr_sig().name


def _signal_exit(code: Any) -> bool:
    """Whether a `SystemExit` code is the shell's 128 + signum (a run stopped by a signal)."""
    return isinstance(code, int) and 128 < code < 128 + signal.NSIG


def failed_return(overrides: Sequence[str], error: BaseException) -> JobReturn:
    ret = JobReturn(overrides=list(overrides), status=JobStatus.FAILED)
    ret.return_value = error
    return ret


# ----- the plan: arrays, lanes, what the sweep asks for ---------------------------------------------------
@dataclass(frozen=True)
class ArrayPlan:
    """One SLURM array: jobs [start, stop) of the batch, at most `parallelism` running, after `after`."""

    start: int
    stop: int
    parallelism: int
    after: int | None  # index of the array (in the same plan) this one waits for; None: starts at once

    @property
    def size(self) -> int:
        return self.stop - self.start


def _split(lo: int, hi: int, parts: int) -> list[int]:
    """Bounds of `parts` contiguous pieces of [lo, hi) whose sizes differ by at most one."""
    return [lo + (hi - lo) * i // parts for i in range(parts + 1)]


def plan_arrays(jobs: int, max_array_size: int, parallelism: int) -> list[ArrayPlan]:
    """The arrays for `jobs` jobs: one when they fit in `max_array_size`, else lanes that share
    `parallelism` (see the module doc). Each lane gets jobs in proportion to its share, so that all lanes
    take about as long, in arrays of at most `max_array_size` chained one after another; the `%` limits of
    the arrays that can run at the same time (one per lane) add up to at most `parallelism`."""
    if jobs < 1 or max_array_size < 1 or parallelism < 1:
        raise ValueError(
            f"jobs={jobs}, max_array_size={max_array_size}, parallelism={parallelism}: need >= 1"
        )
    count = math.ceil(jobs / max_array_size)
    if count == 1:
        return [ArrayPlan(0, jobs, parallelism, None)]
    lanes = min(count, parallelism)
    shares = [parallelism // lanes + (1 if lane < parallelism % lanes else 0) for lane in range(lanes)]
    ends = [0] + [
        (jobs * sum(shares[: lane + 1]) * 2 + parallelism) // (2 * parallelism) for lane in range(lanes)
    ]
    plans: list[ArrayPlan] = []
    for lane, share in enumerate(shares):
        lo, hi = ends[lane], ends[lane + 1]
        if hi == lo:
            continue
        bounds = _split(lo, hi, math.ceil((hi - lo) / max_array_size))
        previous = None
        for start, stop in zip(bounds, bounds[1:]):
            plans.append(ArrayPlan(start, stop, share, previous))
            previous = len(plans) - 1
    return plans


def cluster_max_array_size() -> int | None:
    """MaxArraySize from `scontrol show config`; None where scontrol is absent or does not say."""
    try:
        out = subprocess.run(["scontrol", "show", "config"], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return None
    match = re.search(r"^MaxArraySize\s*=\s*(\d+)", out.stdout, re.MULTILINE)
    return int(match.group(1)) if match else None


def sweep_jobs(config: Any, config_loader: Any = None) -> list[list[list[str]]] | None:
    """The basic sweeper's batches of the whole sweep (`hydra.sweeper.max_batch_size`), each a list of job
    overrides, or None for another sweeper (the launcher then sees one batch at a time)."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf import OmegaConf

    sweeper = OmegaConf.select(config, "hydra.sweeper") or {}
    if not str(sweeper.get("_target_", "")).endswith("BasicSweeper"):
        return None
    params = sweeper.get("params") or {}
    arguments = [f"{k}={v}" for k, v in params.items()] + list(config.hydra.overrides.task)
    overrides = OverridesParser.create(config_loader=config_loader).parse_overrides(arguments)
    return BasicSweeper.split_arguments(overrides, sweeper.get("max_batch_size"))


def is_dry_run(config: Any) -> bool:
    from omegaconf import OmegaConf

    return bool(OmegaConf.select(config, "hydra.launcher.dry_run", default=False))


class PlanningSweeper:
    """Mixed into Hydra's basic sweeper (hydra_plugins/gendgrl_launchers, conf/hydra/default.yaml): a dry
    run composes and validates one job per distinct swept value (gendgrl.sweep_plan.check_swept_values)
    instead of every job, so the plan of a 480-run grid prints in seconds. Other runs compose every job, as
    Hydra's does."""

    def validate_batch_is_legal(self, batch: Sequence[Sequence[str]]) -> None:
        config = self.config  # type: ignore[attr-defined]
        if not is_dry_run(config):
            super().validate_batch_is_legal(batch)  # type: ignore[misc]
            return
        from gendgrl import sweep_plan
        from gendgrl.errors import ConfigError

        loader = self.hydra_context.config_loader  # type: ignore[attr-defined]
        try:
            composed = sweep_plan.check_swept_values(config, loader, batch)
        except ConfigError as err:  # a bad value: one line and exit 2, as train.py's own start-up check
            log.error("%s", err)
            raise SystemExit(2) from None
        log.info("dry run: %d configs composed and validated, every swept value in one of them", composed)


@dataclass(frozen=True)
class Resources:
    """What one job asks for, from the launcher's parameters."""

    runs_per_job: int
    gpus_per_job: int
    timeout_min: float
    max_num_timeout: int
    parallelism: int | None  # None: no limit (the local executor)
    max_array_size: int | None  # None: no limit
    max_array_size_source: str


def _n(count: int, noun: str) -> str:
    return f"{count} {noun}{'' if count == 1 else 's'}"


def describe_plan(
    batches: Sequence[int], res: Resources, executor: str = "slurm", estimate: str | None = None
) -> str:
    """What a sweep of `batches` (runs per batch) asks the cluster for, in a few lines; `estimate`: the
    GPU-hours estimate's line (gendgrl.sweep_plan.estimate_gpu_hours), printed beside the time-limit bound."""
    k, gpus = res.runs_per_job, res.gpus_per_job
    jobs_per_batch = [math.ceil(b / k) for b in batches]
    arrays = [plan_arrays(j, res.max_array_size or j, res.parallelism or j) for j in jobs_per_batch if j > 0]
    runs, jobs = sum(batches), sum(jobs_per_batch)
    packing = f"{k} per job (runs_per_gpu x GPUs per job)" if k > 1 else "1 per job"
    limit = (
        f"MaxArraySize {res.max_array_size}, {res.max_array_size_source}"
        if res.max_array_size
        else "no limit"
    )
    running = (
        f"at most {min(max(jobs_per_batch), res.parallelism)} running at once (array_parallelism)"
        if res.parallelism
        else "all at once"
    )
    n_arrays = sum(map(len, arrays))
    lines = [
        f"{executor} sweep: {runs} runs, {packing} -> {_n(jobs, 'job')} in {_n(n_arrays, 'array')} "
        f"({limit}), {running}"
    ]
    if len(batches) > 1:
        lines.append(
            f"  in {len(batches)} batches of at most {max(batches)} runs (hydra.sweeper.max_batch_size): "
            "each is submitted once the previous one has finished"
        )
    if len(arrays[0]) > 1:
        a = arrays[0]
        lanes = sum(p.after is None for p in a)
        sizes = sorted({min(p.size for p in a), max(p.size for p in a)})
        shares = " or ".join(map(str, sorted({p.parallelism for p in a})))
        lines.append(
            f"  arrays of {'-'.join(map(str, sizes))} jobs in {lanes} lanes of {shares} jobs at once (their "
            "jobs in proportion); an array waits for the previous one of its lane"
        )
    hours = res.timeout_min / 60
    if gpus:
        at_once = min(max(jobs_per_batch), res.parallelism or jobs) * gpus
        lines.append(
            f"  GPUs: {gpus} per job, at most {at_once} in use at once; GPU-hours: at most "
            f"{jobs * gpus * hours:,.1f} ({jobs} jobs x {gpus} GPU x {hours:g} h time limit, timeout_min)"
        )
        if estimate:
            lines.append(f"  {estimate}")
    else:
        lines.append(f"  GPUs: none (gpus_per_node is 0 or null); job-hours: at most {jobs * hours:,.1f}")
    if res.max_num_timeout:
        lines.append(
            f"  a job requeued at its time limit (up to max_num_timeout={res.max_num_timeout} times) runs on "
            "from its checkpoint for another time limit each time"
        )
    return "\n".join(lines)


# ----- inside a job: signals --------------------------------------------------------------------------
class DeferredRequeue:
    """Stands in for submitit's handler of its preemption signal inside a job, and calls it once the run has
    stopped (`requeue`). With `stop_run=False` (a packed job's parent) it only notes the signal and passes
    it on to `children`."""

    def __init__(self, stop_run: bool = True, also: Sequence[int] = ()) -> None:
        import submitit

        self.signum = submitit.JobEnvironment._usr_sig()
        self.submitit_handler = signal.getsignal(self.signum)
        self.stop_run = stop_run
        self.received: set[int] = set()
        self.children: set[int] = set()
        self._pid = os.getpid()
        self._previous = {s: signal.getsignal(s) for s in (self.signum, *also)}
        for signum in self._previous:
            signal.signal(signum, self._on_signal)

    def _on_signal(self, signum: int, frame: Any) -> None:
        if os.getpid() != self._pid:  # a packed run just forked, before it installed its own handlers
            return
        name = signal.Signals(signum).name
        first = signum not in self.received
        self.received.add(signum)
        for child in self.children:  # SLURM signals every process of the job; the local executor does not
            try:
                os.kill(child, signum)
            except ProcessLookupError:
                pass
        if not self.stop_run:
            if first:
                log.warning("%s: the packed runs checkpoint and stop; the job is requeued afterwards", name)
        elif signal.getsignal(signum) == self._on_signal:
            if first:  # nothing in the run handles the signal: stop it here, requeue below
                log.warning("%s: stopping the run to requeue it (it resumes from its last checkpoint)", name)
                raise StopForRequeue(name)
        else:  # the run's own handler called us: it checkpoints and stops, then we requeue
            log.warning("%s: the run checkpoints and stops; the job is requeued afterwards", name)

    @property
    def requeue_signal(self) -> bool:
        return self.signum in self.received

    def requeue(self) -> None:
        """submitit's checkpoint-and-requeue; does not return (it exits, or raises if it may not requeue)."""
        if not callable(self.submitit_handler):
            raise RuntimeError(f"no submitit handler for signal {self.signum}: not inside a submitit job?")
        self.submitit_handler(self.signum, None)

    def restore(self) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler if handler is not None else signal.SIG_DFL)


# ----- packed jobs: several runs in one job -----------------------------------------------------------
def _run_member(launcher: Any, idx: int, overrides: list[str], state: Any, result: Path) -> int:
    """One packed run, in its own (forked) process: Hydra's job runner, as a one-run job would call it;
    writes its JobReturn to `result` unless it stopped on a signal. Returns the process's exit code."""
    import cloudpickle
    from hydra_plugins.hydra_submitit_launcher.submitit_launcher import BaseSubmititLauncher

    stop = DeferredRequeue(also=[signal.SIGTERM])  # this process's own: stop the run, note the signal
    try:
        ret = BaseSubmititLauncher.__call__(
            launcher, overrides, "hydra.sweep.dir", idx, f"job_id_for_{idx}", state
        )
        if stop.received and ret.status == JobStatus.FAILED:
            return STOPPED  # the run's own handler stopped it (Preempted): run it again after the requeue
        if ret.status == JobStatus.FAILED and isinstance(ret._return_value, BaseException):
            traceback.print_exception(ret._return_value)  # into this run's log
    except StopForRequeue:
        return STOPPED
    except SystemExit as exc:
        if stop.received or _signal_exit(exc.code):
            return STOPPED
        ret = failed_return(overrides, run_exited(idx, exc))
    except BaseException as exc:  # noqa: BLE001 - reported as this run's failure, the others go on
        traceback.print_exc()
        ret = failed_return(overrides, RuntimeError(f"run #{idx}: {type(exc).__name__}: {exc}"))
    try:
        data = cloudpickle.dumps(ret)
    except Exception:  # an exception that does not pickle: keep its text
        data = cloudpickle.dumps(failed_return(overrides, RuntimeError(repr(ret._return_value))))
    from gendgrl.utils import atomic_write_bytes

    atomic_write_bytes(result, data)
    return 0


def _say(message: str) -> None:
    """A line in the job's log (the job's process has no logging set up: Hydra configures it per run)."""
    print(f"gendgrl.launchers: {message}", flush=True)


# What every run imports (seconds of CPU each): imported once here, the forked runs share it
PRELOAD = ("lightning", "gendgrl.train", "gendgrl.callbacks.online_eval")


def _preload(launcher: Any) -> None:
    import importlib

    task = getattr(launcher, "task_function", None)
    for name in (*PRELOAD, getattr(task, "__module__", None)):
        if name:
            try:
                importlib.import_module(name)
            except ImportError:
                pass


class PackedRuns:
    """The callable of a job that runs several runs of the sweep at once, one process each (fork: nothing in
    the job has touched CUDA yet). `runs` are (job number, overrides); `done` holds the results of runs that
    ended in an earlier run of this job (after a requeue only the others run again)."""

    def __init__(self, launcher: Any) -> None:
        self.launcher = launcher
        self._carry: dict[int, JobReturn] = {}

    def __call__(
        self, runs: list[tuple[int, list[str]]], state: Any, done: dict[int, JobReturn] | None = None
    ) -> list[JobReturn]:
        import cloudpickle
        import submitit
        from submitit.core.utils import UncompletedJobError

        env = submitit.JobEnvironment()
        folder = Path(env.paths.folder)
        results = dict(done or {})
        _preload(self.launcher)
        notice = DeferredRequeue(stop_run=False, also=[signal.SIGTERM])
        gpus = [g for g in os.environ.get("CUDA_VISIBLE_DEVICES", "").split(",") if g.strip()]
        children: dict[int, tuple[int, list[str], Path, Path]] = {}
        for position, (idx, overrides) in enumerate(runs):
            if idx in results:
                continue
            result = folder / f"{env.job_id}_run{idx}_result.pkl"
            logfile = folder / f"{env.job_id}_run{idx}_log.out"
            result.unlink(missing_ok=True)
            sys.stdout.flush()
            sys.stderr.flush()
            pid = os.fork()
            if pid == 0:  # the run's process: its own log, its own GPU when the job has several
                code = 1
                try:
                    fd = os.open(logfile, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
                    os.dup2(fd, 1)
                    os.dup2(fd, 2)
                    if len(gpus) > 1:
                        os.environ["CUDA_VISIBLE_DEVICES"] = gpus[position % len(gpus)]
                    code = _run_member(self.launcher, idx, overrides, state, result)
                except BaseException:  # noqa: BLE001 - never return into the parent's code
                    traceback.print_exc()
                finally:
                    sys.stdout.flush()
                    sys.stderr.flush()
                    os._exit(code)
            children[pid] = (idx, overrides, result, logfile)
            notice.children.add(pid)
            _say(f"run #{idx} in process {pid} (log: {logfile})")
        stopped = []
        while children:
            pid, status = os.waitpid(-1, 0)
            if pid not in children:
                continue
            idx, overrides, result, logfile = children.pop(pid)
            notice.children.discard(pid)
            code = os.waitstatus_to_exitcode(status)
            if result.exists():
                results[idx] = cloudpickle.loads(result.read_bytes())
            elif code == STOPPED or (code < 0 and notice.received):
                stopped.append(idx)
            else:
                how = (
                    f"was killed by {signal.Signals(-code).name}" if code < 0 else f"exited with code {code}"
                )
                results[idx] = failed_return(overrides, RuntimeError(f"run #{idx} {how}: see {logfile}"))
            _say(f"run #{idx}: {'stopped' if idx in stopped else results[idx].status.name.lower()}")
        if stopped and signal.SIGTERM in notice.received and not notice.requeue_signal:
            raise SystemExit(128 + signal.SIGTERM)  # cancelled or requeued by SLURM: no result
        if stopped:
            self._carry = results
            try:
                notice.requeue()  # submitit's checkpoint (self.checkpoint) and requeue; exits
            except UncompletedJobError as exc:  # timed out too many times: the stopped runs fail
                for idx, overrides in runs:
                    results.setdefault(idx, failed_return(overrides, exc))
        notice.restore()
        return [results[idx] for idx, _ in runs]

    def checkpoint(self, runs: list[tuple[int, list[str]]], state: Any, done: Any = None) -> Any:
        """submitit's requeue: the same runs, with the results of those that have ended."""
        import submitit

        return submitit.helpers.DelayedSubmission(PackedRuns(self.launcher), runs, state, self._carry)


# ----- the launcher -----------------------------------------------------------------------------------
@dataclass
class _Submitted:
    array_id: str
    jobs: list[Any]
    units: list[list[int]]  # job numbers (Hydra's) of the runs in each job


class ClusterLauncher:
    """Mixed into hydra-submitit-launcher's launchers (hydra_plugins/gendgrl_launchers): the plan, the
    arrays, packing, resume and requeue (see the module doc)."""

    _EXECUTOR: str

    def __init__(
        self,
        runs_per_gpu: int = 1,
        dry_run: bool = False,
        max_array_size: int | None = None,
        gpu_benchmark: str | None = None,
        **params: Any,
    ) -> None:
        if not isinstance(runs_per_gpu, int) or runs_per_gpu < 1:
            raise ValueError(f"hydra.launcher.runs_per_gpu={runs_per_gpu!r}: use a whole number >= 1")
        if max_array_size is not None and (not isinstance(max_array_size, int) or max_array_size < 1):
            raise ValueError(
                f"hydra.launcher.max_array_size={max_array_size!r}: use your cluster's MaxArraySize "
                "(`scontrol show config | grep MaxArraySize`) or null to read it from scontrol"
            )
        self.runs_per_gpu, self.dry_run, self.max_array_size = runs_per_gpu, bool(dry_run), max_array_size
        self.gpu_benchmark = gpu_benchmark  # bench_gpu's result for the estimate; None: this checkout's
        super().__init__(**params)  # type: ignore[call-arg]

    # ----- on the submitting machine ------------------------------------------------------------------
    def _resources(self) -> Resources:
        params = self.params  # type: ignore[attr-defined]
        gpus = int(params.get("gpus_per_node") or 0) * int(params.get("nodes") or 1)
        slurm = self._EXECUTOR == "slurm"
        parallelism = params.get("array_parallelism") if slurm else None
        if parallelism is not None and (not isinstance(parallelism, int) or parallelism < 1):
            raise ValueError(f"hydra.launcher.array_parallelism={parallelism!r}: use a whole number >= 1")
        limit, source = self.max_array_size, "hydra.launcher.max_array_size"
        if limit is None and slurm:
            limit, source = cluster_max_array_size(), "from scontrol show config"
            if limit is None:
                limit = SLURM_DEFAULT_MAX_ARRAY_SIZE
                source = "SLURM's default: scontrol did not say; set hydra.launcher.max_array_size"
        return Resources(
            runs_per_job=self.runs_per_gpu * max(1, gpus),
            gpus_per_job=gpus,
            timeout_min=float(params.get("timeout_min") or 0),
            max_num_timeout=int(params.get("max_num_timeout") or 0),
            parallelism=parallelism,
            max_array_size=limit if slurm else None,
            max_array_size_source=source,
        )

    def _estimate(self, config: Any, loader: Any, jobs: list[list[str]]) -> str:
        """The GPU-hours estimate's line (gendgrl.sweep_plan), for training sweeps."""
        from gendgrl import sweep_plan

        if config.hydra.job.config_name != "train":
            return "GPU-hours estimate: only for training sweeps (train.py)"
        sizes = sweep_plan.run_sizes(config, loader, jobs)
        return sweep_plan.estimate_gpu_hours(sizes, self.gpu_benchmark)

    def _job_overrides(self, overrides: Sequence[str], res: Resources) -> list[str]:
        out = with_resume(overrides, submitit_signal_name())
        cpus = self.params.get("cpus_per_task")  # type: ignore[attr-defined]
        if res.runs_per_job > 1 and cpus and not _sets(out, "threads"):
            out.append(f"threads={max(1, int(cpus) // res.runs_per_job)}")  # the job's CPUs, shared
        return out

    def _executor(self) -> Any:
        import submitit
        from hydra_plugins.hydra_submitit_launcher.config import BaseQueueConf
        from omegaconf import OmegaConf

        params = dict(self.params)  # type: ignore[attr-defined]
        init = {"folder": params.pop("submitit_folder")}
        if "max_num_timeout" in params:
            init[f"{self._EXECUTOR}_max_num_timeout"] = params.pop("max_num_timeout")
        executor = submitit.AutoExecutor(cluster=self._EXECUTOR, **init)
        base = set(OmegaConf.structured(BaseQueueConf).keys())
        executor.update_parameters(
            **{k if k in base else f"{self._EXECUTOR}_{k}": v for k, v in params.items()}
        )
        return executor

    def launch(self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int) -> Sequence[JobReturn]:
        from hydra.core.singleton import Singleton

        config = self.config  # type: ignore[attr-defined]
        res = self._resources()
        loader = self.hydra_context.config_loader  # type: ignore[attr-defined]
        try:
            jobs = sweep_jobs(config, loader)
        except Exception:  # noqa: BLE001 - the plan of this batch is still right
            jobs = None
        batches = None if jobs is None else [len(b) for b in jobs]
        if not batches or sum(batches) < initial_job_idx + len(job_overrides):
            batches, jobs = [len(job_overrides)], [list(map(list, job_overrides))]
        if initial_job_idx == 0 or len(batches) == 1:
            every_job = [j for b in jobs for j in b]
            estimate = self._estimate(config, loader, every_job) if res.gpus_per_job else None
            log.info("%s", describe_plan(batches, res, self._EXECUTOR, estimate))
        elif not self.dry_run:
            log.info(
                "the next batch: runs #%d-#%d", initial_job_idx, initial_job_idx + len(job_overrides) - 1
            )
        if self.dry_run:
            if initial_job_idx == 0:
                log.info("dry run (hydra.launcher.dry_run=true): nothing submitted")
            out = []
            for overrides in job_overrides:
                ret = JobReturn(overrides=list(overrides), status=JobStatus.COMPLETED)
                ret.return_value = None
                out.append(ret)
            return out

        sweep_dir = Path(str(config.hydra.sweep.dir))
        sweep_dir.mkdir(parents=True, exist_ok=True)
        if "mode" in config.hydra.sweep:
            os.chmod(sweep_dir, mode=int(str(config.hydra.sweep.mode), 8))
        runs = [(initial_job_idx + i, self._job_overrides(o, res)) for i, o in enumerate(job_overrides)]
        k = res.runs_per_job
        units = [runs[i : i + k] for i in range(0, len(runs), k)]
        arrays = plan_arrays(len(units), res.max_array_size or len(units), res.parallelism or len(units))
        executor = self._executor()
        extra = dict(self.params.get("additional_parameters") or {})  # type: ignore[attr-defined]
        state = Singleton.get_state()
        submitted: list[_Submitted] = []
        for plan in arrays:
            chunk = units[plan.start : plan.stop]
            if self._EXECUTOR == "slurm":
                more = dict(extra)
                if plan.after is not None:
                    more["dependency"] = f"afterany:{submitted[plan.after].array_id}"
                executor.update_parameters(
                    slurm_array_parallelism=plan.parallelism, slurm_additional_parameters=more
                )
            try:
                if k == 1:
                    args = [(o, "hydra.sweep.dir", idx, f"job_id_for_{idx}", state) for ((idx, o),) in chunk]
                    jobs = executor.map_array(self, *zip(*args))
                else:
                    jobs = executor.map_array(PackedRuns(self), chunk, [state] * len(chunk))
            except Exception:
                if submitted:  # they run on without anyone waiting for them
                    log.error(
                        "submitting array %d of %d failed; the arrays submitted so far keep running: "
                        "scancel %s",
                        len(submitted) + 1,
                        len(arrays),
                        " ".join(x.array_id for x in submitted),
                    )
                raise
            array_id = str(jobs[0].job_id).split("_")[0]
            submitted.append(_Submitted(array_id, jobs, [[idx for idx, _ in unit] for unit in chunk]))
            after = f", after array {submitted[plan.after].array_id}" if plan.after is not None else ""
            log.info(
                "array %s: %d jobs (runs #%d-#%d)%s",
                array_id,
                len(jobs),
                chunk[0][0][0],
                chunk[-1][-1][0],
                after,
            )
        self._record(sweep_dir, submitted, arrays)
        if self._EXECUTOR == "slurm":
            log.info("cancel the sweep with: scancel %s", " ".join(s.array_id for s in submitted))
        return self._collect(submitted, dict(runs))

    def _record(self, sweep_dir: Path, submitted: list[_Submitted], arrays: list[ArrayPlan]) -> None:
        """<sweep>/slurm_jobs.json: every array and job of the sweep and its runs (appended per batch)."""
        import json

        from gendgrl.utils import atomic_write_json

        path = sweep_dir / "slurm_jobs.json"
        record = json.loads(path.read_text()) if path.exists() else {"arrays": []}
        for s, plan in zip(submitted, arrays):
            record["arrays"].append(
                {
                    "array": s.array_id,
                    "parallelism": plan.parallelism if self._EXECUTOR == "slurm" else None,
                    "after": submitted[plan.after].array_id if plan.after is not None else None,
                    "jobs": [{"job": str(j.job_id), "runs": u} for j, u in zip(s.jobs, s.units)],
                }
            )
        atomic_write_json(path, record)

    def _collect(self, submitted: list[_Submitted], overrides: dict[int, list[str]]) -> list[JobReturn]:
        """Every run's JobReturn, in order, once every job has ended; a job that died outside Python (killed,
        out of memory) fails its runs without stopping the wait for the others."""
        results: dict[int, JobReturn] = {}
        for s in submitted:
            for job, unit in zip(s.jobs, s.units):
                try:
                    out = job.results()[0]
                except Exception as exc:  # noqa: BLE001 - this job's runs failed, the others are awaited
                    out = [failed_return(overrides[i], exc) for i in unit]
                for idx, ret in zip(unit, out if isinstance(out, list) else [out]):
                    results[idx] = ret
        failed = [(i, r) for i, r in sorted(results.items()) if r.status != JobStatus.COMPLETED]
        if failed:
            shared = set.intersection(*(set(o) for o in overrides.values()))  # name runs by what differs
            log.error("%d of %d runs failed:", len(failed), len(results))
            for idx, ret in failed:
                own = [o for o in overrides[idx] if o not in shared]
                first = str(ret._return_value).strip().splitlines() or [""]
                log.error("  #%d %s: %s", idx, " ".join(own) or "(no overrides of its own)", first[0][:300])
        return [results[i] for i in sorted(results)]

    # ----- inside a one-run job -----------------------------------------------------------------------
    def __call__(self, *args: Any, **kwargs: Any) -> JobReturn:
        requeue = DeferredRequeue()
        try:
            result = super().__call__(*args, **kwargs)  # type: ignore[misc]
        except SystemExit as exc:  # the run's own exit: a signal's 128+signum, or a bad input (2)
            if requeue.received:
                requeue.requeue()
            if _signal_exit(exc.code):
                raise  # SIGTERM: scancel, or a requeue by SLURM: no result, the requeued job gives one
            requeue.restore()
            return failed_return(args[0], run_exited(args[2] if len(args) > 2 else "?", exc))
        except BaseException:
            if requeue.received:
                requeue.requeue()
            raise
        if requeue.received and result.status == JobStatus.FAILED:
            requeue.requeue()  # the run's own handler stopped it with an exception
        requeue.restore()
        return result
