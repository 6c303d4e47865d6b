"""Stages ``perception`` (train the NeRF) and ``points`` (read point clouds out of it).

Caches (under the dataset root, see ``intphys.data.dataset``):

    perception/<perception key>/   best.ckpt, last.ckpt, done.json (summary of a finished run)
    points/<points key>/           <episode>.h5 per episode (all splits), summary.json

perception key = config_key(perception config without ``readout``, generation key, seed):
read-out settings do not retrain the NeRF. points key = config_key(perception key,
readout settings, grid, fps ratio, classes). A finished perception run is reused; an
interrupted one resumes from ``last.ckpt``.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import h5py
import lightning as L
import numpy as np
import torch
from hydra.errors import InstantiationException
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from intphys.config import fps_ratio, grid_extent_m, grid_resolution
from intphys.data.dataset import DatasetIndex, MissingStageOutput, SPLIT_NAMES, generation_key, write_json_atomic
from intphys.data.episode import read_episode
from intphys.data.keys import config_key
from intphys.data.multiview import MultiViewDataModule
from intphys.data.points_io import read_point_clouds, write_point_clouds
from intphys.perception.encoder import EncoderWeightsError
from intphys.perception.extract import Grid, PointExtractor
from intphys.perception.module import PerceptionModule
from intphys.perception.quality import chamfer_by_class
from intphys.training import make_trainer, resolve_accelerator, resume_checkpoint

log = logging.getLogger("intphys.perception")
DONE = "done.json"


# ---- keys and folders -----------------------------------------------------------------

def _perception_cfg(cfg: DictConfig) -> dict:
    p = OmegaConf.to_container(cfg.perception, resolve=True)
    p.pop("readout", None)
    return p


def perception_key(cfg: DictConfig) -> str:
    return config_key(_perception_cfg(cfg), generation_key(cfg), cfg.seed)


def perception_dir(cfg: DictConfig) -> Path:
    return DatasetIndex.from_config(cfg).stage_dir("perception", perception_key(cfg))


def read_grid(cfg: DictConfig) -> Grid:
    """The read-out grid of the scenario at this scale."""
    sc = cfg.scenario
    return Grid(tuple(float(c) for c in sc.grid.center_m), grid_extent_m(sc), grid_resolution(sc, cfg.scale))


def points_key(cfg: DictConfig) -> str:
    g = read_grid(cfg)
    return config_key(perception_key(cfg), cfg.perception.readout, [g.centre, g.extent, g.resolution],
                      fps_ratio(cfg.scenario, cfg.scale), list(cfg.scenario.classes))


def points_dir(cfg: DictConfig) -> Path:
    """Folder of the inferred point clouds: ``<dataset root>/points/<points key>``."""
    return DatasetIndex.from_config(cfg).stage_dir("points", points_key(cfg))


def _cmd(stage: str, cfg: DictConfig) -> str:
    return f"python run.py stage={stage} scenario={cfg.scenario.name} scale={cfg.scale.name}"


# ---- building -------------------------------------------------------------------------

def scene_box(cfg: DictConfig) -> list[list[float]]:
    """Box the field lives in: the simulation domain united with the read-out grid."""
    b = np.asarray(cfg.scenario.bounds_m, dtype=np.float64)
    g = read_grid(cfg)
    lo = np.minimum(b[0], g.origin)
    hi = np.maximum(b[1], g.origin + g.extent)
    return [lo.tolist(), hi.tolist()]


def build_parts(cfg: DictConfig) -> tuple[torch.nn.Module, torch.nn.Module, torch.nn.Module]:
    """Encoder, field and renderer from ``cfg.perception`` (sizes from the encoder and the scene)."""
    p = cfg.perception
    box = scene_box(cfg)
    try:
        encoder = instantiate(p.encoder)
    except InstantiationException as e:  # surface the weights error itself, not Hydra's wrapper
        if isinstance(e.__cause__, EncoderWeightsError):
            raise e.__cause__ from None
        raise
    field = instantiate(p.field, latent_dim=encoder.out_channels, bounds=box)
    renderer = instantiate(p.renderer, bounds=box)
    return encoder, field, renderer


def build_module(cfg: DictConfig, reference_rgb=(0.5, 0.5, 0.5)) -> PerceptionModule:
    p = cfg.perception
    encoder, field, renderer = build_parts(cfg)
    return PerceptionModule(encoder, field, renderer, optimizer=instantiate(p.optimizer),
                            scheduler=instantiate(p.scheduler) if p.get("scheduler") else None,
                            reference_rgb=reference_rgb, occupancy_voxel=read_grid(cfg).voxel, **p.module)


def build_datamodule(cfg: DictConfig, index: DatasetIndex) -> MultiViewDataModule:
    d = cfg.perception.data
    return MultiViewDataModule(index, frames_per_batch=d.frames_per_batch, rays_per_frame=d.rays_per_frame,
                               n_source=d.n_source, fg_fraction=d.fg_fraction,
                               train_frames_per_epoch=d.train_frames_per_epoch, val_frames=d.val_frames,
                               val_rays=d.val_rays, frame_stride=d.frame_stride, preload=d.preload,
                               num_workers=d.num_workers, seed=cfg.seed)


# ---- stage: perception ----------------------------------------------------------------

def run_perception(cfg: DictConfig) -> dict:
    """Train (or reuse) the perception NeRF; returns {checkpoint, key, train_time_s, val_psnr, ...}."""
    index = DatasetIndex.from_config(cfg)
    key = perception_key(cfg)
    ckpt_dir = index.stage_dir("perception", key)
    done = ckpt_dir / DONE
    if done.exists() and not cfg.trainer.fast_dev_run:
        summary = json.loads(done.read_text())
        log.info("[perception] reusing %s (val PSNR %.2f dB)", summary["checkpoint"], summary.get("val_psnr") or 0)
        return {**summary, "reused": True}
    L.seed_everything(cfg.seed, workers=True, verbose=False)
    dm = build_datamodule(cfg, index)
    dm.setup("fit")
    module = build_module(cfg, reference_rgb=dm.mean_foreground_rgb())
    t = cfg.perception.train
    trainer = make_trainer(cfg, "perception", ckpt_dir, max_epochs=t.max_epochs, monitor="val/loss",
                           max_steps=t.max_steps)
    resume = None if cfg.trainer.fast_dev_run else resume_checkpoint(ckpt_dir)
    if resume:
        log.info("[perception] resuming from %s", resume)
    t0 = time.perf_counter()
    trainer.fit(module, datamodule=dm, ckpt_path=resume)
    train_time = time.perf_counter() - t0
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("val/")}
    best = None
    if trainer.checkpoint_callback is not None:
        best = trainer.checkpoint_callback.best_model_path or trainer.checkpoint_callback.last_model_path or None
    summary = {"checkpoint": best, "key": key, "train_time_s": round(train_time, 2),
               "val_psnr": metrics.get("val/psnr"), "val_psnr_const": metrics.get("val/psnr_const"),
               "val_mask_iou": metrics.get("val/mask_iou"), "val_loss": metrics.get("val/loss"),
               "epochs": trainer.current_epoch, "steps": trainer.global_step,
               "views": dm.n_views, "train_frames": len(dm.train_set)}
    if best and not cfg.trainer.fast_dev_run:
        write_json_atomic(done, summary)
    log.info("[perception] %d steps in %.1f s; held-out-view PSNR %.2f dB (constant colour %.2f dB), mask IoU %.3f",
             summary["steps"], train_time, summary["val_psnr"] or float("nan"),
             summary["val_psnr_const"] or float("nan"), summary["val_mask_iou"] or float("nan"))
    return summary


def load_trained(cfg: DictConfig, map_location="cpu") -> tuple[torch.nn.Module, torch.nn.Module, str]:
    """Encoder and field of the finished perception run for ``cfg`` (eval mode) and its checkpoint path."""
    ckpt_dir = perception_dir(cfg)
    done = ckpt_dir / DONE
    if not done.exists():
        raise MissingStageOutput(f"no trained perception model at {ckpt_dir}. Make it with: {_cmd('perception', cfg)}")
    ckpt = json.loads(done.read_text())["checkpoint"]
    if not ckpt or not Path(ckpt).exists():
        raise MissingStageOutput(f"perception checkpoint {ckpt} is missing. Make it with: {_cmd('perception', cfg)}")
    module = build_module(cfg)
    state = torch.load(ckpt, map_location=map_location, weights_only=False)["state_dict"]
    module.load_state_dict(state)
    module.eval()
    return module.encoder, module.field, str(ckpt)


# ---- stage: points --------------------------------------------------------------------

def make_extractor(cfg: DictConfig, index: DatasetIndex) -> PointExtractor:
    r = cfg.perception.readout
    classes = index.classes
    return PointExtractor(grid=read_grid(cfg), classes=tuple(range(1, len(classes))), n_classes=len(classes),
                          fps_ratio=fps_ratio(cfg.scenario, cfg.scale), threshold=float(r.threshold),
                          carve=bool(r.carve), dilate_px=int(r.dilate_px), block=int(r.block),
                          frames_per_encode=int(r.frames_per_encode),
                          occluder_threshold=float(r.occluder_threshold), min_views=int(r.min_views))


def checkpoint_stamp(checkpoint: str) -> str:
    """Path plus modification time: a retrained model under the same key is a new model."""
    return f"{checkpoint}@{Path(checkpoint).stat().st_mtime_ns}"


def _points_file_ok(path: Path, stamp: str) -> bool:
    if not path.exists():
        return False
    try:
        with h5py.File(path, "r") as f:
            return bool(f.attrs.get("complete", False)) and f.attrs.get("checkpoint_stamp") == stamp
    except OSError:
        return False


def _split_means(values: dict[str, dict[str, list[float]]]) -> dict[str, dict[str, float]]:
    """{split: {class: [per-frame values]}} -> {split: {class: mean}} (empty lists left out)."""
    return {s: {c: float(np.mean(v)) for c, v in d.items() if v} for s, d in values.items()}


def run_points(cfg: DictConfig) -> dict:
    """Read labelled point clouds for every frame of every episode (all splits); Chamfer vs. particles."""
    index = DatasetIndex.from_config(cfg)
    encoder, field, ckpt = load_trained(cfg)
    device = "cuda" if resolve_accelerator(str(cfg.device)) == "gpu" else "cpu"
    encoder, field = encoder.to(device), field.to(device)
    out_dir = points_dir(cfg)
    out_dir.mkdir(parents=True, exist_ok=True)
    extractor = make_extractor(cfg, index)
    classes = index.classes
    pkey = points_key(cfg)
    stamp = checkpoint_stamp(ckpt)
    n_frames, n_extracted, n_timed, empty, extract_time = 0, 0, 0, 0, 0.0
    chamfer: dict[str, dict[str, list[float]]] = {}
    dense_chamfer: dict[str, dict[str, list[float]]] = {}
    skipped: dict[str, dict[str, int]] = {}
    for split in SPLIT_NAMES:
        for path in index.episode_paths(split):
            target = out_dir / path.name
            reuse = _points_file_ok(target, stamp)
            ep = read_episode(path, images=not reuse)     # a reused file needs only the particles
            if reuse:
                clouds, attrs = read_point_clouds(target)
                # Reused files carry the time their read-out took, so the summary keeps it.
                took = attrs.get("extract_time_s")
                dense = json.loads(attrs.get("chamfer_before_fps", "{}"))
            else:
                t0 = time.perf_counter()
                frames = extractor.episode(encoder, field, ep.images, ep.masks, ep.intrinsics, ep.extrinsics,
                                           device=device)
                took = time.perf_counter() - t0
                n_extracted += len(frames)
                clouds = [(fc.points, fc.class_id) for fc in frames]
                dense = chamfer_by_class([fc.dense for fc in frames], ep, classes, extractor.grid)[0]
                write_point_clouds(target, clouds, {
                    "episode": path.stem, "split": split, "perception_key": perception_key(cfg),
                    "points_key": pkey, "checkpoint": ckpt, "checkpoint_stamp": stamp, "classes": classes,
                    "threshold": extractor.threshold, "occupancy": "1 - exp(-sigma * voxel)",
                    "voxel_m": extractor.grid.voxel, "grid_resolution": extractor.grid.resolution,
                    "fps_ratio": extractor.fps_ratio, "carved": extractor.carve, "min_views": extractor.min_views,
                    "extract_time_s": took, "chamfer_before_fps": json.dumps(dense)})
            if took is not None:
                extract_time += float(took)
                n_timed += len(clouds)
            n_frames += len(clouds)
            for t, (pts, _) in enumerate(clouds):
                if len(pts) == 0:
                    empty += 1
                    log.warning("[points] episode %s frame %d: no point has occupancy > %.2f; empty cloud",
                                path.stem, t, extractor.threshold)
            values, skips = chamfer_by_class(clouds, ep, classes, extractor.grid)
            for name, v in values.items():
                chamfer.setdefault(split, {}).setdefault(name, []).extend(v)
                skipped.setdefault(split, {})[name] = skipped.get(split, {}).get(name, 0) + skips[name]
            for name, v in dense.items():
                dense_chamfer.setdefault(split, {}).setdefault(name, []).extend(v)
    chamfer_mean = _split_means(chamfer)
    summary = {"points_dir": str(out_dir), "key": pkey, "checkpoint": ckpt,
               "time_per_frame_s": extract_time / n_timed if n_timed else None,
               "n_frames": n_frames, "n_extracted": n_extracted, "empty_frames": empty,
               "chamfer": chamfer_mean, "chamfer_skipped_frames": skipped,
               "chamfer_before_fps": _split_means(dense_chamfer),
               "chamfer_definition": "0.5 * (mean nearest distance both ways), metres, truth cropped to the grid"}
    write_json_atomic(out_dir / "summary.json", summary)
    tpf = summary["time_per_frame_s"]
    timing = "-" if tpf is None else f"{tpf:.3f}" + ("" if n_extracted else " (stored)")
    log.info("[points] %d frames (%d extracted, %s s/frame), %d empty; Chamfer (m): %s", n_frames, n_extracted,
             timing, empty, chamfer_mean)
    return summary
