"""Where each stage's output lives: the cache keys and folders of the trained stages.

Every later stage finds an earlier one's output through these functions, so they live
here, stage-free, and no stage has to import a later one's module to find a path.

    <dataset root>/perception/<perception key>/   the NeRF (perception stage)
    <dataset root>/points/<points key>/           the inferred clouds (points stage)
    <dataset root>/dynamics/<dynamics key>/       the graph model (dynamics stage)

A key is a short hash of the config values that determine the output (``keys.config_key``):
an unchanged config finds its finished output again, a changed one gets a new folder.
"""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from intphys.shared.config import d_min_m, delta_m, dynamics_epochs, fps_ratio, grid_extent_m, grid_resolution
from intphys.shared.dataset import DatasetIndex, MissingStageOutput, generation_key, make_command
from intphys.shared.keys import config_key
from intphys.shared.training import fast_dev_run_suffix


def recorded_file(recorded: str | Path, folder: Path) -> Path:
    """A file a stage's summary names by its absolute path (``"checkpoint"``), found again
    after the cache was moved or copied (another disk, a cluster's scratch): the file of
    that name in ``folder``, the summary's own folder, where every stage writes the
    checkpoints it records (so a copy reads its own files, not the original's); else the
    recorded path (the caller's error names it)."""
    path = Path(recorded)
    here = Path(folder) / path.name
    return here if here.exists() else path


# ---- perception -----------------------------------------------------------------------


def _perception_cfg(cfg: DictConfig) -> dict:
    """The perception settings a trained NeRF depends on: not the read-out (points stage),
    not the class paths of module and data (code, as the generation key leaves out the
    scene class; adding them kept every trained NeRF's key). No step cap (null) hashes as
    the -1 it was once written as."""
    p = OmegaConf.to_container(cfg.perception, resolve=True)
    p.pop("readout", None)
    if p["train"].get("max_steps") is None:   # "no cap" was written -1 before: the same NeRFs
        p["train"]["max_steps"] = -1
    for group in ("module", "data"):
        p[group].pop("_target_", None)
    return p


def perception_key(cfg: DictConfig) -> str:
    """Key of a trained NeRF: its settings (read-out excluded), the generation key, the seed."""
    return config_key(_perception_cfg(cfg), generation_key(cfg), cfg.seed) + fast_dev_run_suffix(cfg)


def perception_dir(cfg: DictConfig) -> Path:
    return DatasetIndex.from_config(cfg).stage_dir("perception", perception_key(cfg))


# ---- points ---------------------------------------------------------------------------


def readout_grid(cfg: DictConfig) -> tuple[tuple[float, float, float], float, int]:
    """The read-out grid of the scenario at this scale: (centre m, extent m, cells per edge)."""
    sc = cfg.scenario
    return tuple(float(c) for c in sc.grid.center_m), grid_extent_m(sc), grid_resolution(sc, cfg.scale)


def hashed_part(cfg: DictConfig, hashed_only_when_set: dict) -> dict:
    """``cfg`` as a plain dict without the keys that sit at their neutral value
    (``hashed_only_when_set``: name -> neutral; a dotted name is a nested key). Keys added
    after results were cached are listed there, so the results made before them keep their key."""
    d = OmegaConf.to_container(cfg, resolve=True)
    for name, neutral in hashed_only_when_set.items():
        *parents, leaf = name.split(".")
        node = d
        for parent in parents:
            node = node.get(parent) or {}
        if node.get(leaf, neutral) == neutral:
            node.pop(leaf, None)
    return d


# Read-out keys added after clouds were cached (``hashed_part``).
READOUT_KEYS_HASHED_ONLY_WHEN_SET = {"min_neighbours": 0, "see_through_glass": False, "carve_known_solids": False}


