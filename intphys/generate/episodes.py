"""stage=generate: simulate, check, render and store every episode of a dataset.

Resumable: finished episodes (complete HDF5 files) are kept and skipped; a half-written
one exists only as ``*.h5.tmp`` and is redone. ``dataset.json`` is written last, so a
dataset without it is unfinished. Each episode is checked before it is stored
(``intphys.generate.stability``) and re-simulated with more substeps when it fails.
Glossary: T frames, V views, N particles, M shape surface points, C cubes.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from intphys.generate.geometry import cube_points, quat_to_matrix, sample_box_surfaces, transform
from intphys.generate.raycast import MultiViewRenderer, boxes_mesh, spheres_mesh
from intphys.shared.config import render_opacity
from intphys.generate.scenes import SettingSpec, make_scene, shape_poses
from intphys.generate.stability import check_episode
from intphys.shared.cameras import camera_rig
from intphys.shared.config import n_views, settle_frames
from intphys.shared.dataset import dataset_root, generation_key, write_json_atomic
from intphys.shared.episode import CorruptEpisodeError, Episode, read_attrs, write_episode

log = logging.getLogger(__name__)


def episode_name(setting: str, index: int) -> str:
    return f"{setting}_{index:04d}"


def episode_seed(seed: int, setting_index: int, index: int) -> np.random.SeedSequence:
    """Independent, reproducible random stream per episode."""
    return np.random.SeedSequence([seed, setting_index, index])


def make_engine(cfg: DictConfig, spec: SettingSpec):
    if cfg.generate.engine == "analytic":
        from intphys.generate.analytic import AnalyticSetting

        return AnalyticSetting(spec)
    from intphys.generate.engine import GenesisSetting

    device = "cuda" if cfg.device in ("cuda", "auto") and _cuda() else "cpu"
    return GenesisSetting(spec, device=device, seed=int(cfg.data_seed))


def _cuda() -> bool:
    import torch

    return torch.cuda.is_available()


@dataclass
class EpisodeOutcome:
    name: str
    status: str                      # generated | skipped | failed
    attempts: int = 0
    sim_time_s: float = 0.0
    sim_frames: int = 0
    render_time_s: float = 0.0
    bytes: int = 0
    stability: dict = field(default_factory=dict)


def assemble_episode(cfg: DictConfig, spec: SettingSpec, ep, sim, renderer: MultiViewRenderer,
                     rng: np.random.Generator) -> tuple[Episode, float]:
    """Turn raw simulator state into a stored ``Episode`` (ground truth + renders).

    Returns the episode and the rendering wall time (seconds)."""
    scale = cfg.scale
    T = sim.particles.shape[0]
    p = spec.particles
    positions = [sim.particles]
    class_id = [np.full(sim.particles.shape[1], p.class_id, np.uint8)]
    cube_local = None
    if spec.cubes is not None and spec.cubes.count:
        cube_local = cube_points(spec.cubes.size, p.size)
        R = quat_to_matrix(sim.cube_quat)                       # (T, C, 3, 3)
        pts = np.einsum("tcij,kj->tcki", R, cube_local) + sim.cube_pos[:, :, None, :]
        positions.append(pts.reshape(T, -1, 3).astype(np.float32))
        class_id.append(np.full(pts.shape[1] * pts.shape[2], spec.cubes.class_id, np.uint8))
    shapes, poses = {}, {}
    for s in spec.shapes:
        pose = shape_poses(s, ep.q.get(s.name), T)
        local = sample_box_surfaces(s.boxes, int(scale.shape_points), rng)
        pts = np.stack([transform(local, pose[t]) for t in range(T)])
        shapes[s.name] = {"pose": pose.astype(np.float32), "points": pts.astype(np.float32)}
        poses[s.name] = pose
    V, res = renderer.K.shape[0], renderer.W
    images = np.zeros((T, V, res, res, 3), np.uint8)
    masks = np.zeros((T, V, res, res), np.uint8)
    depth = np.zeros((T, V, res, res), np.float32)
    t0 = time.perf_counter()
    for t in range(T):
        meshes = [spheres_mesh(sim.particles[t], 0.6 * p.size, p.class_id)]
        for k in range(sim.cube_pos.shape[1]):
            h = np.full((1, 3), spec.cubes.size / 2, np.float32)
            meshes.append(boxes_mesh(sim.cube_pos[t, k][None].astype(np.float32), h,
                                     quat_to_matrix(sim.cube_quat[t, k]), spec.cubes.class_id))
        for s in spec.shapes:
            R = quat_to_matrix(poses[s.name][t, 3:])
            centres = (s.boxes[:, 0] @ R.T + poses[s.name][t, :3]).astype(np.float32)
            meshes.append(boxes_mesh(centres, s.boxes[:, 1].astype(np.float32), R, s.class_id))
        images[t], masks[t], depth[t] = renderer.render(meshes)
    render_time = time.perf_counter() - t0
    episode = Episode(images=images, masks=masks, depth=depth, intrinsics=renderer.K.astype(np.float32),
                      extrinsics=renderer.E.astype(np.float32), positions=np.concatenate(positions, 1),
                      class_id=np.concatenate(class_id), shapes=shapes, actions=ep.actions.astype(np.float32))
    return episode, render_time


def container_walls(spec: SettingSpec, episode: Episode) -> list[tuple[np.ndarray, np.ndarray]]:
    """(boxes, poses) of the shapes liquid could leak through (containers)."""
    return [(s.boxes, episode.shapes[s.name]["pose"]) for s in spec.shapes if s.container]


def generate_dataset(cfg: DictConfig) -> dict:
    """Generate (or finish) the dataset the config describes, in this process; return its
    summary. ``intphys.generate.pool`` runs the same settings in parallel processes."""
    t_start = time.perf_counter()
    names = list(cfg.scenario.settings)
    bar = tqdm(total=len(names) * int(cfg.scale.trajectories_per_setting),
               desc=f"generate {cfg.scenario.name}/{cfg.scale.name}", unit="episode")
    outcomes, settings_meta = generate_settings(cfg, names, on_episode=lambda _name: bar.update())
    bar.close()
    summary = finish_dataset(cfg, outcomes, settings_meta, time.perf_counter() - t_start)
    print_summary(summary)
    return summary


def setting_stored(cfg: DictConfig, setting: str) -> bool:
    """Whether every trajectory of ``setting`` is on disk (``generate_settings`` would then
    only check the files and build no engine)."""
    ep_dir = dataset_root(cfg) / "episodes"
    return all((ep_dir / f"{episode_name(setting, i)}.h5").exists()
               for i in range(int(cfg.scale.trajectories_per_setting)))


def generate_settings(cfg: DictConfig, settings: list[str],
                      on_episode=None) -> tuple[list[EpisodeOutcome], dict[str, dict]]:
    """Simulate, check, render and store every episode of ``settings`` (names of
    ``scenario.settings``), each setting on a freshly built engine and its trajectories in
    order, so an episode does not depend on which settings ran before it in the process.
    Finished episodes are reused. ``on_episode(name)`` is called after each one.
    Returns the outcomes and each setting's metadata (dataset.json's ``settings``)."""
    sc, scale, gen = cfg.scenario, cfg.scale, cfg.generate
    ep_dir = dataset_root(cfg) / "episodes"
    ep_dir.mkdir(parents=True, exist_ok=True)
    T = int(scale.frames)
    K, E = camera_rig(sc.cameras, n_views(scale, sc), int(scale.resolution))
    renderer = MultiViewRenderer(K, E, int(scale.resolution), int(scale.resolution), list(sc.classes),
                                 opacity=render_opacity(sc))
    outcomes: list[EpisodeOutcome] = []
    settings_meta = {}
    scene = make_scene(sc)
    order = list(sc.settings)
    for setting in settings:
        s_idx = order.index(setting)    # the episode seeds depend on the setting's place in the scene
        engine, engine_mult = None, None
        spec = scene.build_setting(scale, setting, substep_multiplier=gen.substep_multiplier * scale.substep_factor)
        settings_meta[setting] = {"split": sc.settings[setting].split, "params": OmegaConf.to_container(
            sc.settings[setting]), "substeps": spec.substeps, "solver": spec.solver,
            "particles": spec.particles.n, "build_time_s": 0.0}
        for i in range(int(scale.trajectories_per_setting)):
            name = episode_name(setting, i)
            path = ep_dir / f"{name}.h5"
            if path.exists():
                try:
                    read_attrs(path)
                except CorruptEpisodeError as e:
                    raise CorruptEpisodeError(f"{e}. Delete {path} to regenerate it.") from e
                outcomes.append(EpisodeOutcome(name, "skipped", bytes=path.stat().st_size))
                if on_episode:
                    on_episode(name)
                continue
            out = EpisodeOutcome(name, "failed")
            mult = 1.0
            for attempt in range(int(gen.max_retries) + 1):
                if engine is None or engine_mult != mult:
                    spec = scene.build_setting(scale, setting,
                                               substep_multiplier=gen.substep_multiplier * scale.substep_factor * mult)
                    engine, engine_mult = make_engine(cfg, spec), mult
                    settings_meta[setting]["build_time_s"] += engine.build_time_s
                # The same random stream on every attempt: only the step size changes.
                rng = np.random.default_rng(episode_seed(int(cfg.data_seed), s_idx, i))
                ep = scene.sample_episode(spec, rng, T, speed_factor=float(gen.speed_factor))
                sim = engine.run(ep, settle_frames=settle_frames(cfg))
                episode, render_time = assemble_episode(cfg, spec, ep, sim, renderer, rng)
                report = check_episode(sim.particles, spec.dt, spec.bounds, spec.particles.size,
                                       container_walls(spec, episode), gen.checks, engine.n_particles)
                out.attempts = attempt + 1
                out.sim_time_s += sim.wall_time_s
                out.sim_frames += T
                out.render_time_s += render_time
                out.stability = {**report.as_dict(), "substeps": spec.substeps}
                if report.ok:
                    episode.attrs = episode_attrs(cfg, spec, setting, name, i, out, sim.wall_time_s)
                    write_episode(path, episode)
                    out.status, out.bytes = "generated", path.stat().st_size
                    break
                log.warning("%s attempt %d failed the stability checks (%s) at %d substeps%s", name, attempt + 1,
                            report.reason, spec.substeps,
                            "; retrying with 2x substeps" if attempt < gen.max_retries else "")
                mult *= 2.0
            if out.status == "failed" and gen.strict:
                raise RuntimeError(f"episode {name} failed the stability checks after {out.attempts} attempts: "
                                   f"{out.stability['reason']}")
            outcomes.append(out)
            if on_episode:
                on_episode(name)
    return outcomes, settings_meta


def finish_dataset(cfg: DictConfig, outcomes: list[EpisodeOutcome], settings_meta: dict[str, dict],
                   wall_time_s: float) -> dict:
    """Write dataset.json (splits, statistics, settings) once every setting is done, in
    the scene's setting order whatever order they ran in; return the summary."""
    order = list(cfg.scenario.settings)
    rank = {name: k for k, name in enumerate(order)}
    outcomes = sorted(outcomes, key=lambda o: (rank[o.name.rsplit("_", 1)[0]], o.name))
    settings_meta = {k: settings_meta[k] for k in order if k in settings_meta}
    root = dataset_root(cfg)
    write_json_atomic(root / "dataset.json", dataset_meta(cfg, root, outcomes, settings_meta))
    return summarise(cfg, root, outcomes, wall_time_s)


