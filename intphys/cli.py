"""Hydra entry point. Runs one stage or the whole pipeline (``stage=all``).

Stages: generate -> perception -> points -> dynamics -> evaluate. Each builds what it
needs from the config, reuses cached outputs, and returns a summary dict.
"""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path

import hydra
from omegaconf import DictConfig

from intphys.config import ConfigError, validate

log = logging.getLogger("intphys")
CONF_DIR = str(Path(__file__).resolve().parent.parent / "conf")


def run_stage(cfg: DictConfig, stage: str) -> dict:
    """Run one named stage and return its summary."""
    if stage == "generate":
        from intphys.sim.generate import generate_dataset
        return generate_dataset(cfg)
    if stage == "perception":
        from intphys.perception.stage import run_perception
        return run_perception(cfg)
    if stage == "points":
        from intphys.perception.stage import run_points
        return run_points(cfg)
    if stage == "dynamics":
        from intphys.dynamics.stage import run_dynamics
        return run_dynamics(cfg)
    if stage == "evaluate":
        from intphys.eval.stage import run_evaluate
        return run_evaluate(cfg)
    raise ConfigError(f"invalid config: stage={stage!r}")


PIPELINE = ("generate", "perception", "points", "dynamics", "evaluate")


def run(cfg: DictConfig) -> dict:
    validate(cfg)
    stages = PIPELINE if cfg.stage == "all" else (cfg.stage,)
    results = {}
    for stage in stages:
        t0 = time.perf_counter()
        results[stage] = run_stage(cfg, stage)
        results[stage].setdefault("wall_time_s", time.perf_counter() - t0)
    return results


@hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="config")
def hydra_main(cfg: DictConfig) -> None:
    try:
        run(cfg)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)


def main() -> None:
    hydra_main()
