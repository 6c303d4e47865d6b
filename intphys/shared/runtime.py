"""Process-wide settings of a run: the allocator, and the libraries' logging.

``keep_freed_memory``: CPU settings that make many short tensor operations cheaper.

PyTorch's CPU tensors come straight from the C library's ``malloc``. glibc serves blocks
of 128 KiB and more with a fresh ``mmap`` and unmaps them on free, so every (E, 150)
float buffer of a graph-network step is zero-filled page by page by the kernel on first
touch. A dynamics step at 300 nodes allocates a few dozen such buffers: measured on the
2-core machine, the allocator's page faults were a third of the step (11.2 -> 7.3 ms,
``benchmarks/bench_dynamics.py`` prints both). Raising glibc's mmap and trim thresholds
keeps freed blocks in the heap for reuse instead.

``tidy_library_logging``: one copy of each Lightning message, without its adverts.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import logging
import warnings

log = logging.getLogger(__name__)

# mallopt parameter numbers from glibc's <malloc.h>.
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
# glibc caps the mmap threshold at 32 MiB on 64-bit systems; larger blocks still use mmap.
MMAP_THRESHOLD = 32 * 1024 * 1024
# Free memory at the top of the heap beyond this goes back to the system.
TRIM_THRESHOLD = 512 * 1024 * 1024


@functools.cache
def keep_freed_memory() -> bool:
    """Make glibc reuse freed blocks below 32 MiB instead of unmapping them (once per process).

    Returns True when the setting is active; False where the C library is not glibc
    (macOS, musl), where it changes nothing.
    """
    ok = False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = getattr(libc, "mallopt", None)
        if mallopt is not None:
            ok = bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
    except OSError:
        ok = False
    if not ok:
        log.debug("mallopt unavailable: keeping the C library's default allocator settings")
    return ok


_PR_SET_PDEATHSIG = 1   # from <linux/prctl.h>


def die_with_parent(parent_pid: int | None = None) -> bool:
    """Ask the kernel to SIGKILL this process when its parent dies (Linux; elsewhere a
    no-op that returns False). A spawned worker, such as the generation child, then never
    outlives a killed ``run.py`` to race its re-run for the same cache files. With
    ``parent_pid``, a parent that died before the request (while this process started)
    ends this one at once."""
    import os
    import signal

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        ok = libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False
    if parent_pid is not None and os.getppid() != parent_pid:
        os._exit(1)
    return ok


STANDARD_START_METHODS = ("spawn", "fork", "forkserver")


def spawn_context():
    """A ``multiprocessing`` "spawn" context whose children can start anywhere. A spawned
    child re-applies its parent's *default* start method before it runs; inside a
    joblib/loky worker (``hydra/launcher=local``) that default is loky's own, which a fresh
    interpreter does not know ("cannot find context for 'loky'"), so it is reset to
    "spawn" first."""
    import multiprocessing as mp

    if mp.get_start_method(allow_none=True) not in (None, *STANDARD_START_METHODS):
        mp.set_start_method("spawn", force=True)
    return mp.get_context("spawn")


class _DropAdverts(logging.Filter):
    """Drops Lightning's advertising tips (they say nothing about this run)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not (record.name.startswith("lightning") and "Tip:" in record.getMessage())


def _add_filter_once(target) -> None:
    if not any(isinstance(f, _DropAdverts) for f in target.filters):   # multirun: once per process
        target.addFilter(_DropAdverts())


def tidy_library_logging() -> None:
    """One copy of each Lightning message: its own console handlers go, Hydra's root
    handlers (console + the run's log file) keep receiving them."""
    import lightning.pytorch  # noqa: F401 - its import adds the console handler removed here

    for name in ("lightning.pytorch", "lightning.fabric", "lightning"):
        logger = logging.getLogger(name)
        for handler in list(logger.handlers):
            logger.removeHandler(handler)
        logger.propagate = True
        _add_filter_once(logger)
    # Lightning logs through child loggers too; a filter on the root's handlers catches them.
    for handler in logging.getLogger().handlers:
        _add_filter_once(handler)
    # Library-internal deprecation notices a user can do nothing about.
    warnings.filterwarnings("ignore", message=r".*isinstance\(treespec, LeafSpec\).*")
