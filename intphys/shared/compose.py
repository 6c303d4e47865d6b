"""Compose the project's Hydra config outside a Hydra run (tests, benchmarks, scripts)."""

from __future__ import annotations

import os
from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import DictConfig, open_dict

CONF_DIR = str(Path(__file__).resolve().parents[2] / "conf")   # the repository's conf/


def scenario_names() -> tuple[str, ...]:
    """Every scene of ``conf/scenario/`` (its yaml files' names), sorted: the scenes a
    command loops over by default, so a new scene's yaml adds it everywhere."""
    return tuple(sorted(p.stem for p in (Path(CONF_DIR) / "scenario").glob("*.yaml")))


def compose_config(overrides: list[str] | None = None, output_root: str | Path | None = None) -> DictConfig:
    """``conf/config.yaml`` with ``overrides``; cache and outputs under ``output_root``.

    ``hydra:`` interpolations are unavailable outside a Hydra run, so paths are set here.
    """
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(config_name="config", overrides=list(overrides or []))
    with open_dict(cfg):
        base = Path(output_root) if output_root is not None else Path.cwd()
        cfg.paths.cache_dir = str(base / "cache")
        cfg.paths.output_dir = str(base / "out")
        cfg.logger.save_dir = str(base / "out" / "tensorboard")
    return cfg


def compose_run_config(overrides: list[str] | None = None) -> DictConfig:
    """``conf/config.yaml`` with ``overrides`` for a command that reads what ``python run.py``
    made (scripts): outputs under the working directory, and the cache ``run.py`` uses:
    ``paths.cache_dir=...`` if given, else ``$INTPHYS_CACHE``, else ``./.cache/intphys``."""
    overrides = list(overrides or [])
    cfg = compose_config(overrides, output_root=Path.cwd())
    given = [a.split("=", 1)[1] for a in overrides if a.startswith("paths.cache_dir=")]
    with open_dict(cfg):
        cfg.paths.cache_dir = given[-1] if given else os.environ.get("INTPHYS_CACHE",
                                                                     str(Path.cwd() / ".cache" / "intphys"))
    return cfg