def episode_attrs(cfg, spec: SettingSpec, setting: str, name: str, index: int, out: EpisodeOutcome,
                  sim_time: float) -> dict:
    sc = cfg.scenario
    return {
        "scenario": sc.name, "setting": setting, "name": name, "index": index,
        "split": sc.settings[setting].split, "seed": int(cfg.data_seed), "dt": spec.dt, "unit_m": float(sc.unit_m),
        "classes": list(sc.classes), "materials": list(sc.materials), "shapes": [s.name for s in spec.shapes],
        "params": spec.params,
        "sim": {**spec.solver, "substeps": spec.substeps, "n_particles": spec.particles.n,
                "attempts": out.attempts, "wall_time_s": sim_time, "stability": out.stability,
                "engine": cfg.generate.engine},
    }


def assign_splits(cfg: DictConfig, names_by_setting: dict[str, list[str]]) -> dict[str, list[str]]:
    """Seeded per-setting split of interpolate trajectories (train / test), a validation
    subset held out of train, and every extrapolate trajectory as test-only."""
    gen = cfg.generate
    rng = np.random.default_rng(np.random.SeedSequence([int(cfg.data_seed), 7919]))
    splits = {"train": [], "val": [], "test": [], "extrapolate": []}
    for setting, names in names_by_setting.items():
        names = sorted(names)
        if cfg.scenario.settings[setting].split == "extrapolate":
            splits["extrapolate"] += names
            continue
        order = [names[i] for i in rng.permutation(len(names))]
        n_train = int(round(gen.train_fraction * len(order)))
        if len(order) >= 2:
            n_train = min(max(n_train, 1), len(order) - 1)  # keep at least one test trajectory
        splits["train"] += order[:n_train]
        splits["test"] += order[n_train:]
    train = sorted(splits["train"])
    n_val = int(np.ceil(gen.val_fraction * len(train))) if len(train) >= 2 and gen.val_fraction > 0 else 0
    val = set(rng.choice(train, size=n_val, replace=False).tolist()) if n_val else set()
    splits["val"] = sorted(val)
    splits["train"] = [n for n in train if n not in val]
    splits["test"] = sorted(splits["test"])
    return splits


