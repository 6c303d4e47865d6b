"""stage=generate: the run's dataset and, when the evaluation has the fast_actions stiff
case, that case's episodes (twice the action speed, their own cache key), made together
by ``generate.workers`` processes (``intphys.generate.pool``).

Genesis's compiled runtime and torch training do not share a process safely: a
``stage=all`` run that simulated and then trained crashed (SIGSEGV) at the first training
step. So the engine always runs in spawned children and only the summaries come back.
The analytic stand-in engine (tests) runs in this process.
"""

from __future__ import annotations

from omegaconf import DictConfig

from intphys.shared.config import fast_actions_config
from intphys.shared.dataset import dataset_root
from intphys.shared.locks import key_locks


def datasets_of_run(cfg: DictConfig) -> list[DictConfig]:
    """The configs of every dataset a run simulates: its own, then the fast-action one."""
    return [cfg] + ([fast_actions_config(cfg)] if "fast_actions" in cfg.eval.stiff_cases else [])


def run(cfg: DictConfig) -> dict:
    """The generate stage: simulate, render and store the run's datasets (cached); returns
    the summary of the run's own dataset."""
    return generate_isolated(datasets_of_run(cfg))[0]


def generate_isolated(cfgs: list[DictConfig]) -> list[dict]:
    """Generate (or finish) each dataset of ``cfgs``: Genesis in ``generate.workers``
    spawned processes, the analytic engine here; one summary per dataset. Raises if a
    worker failed. Another job generating one of the datasets is waited for (its finished
    episodes are then reused)."""
    with key_locks([dataset_root(c) for c in cfgs], "[generate]"):
        return _generate(cfgs)


def _generate(cfgs: list[DictConfig]) -> list[dict]:
    if cfgs[0].generate.engine != "genesis":
        from intphys.generate.episodes import generate_dataset

        return [generate_dataset(c) for c in cfgs]
    from intphys.generate.pool import generate_in_workers

    return generate_in_workers(cfgs, cfgs[0].generate.get("workers", "auto"), [dataset_label(c) for c in cfgs])


def dataset_label(cfg: DictConfig) -> str:
    """How the progress bar names a dataset: scene/scale, and the action speed if not 1x."""
    speed = float(cfg.generate.speed_factor)
    return f"{cfg.scenario.name}/{cfg.scale.name}" + ("" if speed == 1.0 else f" (actions {speed:g}x)")
