"""Fixtures shared by the perception tests."""

import pytest

from intphys.data.synthetic import write_synthetic_dataset


@pytest.fixture
def pour(make_cfg):
    """A tiny FluidPour dataset made by the analytic stand-in (seconds, no physics engine)."""
    cfg = make_cfg(["scenario=fluid_pour"])
    write_synthetic_dataset(cfg)
    return cfg