def points_key(cfg: DictConfig) -> str:
    """Key of the inferred clouds: the NeRF's key, the read-out settings, grid, FPS share, classes."""
    centre, extent, resolution = readout_grid(cfg)
    readout = hashed_part(cfg.perception.readout, READOUT_KEYS_HASHED_ONLY_WHEN_SET)
    return config_key(perception_key(cfg), readout, [centre, extent, resolution],
                      fps_ratio(cfg.scenario, cfg.scale), list(cfg.scenario.classes))


def points_dir(cfg: DictConfig) -> Path:
    """Folder of the inferred point clouds: ``<dataset root>/points/<points key>``."""
    return DatasetIndex.from_config(cfg).stage_dir("points", points_key(cfg))


def existing_points_dir(cfg: DictConfig) -> Path:
    """``points_dir(cfg)`` for a stage that reads it: a clear error naming the command
    that makes the clouds when the folder is missing."""
    path = points_dir(cfg)
    if not path.is_dir():
        raise MissingStageOutput(f"no inferred point clouds at {path}. Make them with: {make_command('points', cfg)}")
    return path


# ---- dynamics -------------------------------------------------------------------------

# Keys added to ``dynamics`` after models were cached: at these values they enter no key,
# so the models trained before them stay valid; any other value makes a new key
# (``hashed_part``; ``network.global_context`` is dynamics.network.global_context).
KEYS_HASHED_ONLY_WHEN_SET = {"checkpoint_metric": "val/loss", "max_steps": None, "shape_pose": "current",
                             "network.global_context": False, "network.zero_init_output": False,
                             "boundary_features": False, "ema_decay": None, "bounds_gradient": "none",
                             "loss.thin_targets": None, "graph.shape_radius_scale": 1.0,
                             "data.observed_windows": False, "acceleration_unit": "gravity",
                             "data.rotate_z": False, "integrator": "second_order",
                             "network.coarse_steps": 0, "graph.coarse_cell_scale": 2.0,
                             "data.train_episodes": None, "gradient_clip_val": None}
# Keys that set how fast a model trains, not which model: in no key.
KEYS_NOT_HASHED = ("num_threads",)


def radius_m(cfg: DictConfig) -> float:
    """Neighbour threshold delta of this run: the scene's, times the ablation's factor,
    times the scale's (coarser scales have coarser point clouds)."""
    g = cfg.dynamics.graph
    return delta_m(cfg.scenario) * float(g.delta_scale) * float(g.scale_delta_factor)


def dynamics_key(cfg: DictConfig, source_key: str) -> str:
    """Key of a trained model: its config, delta, d_min, the epochs it trains for (the
    scene's when ``dynamics.epochs`` is null), its input clouds (``source_key``: the
    points key, or the generation key for the simulator's particles) and the seed."""
    return _model_key(cfg, _hashed_dynamics(cfg), source_key)


def _hashed_dynamics(cfg: DictConfig) -> dict:
    d = hashed_part(cfg.dynamics, KEYS_HASHED_ONLY_WHEN_SET)
    for name in KEYS_NOT_HASHED:
        d.pop(name, None)
    return d


def _model_key(cfg: DictConfig, hashed: dict, source_key: str) -> str:
    return config_key(hashed, radius_m(cfg), d_min_m(cfg.scenario), dynamics_epochs(cfg.dynamics, cfg.scenario),
                      source_key, cfg.seed) + fast_dev_run_suffix(cfg)


# What only NeRF-dy's second phase (the forward model's training) and its read-out use:
# the autoencoder's key leaves them out, so a sweep over them trains one autoencoder.
NERF_DY_PHASE_TWO_KEYS = ("forward_training", "threshold_candidates")


def autoencoder_key(cfg: DictConfig, source_key: str) -> str:
    """Key of NeRF-dy's autoencoder (phase 1): ``dynamics_key`` without
    ``NERF_DY_PHASE_TWO_KEYS``, prefixed ``autoencoder-``."""
    d = _hashed_dynamics(cfg)
    for name in NERF_DY_PHASE_TWO_KEYS:
        d.get("nerf_dy", {}).pop(name, None)
    return "autoencoder-" + _model_key(cfg, d, source_key)

