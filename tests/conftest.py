"""Shared fixtures: the real composed config (hydra.compose), shrunk for tests."""

from __future__ import annotations

from pathlib import Path

import pytest
from omegaconf import DictConfig, open_dict

from intphys.shared.compose import compose_config
from intphys.shared.runtime import keep_freed_memory

keep_freed_memory()   # as run.py does: tests then time and run what users run


def compose_cfg(overrides: list[str] | None = None, tmp: Path | None = None) -> DictConfig:
    """The real config at ``scale=tiny`` (unless overridden), writing under ``tmp``."""
    cfg = compose_config(["scale=tiny", *(overrides or [])], tmp)
    with open_dict(cfg):
        cfg.trainer.enable_progress_bar = False
    return cfg


@pytest.fixture
def make_cfg(tmp_path):
    """``make_cfg(["scenario=granular_push", ...])`` -> composed config writing to tmp_path."""

    def _make(overrides=None):
        return compose_cfg(overrides, tmp_path)

    return _make


# Fixtures that build data once and share it: every test that uses one runs in the same
# pytest-xdist worker (``make test`` runs one worker per core, ``--dist loadgroup``), so
# the data is still built once per session, not once per worker.
SHARED_DATA_FIXTURES = {"genesis_cache": "genesis_cache", "datasets": "genesis_cache", "sweep_cache": "sweep_cache"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        groups = {SHARED_DATA_FIXTURES[f] for f in getattr(item, "fixturenames", ()) if f in SHARED_DATA_FIXTURES}
        if len(groups) > 1:
            raise pytest.UsageError(f"{item.nodeid} uses fixtures of two xdist groups {sorted(groups)}")
        for group in groups:
            item.add_marker(pytest.mark.xdist_group(group))


@pytest.fixture(scope="session")
def genesis_cache(tmp_path_factory) -> Path:
    """One cache folder for every test that needs Genesis-made data, so each tiny
    dataset is simulated once per session (kernels compile on first use)."""
    return tmp_path_factory.mktemp("genesis_cache")


@pytest.fixture
def pour(make_cfg):
    """A tiny FluidPour dataset made by the analytic stand-in (seconds, no physics engine)."""
    from intphys.generate.synthetic import write_synthetic_dataset

    cfg = make_cfg(["scenario=fluid_pour"])
    write_synthetic_dataset(cfg)
    return cfg
