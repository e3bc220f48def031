"""Hydra's submitit launchers, made to survive preemption and time limits (conf/hydra/launcher/slurm*.yaml).

Three things on top of hydra-submitit-launcher:

- Every job runs with `ckpt_path=last` (unless the command sets ckpt_path): a requeued job trains on from
  `checkpoints/last.ckpt` in its own run folder (the run folder depends only on the job's overrides and the
  sweep folder, which submitit pickles with the job), and a job whose results.json exists returns at once.
- submitit's preemption signal (USR2 unless $SUBMITIT_PREEMPT_SIGNAL says otherwise; SLURM sends it
  `signal_delay_s` before the time limit) joins the run's `preemption.signals`, so the training's own handler
  (gendgrl.callbacks.preemption) saves a mid-epoch last.ckpt at the next batch and stops the run.
- That signal no longer requeues from inside whatever the training is doing. It is noted (the training's
  handler calls this one after its checkpoint; outside training, where no handler of the run is installed,
  the run is stopped at once), and once the run has unwound, submitit's own handler checkpoints the job (the
  launcher's `checkpoint`: the same callable with the same overrides), requeues it (`scontrol requeue`, or
  exit code 3 under the local executor) and exits. SIGTERM (scancel, or preemption, which SLURM requeues by
  itself) checkpoints and stops the run without requeueing it.
"""

from __future__ import annotations

import logging
import signal
from collections.abc import Sequence
from typing import Any

from hydra.core.utils import JobReturn, JobStatus

log = logging.getLogger(__name__)
RESUME = "ckpt_path=last"


class StopForRequeue(BaseException):
    """Raised from the signal handler to stop a job that has no handler of its own for the signal (a
    BaseException, so that neither Hydra's job runner nor an `except Exception` swallows it)."""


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


class DeferredRequeue:
    """Stands in for submitit's handler of its preemption signal inside a job, and calls it once the run has
    stopped (`requeue`)."""

    def __init__(self) -> None:
        import submitit

        self.signum = submitit.JobEnvironment._usr_sig()
        self.submitit_handler = signal.getsignal(self.signum)
        self.received = False
        signal.signal(self.signum, self._on_signal)

    def _on_signal(self, signum: int, frame: Any) -> None:
        name = signal.Signals(signum).name
        first, self.received = not self.received, True
        if signal.getsignal(signum) == self._on_signal:
            if first:  # nothing in the run handles the signal: stop it here, requeue below
                log.warning("%s: stopping the run to requeue it (it resumes from its last checkpoint)", name)
                raise StopForRequeue(name)
        else:  # the run's own handler called us: it checkpoints and stops, then we requeue
            log.warning("%s: the run checkpoints and stops; the job is requeued afterwards", name)

    def requeue(self) -> None:
        """submitit's checkpoint-and-requeue; does not return (it exits, or raises if it may not requeue)."""
        if not callable(self.submitit_handler):
            raise RuntimeError(f"no submitit handler for signal {self.signum}: not inside a submitit job?")
        self.submitit_handler(self.signum, None)

    def restore(self) -> None:
        signal.signal(self.signum, self.submitit_handler)


class Requeueing:
    """Mixed into hydra-submitit-launcher's launchers (hydra_plugins/gendgrl_launchers)."""

    def launch(self, job_overrides: Sequence[Sequence[str]], initial_job_idx: int) -> Sequence[JobReturn]:
        name = submitit_signal_name()
        return super().launch([with_resume(o, name) for o in job_overrides], initial_job_idx)

    def __call__(self, *args: Any, **kwargs: Any) -> JobReturn:  # runs inside the submitit job
        requeue = DeferredRequeue()
        try:
            result = super().__call__(*args, **kwargs)
        except BaseException:
            if requeue.received:
                requeue.requeue()
            raise
        if requeue.received and result.status == JobStatus.FAILED:
            requeue.requeue()  # the run's own handler stopped it with an exception
        requeue.restore()
        return result
