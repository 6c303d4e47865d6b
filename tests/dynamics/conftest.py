"""Fixtures of the dynamics tests: a small simulator and a toy dataset on disk."""

from __future__ import annotations

import pytest
import torch

from intphys.dynamics.physics import ParticleSimulator

NETWORK = {"_target_": "intphys.dynamics.network.EncodePropagateDecode", "hidden": 32, "steps": 2}
BOUNDS = [[-1.0, -1.0, 0.0], [1.0, 1.0, 1.0]]


def small_simulator(materials=("fluid",), classes=None, n_history=3, radius=0.1, bounds=BOUNDS,
                    seed=0, shape_pose="current", bounds_gradient="none", integrator="second_order",
                    gravity=None, coarse_cell=None, **network) -> ParticleSimulator:
    """A ParticleSimulator with a narrow network (fast), random weights."""
    torch.manual_seed(seed)
    classes = classes or ["background", *({"fluid": "fluid", "rigid": "cube", "granular": "granular"}[m]
                                          for m in materials), "container"]
    return ParticleSimulator(classes=classes, materials=list(materials), n_history=n_history, radius=radius,
                             max_neighbours=16, network={**NETWORK, **network}, vel_scale=0.01, acc_scale=0.01, bounds=bounds,
                             shape_pose=shape_pose, bounds_gradient=bounds_gradient, integrator=integrator,
                             gravity=gravity, coarse_cell=coarse_cell)


@pytest.fixture
def toy_dataset(make_cfg, tmp_path):
    """``toy_dataset(["scenario=..."], T=...)`` -> (cfg, points_dir) with the toy data written."""
    from .toy_data import write_toy_dataset

    def _make(overrides=None, T=16, **kw):
        cfg = make_cfg(["stage=dynamics", *(overrides or [])])
        points = tmp_path / "points"
        write_toy_dataset(cfg, points, T=T, **kw)
        return cfg, points

    return _make


@pytest.fixture(autouse=True)
def one_torch_thread():
    """These graphs are small: one thread is as fast, and immune to a busy shared machine."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
