"""A toy dataset for the dynamics tests: analytic motion, no physics engine, no images.

One plate-shaped actuated shape slides back and forth along x; a small blob of free
points rests on it and moves with it (momentum passing is all there is to learn). The
other shapes of the scene stand still. Inferred clouds are a random 70 % of the
particles per frame plus noise, shuffled: no correspondence between frames.

Glossary: T frames, N particles, M shape points, K inferred points per frame.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from omegaconf import DictConfig

from intphys.shared.dataset import dataset_root, write_json_atomic
from intphys.shared.episode import Episode, write_episode
from intphys.shared.materials import MATERIAL_OF_CLASS
from intphys.shared.points_io import write_point_clouds

SPLITS = {"train": 4, "val": 1, "test": 1, "extrapolate": 1}


def _plate(n_side: int, size: float) -> np.ndarray:
    """(n_side^2, 3) grid points of a square plate centred at the origin, z = 0."""
    g = np.linspace(-size / 2, size / 2, n_side)
    x, y = np.meshgrid(g, g, indexing="ij")
    return np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)


def toy_episode(cfg: DictConfig, rng: np.random.Generator, T: int, n_free: int = 60) -> Episode:
    """One analytic episode for ``cfg.scenario`` (module docstring)."""
    sc = cfg.scenario
    delta = float(sc.delta) * float(sc.unit_m)
    lo, hi = np.asarray(sc.bounds_m, dtype=np.float64)
    centre = (lo + hi) / 2
    centre[2] = lo[2] + 0.2 * (hi[2] - lo[2])
    size = 3.0 * delta
    amp, period = 1.5 * delta, float(rng.uniform(10, 16))
    phase = float(rng.uniform(0, 2 * np.pi))
    t = np.arange(T)
    offset_x = amp * (np.sin(2 * np.pi * t / period + phase) - np.sin(phase))       # (T,)
    plate = _plate(8, size) + centre
    shapes = {}
    for i, name in enumerate(sc.shapes):
        base = plate if i == 0 else plate + np.array([0, 2.5 * size, 0])
        move = offset_x if i == 0 else np.zeros(T)
        pts = base[None] + np.stack([move, np.zeros(T), np.zeros(T)], 1)[:, None]
        pose = np.zeros((T, 7))
        pose[:, :3] = pts.mean(1)
        pose[:, 3] = 1.0
        shapes[name] = {"pose": pose.astype(np.float32), "points": pts.astype(np.float32)}
    free_classes = [c for c, name in enumerate(sc.classes) if MATERIAL_OF_CLASS.get(name) in sc.materials]
    blob = rng.uniform([-size / 3, -size / 3, 0.2 * delta], [size / 3, size / 3, 0.6 * delta], (n_free, 3)) + centre
    class_id = np.asarray([free_classes[i % len(free_classes)] for i in range(n_free)], dtype=np.uint8)
    positions = blob[None] + np.stack([offset_x, np.zeros(T), np.zeros(T)], 1)[:, None]
    V, R = 1, 2
    return Episode(images=np.zeros((T, V, R, R, 3), np.uint8), masks=np.zeros((T, V, R, R), np.uint8),
                   depth=np.zeros((T, V, R, R), np.float32), intrinsics=np.eye(3, dtype=np.float32)[None],
                   extrinsics=np.eye(4, dtype=np.float32)[None], positions=positions.astype(np.float32),
                   class_id=class_id, shapes=shapes, actions=offset_x[:, None].astype(np.float32),
                   attrs={"scenario": sc.name, "setting": "env1", "split": "interpolate", "seed": 0,
                          "dt": float(sc.frame_dt), "unit_m": float(sc.unit_m), "classes": list(sc.classes),
                          "params": {}, "sim": {}})


def inferred_clouds(ep: Episode, rng: np.random.Generator, keep: float = 0.7, noise: float = 0.002):
    """Per frame: a random ``keep`` fraction of the particles, jittered and shuffled."""
    out = []
    for t in range(ep.n_frames):
        n = ep.positions.shape[1]
        idx = rng.permutation(n)[: max(1, int(keep * n))]
        pts = ep.positions[t, idx] + rng.normal(0, noise, (len(idx), 3))
        out.append((pts.astype(np.float32), ep.class_id[idx]))
    return out


def write_toy_dataset(cfg: DictConfig, points_dir: Path, T: int | None = None, seed: int = 0,
                      splits: dict | None = None) -> Path:
    """Write episodes + dataset.json at ``dataset_root(cfg)`` and clouds under ``points_dir``."""
    root = dataset_root(cfg)
    rng = np.random.default_rng(seed)
    T = int(T or cfg.scale.frames)
    names = {}
    for split, count in (splits or SPLITS).items():
        names[split] = []
        for i in range(count):
            name = f"{split}_{i:04d}"
            ep = toy_episode(cfg, rng, T)
            write_episode(root / "episodes" / f"{name}.h5", ep)
            write_point_clouds(Path(points_dir) / f"{name}.h5", inferred_clouds(ep, rng), {"episode": name})
            names[split].append(name)
    meta = {"scenario": cfg.scenario.name, "classes": list(cfg.scenario.classes),
            "materials": list(cfg.scenario.materials), "shapes": list(cfg.scenario.shapes),
            "splits": names, "bounds_m": [list(map(float, b)) for b in cfg.scenario.bounds_m], "stats": {}}
    write_json_atomic(root / "dataset.json", meta)
    return root


def pseudo_inferred_clouds(cfg: DictConfig, points_dir: Path, keep: float = 0.5, seed: int = 0) -> Path:
    """Stand-in for the perception stage on any dataset of ``cfg`` (e.g. the lead's
    synthetic one): per frame a random ``keep`` of the particles, jittered and shuffled,
    plus a few points of each known shape labelled with its class (which the dynamics
    data module must drop: shape points come from the episode)."""
    from intphys.shared.dataset import DatasetIndex
    from intphys.shared.episode import read_episode

    index = DatasetIndex.from_config(cfg)
    rng = np.random.default_rng(seed)
    for split in ("train", "val", "test", "extrapolate"):
        for path in index.episode_paths(split):
            ep = read_episode(path, images=False)
            clouds = inferred_clouds(ep, rng, keep=keep)
            for t, (p, c) in enumerate(clouds):
                extra = [(ep.shapes[n]["points"][t, :3], np.full(3, index.classes.index(n), np.uint8))
                         for n in index.shapes if n in index.classes]
                clouds[t] = (np.concatenate([p, *(e[0] for e in extra)]),
                             np.concatenate([c, *(e[1] for e in extra)]))
            write_point_clouds(Path(points_dir) / f"{path.stem}.h5", clouds, {"episode": path.stem})
    return Path(points_dir)
