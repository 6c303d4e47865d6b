"""Run data generation in a child process.

Genesis's compiled runtime and torch training do not share a process safely: a
``stage=all`` run that simulated and then trained crashed (SIGSEGV) at the first training
step. So whenever later work follows in the same process, the engine runs in a spawned
child and only the summary comes back.
"""

from __future__ import annotations

import multiprocessing as mp
import os

from omegaconf import DictConfig, OmegaConf

from intphys.shared.runtime import die_with_parent


def _child(container: dict, queue, parent_pid: int) -> None:
    import warnings

    die_with_parent(parent_pid)   # a killed run.py must not leave the engine writing into the cache

    # Genesis's kernel compiler warns about its own template cache on every start.
    warnings.filterwarnings("ignore", message=r".*Template mapper caching disabled.*")
    from intphys.generate.episodes import generate_dataset

    try:
        queue.put(("ok", generate_dataset(OmegaConf.create(container))))
    except BaseException as e:  # noqa: BLE001 - re-raised in the parent
        queue.put(("error", f"{type(e).__name__}: {e}"))


def run(cfg: DictConfig) -> dict:
    """The generate stage: simulate, render and store the scenario's episodes (cached)."""
    return generate_isolated(cfg)


def generate_isolated(cfg: DictConfig) -> dict:
    """``generate_dataset(cfg)`` in a spawned process; raises if the child failed."""
    if cfg.generate.engine != "genesis":
        from intphys.generate.episodes import generate_dataset

        return generate_dataset(cfg)
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_child, args=(OmegaConf.to_container(cfg, resolve=True), queue, os.getpid()))
    proc.start()
    status, payload = queue.get()
    proc.join()
    if status != "ok":
        raise RuntimeError(f"data generation failed: {payload}")
    return payload
