"""Shared fixtures: the real composed config (hydra.compose), shrunk for tests."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import DictConfig, open_dict

CONF_DIR = str(Path(__file__).resolve().parent.parent / "conf")


def compose_cfg(overrides: list[str] | None = None, tmp: Path | None = None) -> DictConfig:
    """Compose conf/config.yaml with ``overrides``; outputs under ``tmp``.

    ``hydra:`` interpolations are unavailable outside a Hydra run, so paths are set here.
    """
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(config_name="config", overrides=["scale=tiny", *(overrides or [])])
    with open_dict(cfg):
        base = Path(tmp) if tmp is not None else Path.cwd()
        cfg.paths.cache_dir = str(base / "cache")
        cfg.paths.output_dir = str(base / "out")
        cfg.logger.save_dir = str(base / "out" / "tensorboard")
        cfg.trainer.enable_progress_bar = False
    return cfg


@pytest.fixture
def make_cfg(tmp_path):
    """``make_cfg(["scenario=granular_push", ...])`` -> composed config writing to tmp_path."""

    def _make(overrides=None):
        return compose_cfg(overrides, tmp_path)

    return _make
