"""One builder per store: an exclusive file lock that other processes wait on, then reuse the result.

Every job of a sweep converts the same raw folder on first use. :func:`store_lock` serializes them with
``fcntl.flock`` on a hidden file next to the store (``.<name>.lock``, removed when released): the first job
builds the store and publishes it by an atomic rename; the others wait, find the finished store and open
it. The kernel drops the lock when a process dies, so a killed builder never blocks the next one (which
resumes its build). The lock is re-entrant within a process, so nested users (the DataModule around the
conversion) do not deadlock. Works on local disks and on network file systems with POSIX locks.
"""

from __future__ import annotations

import contextlib
import fcntl
import logging
import os
import threading
from collections.abc import Iterator
from pathlib import Path

log = logging.getLogger(__name__)
_held: dict[str, int] = {}  # lock file -> nesting depth in this process
_guard = threading.Lock()


def lock_path(store_dir: Path) -> Path:
    return store_dir.parent / f".{store_dir.name}.lock"


@contextlib.contextmanager
def store_lock(store_dir: str | os.PathLike) -> Iterator[None]:
    """Hold the build lock of `store_dir` (its parent folder must exist)."""
    path = lock_path(Path(store_dir))
    key = str(path.resolve())
    with _guard:
        if _held.get(key):
            _held[key] += 1
            reentered = True
        else:
            reentered = False
    if reentered:
        try:
            yield
        finally:
            with _guard:
                _held[key] -= 1
        return
    fd = _acquire(path, store_dir)
    try:
        with _guard:
            _held[key] = 1
        try:
            yield
        finally:
            with _guard:
                _held.pop(key, None)
            path.unlink(missing_ok=True)  # before unlocking: a waiter on this file sees it gone, retries
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def _acquire(path: Path, store_dir) -> int:
    """Lock `path`, retrying if the holder removed it meanwhile (then our file is no longer the lock)."""
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            log.info("another process is building %s: waiting for it", store_dir)
            fcntl.flock(fd, fcntl.LOCK_EX)
        try:
            if os.fstat(fd).st_ino == os.stat(path).st_ino:
                return fd
        except FileNotFoundError:
            pass
        os.close(fd)
