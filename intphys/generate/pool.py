"""Generate datasets in spawned worker processes, a fresh engine for every setting.

Genesis runs in a child process anyway (its runtime and torch training do not share a
process safely: ``intphys.generate.stage``). Here the settings of one or more datasets
are the units of work: each goes, whole, to one of ``generate.workers`` children, which
builds a fresh engine for it and simulates its trajectories in order. An episode is
therefore the same whether one worker or several made the dataset (checked bit for bit:
Genesis in ``tests/generate/test_genesis.py``, the analytic engine in
``tests/generate/test_pool.py``). Each worker simulates on one thread
(``engine.DEFAULT_SIM_THREADS``), so ``workers`` is also the cores it uses. The settings are dealt out longest first (estimated
cost: trajectories x particles x substeps) to whichever worker has the least work, so
two workers take about half the time of one on a machine with two free cores. The
parent draws one progress bar and writes each ``dataset.json`` once all its settings are
done; finished episodes survive an interruption as before (``episodes.py``). Settings
whose episodes are all stored are checked in the parent, without an engine or a worker.
"""

from __future__ import annotations

import os
import queue as queue_lib
import time
from dataclasses import dataclass

from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from intphys.shared.runtime import die_with_parent, spawn_context


@dataclass(frozen=True)
class SettingJob:
    """One setting of one dataset: ``dataset`` indexes the list of configs."""

    dataset: int
    setting: str
    cost: float


def available_cores() -> int:
    """CPU cores this process may run on (the affinity mask, not the machine's count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:   # not on Linux
        return os.cpu_count() or 1


def resolve_workers(requested, n_jobs: int, cores: int | None = None) -> int:
    """``generate.workers``: ``auto`` (one per available core) or a positive integer;
    never more than there are settings to simulate."""
    n = (cores or available_cores()) if requested == "auto" else int(requested)
    return max(1, min(n, n_jobs))


def setting_jobs(cfgs: list[DictConfig]) -> list[SettingJob]:
    """Every setting of every dataset with its estimated simulation cost."""
    from intphys.generate.scenes import make_scene

    jobs = []
    for d, cfg in enumerate(cfgs):
        scene = make_scene(cfg.scenario)
        mult = float(cfg.generate.substep_multiplier) * float(cfg.scale.substep_factor)
        for setting in cfg.scenario.settings:
            spec = scene.build_setting(cfg.scale, setting, substep_multiplier=mult)
            cost = int(cfg.scale.trajectories_per_setting) * spec.particles.n * spec.substeps
            jobs.append(SettingJob(d, str(setting), float(cost)))
    return jobs


def deal(jobs: list[SettingJob], workers: int) -> list[list[SettingJob]]:
    """Longest job first, each to the least-loaded worker (ties: the lower index). Within
    a worker the jobs keep the order they were dealt in. Deterministic for given jobs."""
    loads = [0.0] * workers
    shares: list[list[SettingJob]] = [[] for _ in range(workers)]
    for job in sorted(jobs, key=lambda j: (-j.cost, j.dataset, j.setting)):
        w = min(range(workers), key=lambda k: (loads[k], k))
        shares[w].append(job)
        loads[w] += job.cost
    return [s for s in shares if s]


def _worker(containers: list[dict], share: list[tuple[int, str]], queue, parent_pid: int, worker: int) -> None:
    import warnings

    die_with_parent(parent_pid)   # a killed run.py must not leave the engine writing into the cache
    # Genesis's kernel compiler warns about its own template cache on every start.
    warnings.filterwarnings("ignore", message=r".*Template mapper caching disabled.*")
    from intphys.generate.episodes import generate_settings

    try:
        cfgs = [OmegaConf.create(c) for c in containers]
        for d, setting in share:
            outcomes, meta = generate_settings(cfgs[d], [setting],
                                               on_episode=lambda name, d=d: queue.put(("episode", worker, d, name)))
            queue.put(("setting", worker, d, outcomes, meta))
        queue.put(("done", worker))
    except BaseException as e:  # noqa: BLE001 - re-raised in the parent
        queue.put(("error", worker, f"{type(e).__name__}: {e}"))


def generate_in_workers(cfgs: list[DictConfig], workers="auto", labels: list[str] | None = None) -> list[dict]:
    """Generate (or finish) every dataset of ``cfgs`` with up to ``workers`` spawned
    processes; returns one summary per dataset (as ``episodes.generate_dataset``).
    ``labels`` name the datasets on the progress bar (default: scene/scale)."""
    from intphys.generate.episodes import finish_dataset, generate_settings, print_summary, setting_stored

    t_start = time.perf_counter()
    jobs = setting_jobs(cfgs)
    # A setting whose episodes are all stored needs no engine: it is checked here, so a
    # re-run over a finished dataset (every job of a multirun) starts no process.
    stored = [j for j in jobs if setting_stored(cfgs[j.dataset], j.setting)]
    todo = [j for j in jobs if j not in stored]
    shares = deal(todo, resolve_workers(workers, len(todo))) if todo else []
    containers = [OmegaConf.to_container(c, resolve=True) for c in cfgs]
    ctx = spawn_context()
    queue = ctx.Queue()
    procs = [ctx.Process(target=_worker, args=(containers, [(j.dataset, j.setting) for j in share], queue,
                                               os.getpid(), w), daemon=True)
             for w, share in enumerate(shares)]
    for p in procs:
        p.start()
    total = sum(int(cfgs[j.dataset].scale.trajectories_per_setting) for j in jobs)
    names = " + ".join(labels or [f"{c.scenario.name}/{c.scale.name}" for c in cfgs])
    workers_note = f" ({len(procs)} worker{'s' * (len(procs) > 1)})" if procs else " (all stored)"
    bar = tqdm(total=total, desc=f"generate {names}{workers_note}", unit="episode")
    outcomes = {d: [] for d in range(len(cfgs))}
    metas = {d: {} for d in range(len(cfgs))}
    done_at = {d: None for d in range(len(cfgs))}
    pending = set(range(len(procs)))
    try:
        for j in stored:   # inside the try: a corrupt stored file stops the workers too
            outs, meta = generate_settings(cfgs[j.dataset], [j.setting], on_episode=lambda _name: bar.update())
            outcomes[j.dataset] += outs
            metas[j.dataset].update(meta)
        while pending:
            try:
                msg = queue.get(timeout=2.0)
            except queue_lib.Empty:
                dead = [w for w in pending if not procs[w].is_alive()]
                if dead:   # killed (e.g. out of memory) without a word
                    raise RuntimeError(f"data generation failed: worker {dead[0]} exited with code "
                                       f"{procs[dead[0]].exitcode} before it finished") from None
                continue
            kind, w = msg[0], msg[1]
            if kind == "episode":
                bar.update()
            elif kind == "setting":
                d = msg[2]
                outcomes[d] += msg[3]
                metas[d].update(msg[4])
                done_at[d] = time.perf_counter() - t_start   # the dataset's time: until its last setting
            elif kind == "done":
                pending.discard(w)
            else:
                raise RuntimeError(f"data generation failed: {msg[2]}")
    finally:
        bar.close()
        for p in procs:
            if p.is_alive() and pending:
                p.terminate()   # another worker failed: finished episodes are kept, the rest is redone
            p.join(10)
    summaries = []
    for d, cfg in enumerate(cfgs):
        summary = finish_dataset(cfg, outcomes[d], metas[d], done_at[d] or time.perf_counter() - t_start)
        summary["workers"] = len(procs)
        print_summary(summary)
        summaries.append(summary)
    return summaries
