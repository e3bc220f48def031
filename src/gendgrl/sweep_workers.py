"""A local sweep's worker processes stop when the sweep does.

`hydra/launcher=local` runs jobs in joblib's loky worker processes. Killed (SIGTERM, a closed terminal),
the sweep's process died and its workers trained on as orphans (parent pid 1) for as long as their runs
lasted, writing into run folders nobody watched. :class:`StopWithTheSweep` (conf/hydra/default.yaml's
callback) records the sweep's pid when the multirun starts; a job that starts in a worker of that process
watches its parent, and once the parent is gone it sends itself SIGTERM, so the run saves ``last.ckpt`` at
the next batch boundary and stops as it does under a scheduler's signal (resumable with the same sweep and
``ckpt_path=last``). A worker that has not exited :data:`GRACE_S` seconds later (between jobs, or stuck in
the results pipe of its dead parent) ends itself.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import threading
import time
from typing import Any

try:
    from hydra.experimental.callback import Callback
except ImportError:  # pragma: no cover - Hydra is a dependency
    Callback = object  # type: ignore[misc,assignment]

log = logging.getLogger(__name__)

SWEEP_PID = "GENDGRL_SWEEP_PID"  # "<host>:<pid>" of the sweep's process, inherited by its workers
POLL_S = 1.0
GRACE_S = 60.0  # from the SIGTERM to a forced exit: a batch and an atomic last.ckpt take seconds
_watching = False


def _watch(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(POLL_S)
    log.error("the sweep (pid %d) is gone: stopping this job (SIGTERM to itself; last.ckpt is saved)", parent)
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(GRACE_S)
    os._exit(128 + signal.SIGTERM)  # the run did not stop on its own: no one is left to collect it


class StopWithTheSweep(Callback):
    """conf/hydra/default.yaml's callback: workers of a local sweep stop when the sweep's process dies."""

    def on_multirun_start(self, config: Any, **kwargs: Any) -> None:
        os.environ[SWEEP_PID] = f"{socket.gethostname()}:{os.getpid()}"

    def on_job_start(self, config: Any, **kwargs: Any) -> None:
        global _watching
        host, _, pid = os.environ.get(SWEEP_PID, "").rpartition(":")
        # only in a worker whose parent is the sweep (the local launcher): not in the sweep's own process
        # (n_jobs=1 runs jobs there) and not in a cluster job (another host, whose scheduler stops it)
        if _watching or host != socket.gethostname() or not pid.isdigit() or int(pid) != os.getppid():
            return
        _watching = True
        threading.Thread(target=_watch, args=(int(pid),), name="stop-with-the-sweep", daemon=True).start()
