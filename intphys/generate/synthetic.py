"""A complete dataset in seconds, without the physics engine (for tests and demos).

Same format, cameras and renderer as the real generator; the matter is moved by
``intphys.generate.analytic`` instead of Genesis. Never use it for results.
"""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig, open_dict


def write_synthetic_dataset(cfg: DictConfig) -> Path:
    """Generate (or reuse) the analytic-engine dataset for ``cfg``; sets
    ``cfg.generate.engine = analytic`` in place so later stages find this dataset."""
    from intphys.generate.episodes import generate_dataset

    with open_dict(cfg):
        cfg.generate.engine = "analytic"
    return Path(generate_dataset(cfg)["root"])
