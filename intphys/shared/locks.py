"""One writer per cache key: jobs of a multirun that need the same result take turns.

Every stage writes its result into a folder named by its key (a dataset, a perception
model, a points folder, a dynamics model). Jobs of a sweep often share one: every seed of
``paper_table`` needs the scene's dataset, and ``ours`` and ``nerf_dy`` of one seed need
the same perception model. Run side by side (``hydra/launcher=local``, or SLURM jobs that
start together), two jobs would train the same model into the same folder at the same
time and overwrite each other's checkpoints. ``key_lock`` makes the second job wait until
the first is done; it then finds the finished result and reuses it.

The lock is ``fcntl.flock`` on ``.<key>.lock`` beside the key's folder, so taking it
creates no empty result folder that a later stage could take for a finished one. It is
advisory (only this code honours it) and released by the kernel when the holder exits,
crashes included, so a killed job leaves no stale lock behind (its partial work is then
resumed by whoever takes the lock next). On a cluster the cache must sit on a file
system whose locks reach every node (local disk, NFSv4, Lustre and GPFS with locking
on); ``INTPHYS_NO_LOCKS=1`` turns the locks off where they do not.
"""

from __future__ import annotations

import fcntl
import logging
import os
import time
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path

log = logging.getLogger("intphys")


def lock_path(folder: str | Path) -> Path:
    """The lock file of a key folder: ``<parent>/.<name>.lock``."""
    folder = Path(folder)
    return folder.parent / f".{folder.name}.lock"


def locks_enabled() -> bool:
    return os.environ.get("INTPHYS_NO_LOCKS", "") in ("", "0")


def launcher_rank() -> int:
    """This process's rank in a multi-process training job started from outside (SLURM
    tasks, torchrun, Lightning's subprocess launcher); 0 for a single process. Every rank
    runs the stage, but they are one job: only rank 0 takes the lock, or the ranks would
    wait on each other (rank 0 inside DDP's set-up for a rank stuck at the lock)."""
    for name in ("RANK", "SLURM_PROCID", "LOCAL_RANK"):
        if os.environ.get(name, "").isdigit():
            return int(os.environ[name])
    return 0


@contextmanager
def key_lock(folder: str | Path, what: str) -> Iterator[None]:
    """Hold the exclusive lock of ``folder`` (``lock_path``; its parent is created if
    missing, the folder is not) for the ``with`` block; wait, saying so, while another
    process (or another open of the file) holds it. ``what`` names the result in the log
    (e.g. ``"perception 2b1812c10894"``)."""
    path = lock_path(folder)
    if not locks_enabled() or launcher_rank() > 0:
        yield
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a+") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            log.info("%s: another job is writing %s; waiting for it to finish", what, folder)
            t0 = time.perf_counter()
            fcntl.flock(fh, fcntl.LOCK_EX)
            log.info("%s: the other job finished after %.0f s; going on", what, time.perf_counter() - t0)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


@contextmanager
def key_locks(folders: list[str | Path], what: str) -> Iterator[None]:
    """``key_lock`` on several folders, taken in sorted order so that two jobs asking for
    overlapping sets cannot wait on each other forever."""
    with ExitStack() as stack:
        for folder in sorted({str(Path(f).resolve()) for f in folders}):
            stack.enter_context(key_lock(folder, what))
        yield
