"""The perception stage: train the pixelNeRF-style field on the multi-view images.

Cache (under the dataset root, see ``intphys.shared.dataset``):

    perception/<perception key>/   best.ckpt, last.ckpt, done.json (summary of a finished run)

perception key = config_key(perception config without ``readout``, generation key, seed):
read-out settings (the points stage, ``intphys.points.stage``) do not retrain the NeRF.
A finished run is reused; an interrupted one resumes from ``last.ckpt``.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import lightning as L
import numpy as np
import torch
from hydra.errors import InstantiationException
from hydra.utils import instantiate
from omegaconf import DictConfig

from intphys.perception.data import MultiViewDataModule
from intphys.perception.encoder import EncoderWeightsError
from intphys.perception.module import PerceptionModule
from intphys.shared.config import grid_extent_m, grid_voxel_m
from intphys.shared.dataset import DatasetIndex, MissingStageOutput, make_command, write_json_atomic
from intphys.shared.locks import key_lock
from intphys.shared.paths import perception_dir, perception_key, recorded_file
from intphys.shared.training import load_checkpoint, make_trainer, resume_checkpoint, save_fast_dev_run

log = logging.getLogger("intphys.perception")
DONE = "done.json"


# ---- building -------------------------------------------------------------------------

def scene_box(cfg: DictConfig) -> list[list[float]]:
    """Box the field lives in: the simulation domain united with the read-out grid."""
    b = np.asarray(cfg.scenario.bounds_m, dtype=np.float64)
    extent = grid_extent_m(cfg.scenario)   # the points stage's read-out cube (points.stage.read_grid)
    origin = np.asarray(cfg.scenario.grid.center_m, dtype=np.float64) - extent / 2
    lo = np.minimum(b[0], origin)
    hi = np.maximum(b[1], origin + extent)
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
    """``perception.module`` (``_target_``) with its parts, optimizer / scheduler factories,
    the data's mean foreground colour and the read-out voxel."""
    p = cfg.perception
    encoder, field, renderer = build_parts(cfg)
    make = instantiate(p.module, _partial_=True)     # objects are passed after, not through the config
    return make(encoder, field, renderer, optimizer=instantiate(p.optimizer),
                scheduler=instantiate(p.scheduler) if p.get("scheduler") else None,
                reference_rgb=tuple(reference_rgb), occupancy_voxel=grid_voxel_m(cfg.scenario, cfg.scale))


def build_datamodule(cfg: DictConfig, index: DatasetIndex) -> MultiViewDataModule:
    """``perception.data`` (``_target_``) on the dataset ``index``."""
    return instantiate(cfg.perception.data, _partial_=True)(index, seed=int(cfg.seed))


# ---- stage: perception ----------------------------------------------------------------

def run(cfg: DictConfig) -> dict:
    """Train (or reuse) the perception NeRF; returns {checkpoint, key, train_time_s, val_psnr, ...}."""
    index = DatasetIndex.from_config(cfg)
    key = perception_key(cfg)
    ckpt_dir = index.stage_dir("perception", key)
    with key_lock(ckpt_dir, f"[perception] {key}"):   # a job training the same model: wait, then reuse it
        return _train_or_reuse(cfg, index, key, ckpt_dir)


def _train_or_reuse(cfg: DictConfig, index: DatasetIndex, key: str, ckpt_dir: Path) -> dict:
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
                           max_steps=-1 if t.max_steps is None else int(t.max_steps))
    resume = None if cfg.trainer.fast_dev_run else resume_checkpoint(ckpt_dir)
    if resume:
        log.info("[perception] resuming from %s", resume)
    t0 = time.perf_counter()
    trainer.fit(module, datamodule=dm, ckpt_path=resume)
    train_time = time.perf_counter() - t0
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("val/")}
    best = None
    if cfg.trainer.fast_dev_run:
        best = save_fast_dev_run(trainer, ckpt_dir)
    elif trainer.checkpoint_callback is not None:
        best = trainer.checkpoint_callback.best_model_path or trainer.checkpoint_callback.last_model_path or None
    summary = {"checkpoint": best, "key": key, "train_time_s": round(train_time, 2),
               "val_psnr": metrics.get("val/psnr"), "val_psnr_const": metrics.get("val/psnr_const"),
               "val_mask_iou": metrics.get("val/mask_iou"), "val_loss": metrics.get("val/loss"),
               "epochs": trainer.current_epoch, "steps": trainer.global_step,
               "views": dm.n_views, "train_frames": len(dm.train_set),
               "torch_threads": torch.get_num_threads()}
    if best:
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
        raise MissingStageOutput(f"no trained perception model at {ckpt_dir}. Make it with: {make_command('perception', cfg)}")
    ckpt = json.loads(done.read_text())["checkpoint"]
    ckpt = str(recorded_file(ckpt, ckpt_dir)) if ckpt else ckpt
    if not ckpt or not Path(ckpt).exists():
        raise MissingStageOutput(f"perception checkpoint {ckpt} is missing. Make it with: {make_command('perception', cfg)}")
    module = build_module(cfg)
    state = load_checkpoint(ckpt, map_location)["state_dict"]
    module.load_state_dict(state)
    module.eval()
    return module.encoder, module.field, str(ckpt)




