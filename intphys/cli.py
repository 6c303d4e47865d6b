"""Hydra entry point. Runs one stage or the whole pipeline (``stage=all``).

Stages: generate -> perception -> points -> dynamics -> evaluate. Each builds what it
needs from the config, reuses cached outputs, and returns a summary dict.
"""

from __future__ import annotations

import importlib
import logging
import sys
import time
from collections.abc import Callable

import hydra
from omegaconf import DictConfig

from intphys.evaluate.quantities import QUANTITIES
from intphys.generate.scenes import make_scene
from intphys.run_summary import pipeline_summary
from intphys.shared.compose import CONF_DIR
from intphys.shared.config import ConfigError, validate
from intphys.shared.dataset import MissingStageOutput
from intphys.shared.runtime import keep_freed_memory, tidy_library_logging
from intphys.shared.stages import PIPELINE, stage_module

log = logging.getLogger("intphys")


def stage_runner(name: str) -> Callable:
    """The ``run(cfg)`` of stage ``name``, imported on demand (a stage's dependencies,
    such as the physics engine, load only when it runs)."""
    return importlib.import_module(stage_module(name)).run


def run_stage(cfg: DictConfig, stage: str) -> dict:
    """Run one named stage (``intphys.shared.stages``) and return its summary."""
    return stage_runner(stage)(cfg)


def validate_all(cfg: DictConfig) -> None:
    """Every key, before any stage runs: the config (``shared.config.validate``), the
    scene class and its settings (``Scene.validate``), and the names that only a stage's
    registry knows (the scene quantities of the evaluation)."""
    validate(cfg)
    make_scene(cfg.scenario).validate()

    names = list(cfg.scenario.get("quantities") or [])
    unknown = [n for n in names if n not in QUANTITIES]
    if unknown:
        raise ConfigError(f"invalid config: scenario.quantities={names!r}; allowed: a list drawn from "
                          f"{list(QUANTITIES)}")


def run(cfg: DictConfig) -> dict:
    validate_all(cfg)
    stages = PIPELINE if cfg.stage == "all" else (cfg.stage,)
    results = {}
    for stage in stages:
        t0 = time.perf_counter()
        log.info("stage %s", stage)
        results[stage] = run_stage(cfg, stage)
        results[stage]["stage_time_s"] = time.perf_counter() - t0
    if len(stages) > 1:
        print(pipeline_summary(cfg, results))
    return results


@hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="config")
def hydra_main(cfg: DictConfig) -> None:
    tidy_library_logging()
    keep_freed_memory()   # many short-lived (E, H) buffers per dynamics step: see intphys/shared/runtime.py
    try:
        run(cfg)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
    except MissingStageOutput as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(3)


def main() -> None:
    hydra_main()