def dataset_meta(cfg: DictConfig, root: Path, outcomes: list[EpisodeOutcome], settings_meta: dict) -> dict:
    sc = cfg.scenario
    stored = [o.name for o in outcomes if o.status != "failed"]
    by_setting: dict[str, list[str]] = {}
    for n in stored:
        by_setting.setdefault(n.rsplit("_", 1)[0], []).append(n)
    splits = assign_splits(cfg, by_setting)
    return {
        "scenario": sc.name, "scale": cfg.scale.name, "key": generation_key(cfg),
        "classes": list(sc.classes), "materials": list(sc.materials), "shapes": list(sc.shapes),
        "unit_m": float(sc.unit_m), "frame_dt": float(sc.frame_dt), "frames": int(cfg.scale.frames),
        "bounds_m": [list(map(float, b)) for b in sc.bounds_m],
        "splits": splits, "settings": settings_meta,
        "stats": train_statistics(root, splits["train"] or stored),
        "failed": [o.name for o in outcomes if o.status == "failed"],
        "config": OmegaConf.to_container(cfg.scenario, resolve=True),
        "generate": OmegaConf.to_container(cfg.generate, resolve=True),
    }


def train_statistics(root: Path, names: list[str]) -> dict:
    """Normalisation statistics from training episodes' ground truth (per-frame
    displacements, metres per frame) and their shapes' surface-point displacements."""
    from intphys.shared.episode import read_episode

    disp, shape_disp, pos = [], [], []
    for n in names:
        ep = read_episode(root / "episodes" / f"{n}.h5", images=False)
        disp.append(np.diff(ep.positions, axis=0).reshape(-1, 3))
        pos.append(ep.positions.reshape(-1, 3))
        for s in ep.shapes.values():
            shape_disp.append(np.diff(s["points"], axis=0).reshape(-1, 3))
    if not disp:
        return {}
    d, p = np.concatenate(disp), np.concatenate(pos)
    sd = np.concatenate(shape_disp) if shape_disp else np.zeros((1, 3))
    return {
        "displacement_mean": d.mean(0).tolist(), "displacement_std": d.std(0).tolist(),
        "shape_displacement_mean": sd.mean(0).tolist(), "shape_displacement_std": sd.std(0).tolist(),
        "position_mean": p.mean(0).tolist(), "position_std": p.std(0).tolist(),
        "position_min": p.min(0).tolist(), "position_max": p.max(0).tolist(),
    }


