"""Compose the project's Hydra config outside a Hydra run (tests, benchmarks, scripts)."""

from __future__ import annotations

from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import DictConfig, open_dict

CONF_DIR = str(Path(__file__).resolve().parents[2] / "conf")   # the repository's conf/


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
