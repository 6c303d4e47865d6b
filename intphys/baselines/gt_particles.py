"""Ground-truth-particle baseline (DPI-Net's setting): the same dynamics model trained on
the simulator's particles, with correspondence, instead of inferred point clouds.

It is a data switch, not a new model: ``conf/baseline/gt_particles.yaml`` sets
``dynamics.data.source=particles`` (``PointCloudDataModule`` then serves a fixed subset of
particles per episode, the same points in every frame), lets free points start from their
observed velocities, and adds the position loss that correspondence makes possible.
``settings(cfg)`` reads those switches back for reports.
"""

from __future__ import annotations

from omegaconf import DictConfig


def settings(cfg: DictConfig) -> dict:
    """The switches of the baseline as the dynamics stage will use them."""
    d = cfg.dynamics
    return {"source": d.data.source, "observed_history": bool(d.data.observed_history),
            "position_weight": float(d.loss.position_weight)}


def is_active(cfg: DictConfig) -> bool:
    """True when the composed config trains on simulator particles."""
    return cfg.dynamics.data.source == "particles"