def summarise(cfg: DictConfig, root: Path, outcomes: list[EpisodeOutcome], wall: float) -> dict:
    done = [o for o in outcomes if o.status == "generated"]
    frames = sum(o.sim_frames for o in done)
    return {
        "root": str(root),
        "generated": len(done),
        "skipped": sum(o.status == "skipped" for o in outcomes),
        "failed": [o.name for o in outcomes if o.status == "failed"],
        "retried": [o.name for o in outcomes if o.attempts > 1],
        "sim_frames_per_s": frames / max(sum(o.sim_time_s for o in done), 1e-9) if done else None,
        "render_ms_per_frame": 1000 * sum(o.render_time_s for o in done) / max(frames, 1) if done else None,
        "bytes_per_episode": float(np.mean([o.bytes for o in outcomes if o.bytes])) if outcomes else 0.0,
        "wall_time_s": wall,
        "max_speed_m_s": max((o.stability.get("max_speed_m_s", 0.0) for o in done), default=None),
    }


def print_summary(s: dict) -> None:
    fmt = lambda v, f: "-" if v is None else format(v, f)  # noqa: E731
    print(f"\n[generate] dataset: {s['root']}")
    print(f"  episodes generated {s['generated']}, reused {s['skipped']}, retried {len(s['retried'])}, "
          f"failed {len(s['failed'])}{' ' + str(s['failed']) if s['failed'] else ''}")
    print(f"  simulation {fmt(s['sim_frames_per_s'], '.2f')} frames/s | rendering "
          f"{fmt(s['render_ms_per_frame'], '.1f')} ms/frame | {s['bytes_per_episode'] / 1e6:.2f} MB/episode | "
          f"max particle speed {fmt(s['max_speed_m_s'], '.2f')} m/s | {s['wall_time_s']:.1f} s")
