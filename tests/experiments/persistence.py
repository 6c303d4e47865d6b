"""A model that predicts no change of motion, for the experiments' tests (imported by
name: pytest puts this folder on the path of its test modules)."""

from __future__ import annotations

import torch

from intphys.dynamics.inference import SIMULATOR_KEY
from intphys.dynamics.physics import ParticleSimulator
from intphys.shared.dataset import DatasetIndex


def persistence_model(classes, materials) -> ParticleSimulator:
    """A model that predicts no change of motion: its decoder outputs zero, so a step
    moves every point by its own last velocity (its observed one, or 0 at rest)."""
    torch.manual_seed(0)
    sim = ParticleSimulator(classes=classes, materials=materials, n_history=3, radius=0.1, max_neighbours=16,
                            network={"_target_": "intphys.dynamics.network.EncodePropagateDecode",
                                     "hidden": 16, "steps": 2},
                            vel_scale=0.01, acc_scale=0.01, bounds=[[-5.0] * 3, [5.0] * 3])
    last = sim.network.decoder[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.zero_()
    return sim.eval()


def persistence_checkpoint(cfg, key: str):
    """``persistence_model`` saved as ``<dataset>/dynamics/<key>/best.ckpt`` of ``cfg``'s dataset."""
    index = DatasetIndex.from_config(cfg)
    model = persistence_model(index.classes, index.materials)
    ckpt = index.root / "dynamics" / key / "best.ckpt"
    ckpt.parent.mkdir(parents=True)
    torch.save({SIMULATOR_KEY: model.config,
                "state_dict": {f"simulator.{k}": v for k, v in model.state_dict().items()}}, ckpt)
    return ckpt
