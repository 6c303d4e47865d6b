"""``python run.py stage=dynamics baseline=nerf_dy``: train NeRF-dy; ``load`` it for the evaluation.

Outputs, under ``<dataset>/dynamics/<key>/`` (the dynamics key with source ``images``):
``nerf_dy.pt`` (the whole model: its config and weights), ``forward_curve.csv`` (phase
2's validation curve) and ``summary.json``. The autoencoder (phase 1) has a folder of its
own, ``<dataset>/dynamics/autoencoder-<key>/`` (``paths.autoencoder_key``: the same key
without the forward model's training and the read-out thresholds), with its Lightning
checkpoints (``best.ckpt``, ``last.ckpt``: an interrupted run resumes there) and
``autoencoder.json`` once it is done, so runs that differ only in phase 2 share one.
Finished keys are reused; a job that needs a key another job is writing waits for it
(``shared.locks``).
"""

from __future__ import annotations

import csv
import json
import logging
import time
from pathlib import Path

import lightning as L
import torch
from omegaconf import DictConfig

from intphys.dynamics.nerf_dy.model import NerfDy
from intphys.dynamics.nerf_dy.readout import NerfDyPredictor, Readout, choose_threshold
from intphys.dynamics.nerf_dy.train import AutoencoderModule, LatentEpisode, encode_episode, train_forward
from intphys.perception.data import MultiViewDataModule
from intphys.perception.stage import scene_box
from intphys.points.stage import read_grid
from intphys.shared.config import grid_voxel_m, n_views
from intphys.shared.dataset import DatasetIndex, write_json_atomic
from intphys.shared.episode import open_episode
from intphys.shared.locks import key_lock
from intphys.shared.materials import class_materials
from intphys.shared.paths import autoencoder_key, dynamics_key, recorded_file
from intphys.shared.training import load_checkpoint, make_trainer, resume_checkpoint, save_fast_dev_run

log = logging.getLogger("intphys.dynamics")
SOURCE_KEY = "images"
MODEL_FILE = "nerf_dy.pt"
AUTOENCODER_DONE = "autoencoder.json"


def model_config(cfg: DictConfig, index: DatasetIndex) -> dict:
    """The plain-dict config ``NerfDy`` is rebuilt from (stored in ``nerf_dy.pt``)."""
    n = cfg.dynamics.nerf_dy
    with open_episode(index.episode_paths("train")[0]) as f:
        shape_points = [int(f[f"shapes/{s}/points"].shape[1]) for s in index.shapes]
    return {"latent": int(n.latent), "encoder_channels": [int(c) for c in n.encoder_channels],
            "field": {k: (float(v) if isinstance(v, float) else int(v)) for k, v in n.field.items()},
            "forward": {k: int(v) for k, v in n.forward.items()},
            "bounds": scene_box(cfg), "n_classes": len(index.classes), "shape_points": shape_points,
            "n_anchors": int(n.n_anchors), "frame_stride": int(cfg.dynamics.frame_stride),
            "classes": list(index.classes), "shapes": list(index.shapes)}


def free_class_ids(classes: list[str], materials: list[str]) -> tuple[int, ...]:
    """Dataset class ids of the free materials (what the decoder's clouds keep)."""
    return tuple(i for i, kind in enumerate(class_materials(classes, materials)) if kind >= 0)


def run(cfg: DictConfig) -> dict:
    """Train (or reuse) NeRF-dy for ``cfg``; returns the summary (module docstring)."""
    index = DatasetIndex.from_config(cfg)
    key = dynamics_key(cfg, SOURCE_KEY)
    out_dir = index.stage_dir("dynamics", key)
    with key_lock(out_dir, f"NeRF-dy {key}"):
        return _train_or_reuse(cfg, index, key, out_dir)


def _train_or_reuse(cfg: DictConfig, index: DatasetIndex, key: str, out_dir: Path) -> dict:
    summary_path = out_dir / "summary.json"
    fast = bool(cfg.trainer.fast_dev_run)
    if summary_path.exists() and not fast:
        log.info("NeRF-dy %s already trained: %s", key, out_dir)
        return json.loads(summary_path.read_text())
    n = cfg.dynamics.nerf_dy
    L.seed_everything(cfg.seed, workers=True)
    out_dir.mkdir(parents=True, exist_ok=True)
    ae_dir = index.stage_dir("dynamics", autoencoder_key(cfg, SOURCE_KEY))
    with key_lock(ae_dir, f"NeRF-dy autoencoder {ae_dir.name}"):
        model, ae = train_autoencoder(cfg, index, NerfDy(model_config(cfg, index)), ae_dir, fast)

    t1 = time.perf_counter()
    f = n.forward_training
    train_eps = [encode_episode(model, p, list(index.shapes)) for p in index.episode_paths("train")]
    val_eps = [encode_episode(model, p, list(index.shapes)) for p in index.episode_paths("val")]
    # Tiny datasets may lack val episodes: the threshold is then read on a training episode.
    threshold, threshold_scores = readout_threshold(model, cfg, index, val_eps or train_eps[:1])
    model.config["threshold"] = threshold
    fwd = train_forward(model, train_eps, val_eps, steps=2 if fast else int(f.steps), horizon=int(f.horizon),
                        batch_size=int(f.batch_size), lr=float(f.lr), val_every=int(f.val_every), seed=int(cfg.seed),
                        latent_noise=float(f.latent_noise), weight_decay=float(f.weight_decay))
    fwd_time = time.perf_counter() - t1
    with (out_dir / "forward_curve.csv").open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["step", "train_loss", "val_error", "copy_last_error"])
        w.writeheader()
        w.writerows(fwd["curve"])
    checkpoint = out_dir / MODEL_FILE
    torch.save({"config": model.config, "state_dict": model.state_dict()}, checkpoint)
    summary = {"key": key, "baseline": "nerf_dy", "checkpoint": str(checkpoint), **ae,
               "train_time_s": ae["autoencoder_time_s"] + fwd_time, "forward_time_s": fwd_time,
               "forward_val_error": fwd["val_error"], "forward_copy_last_error": fwd["copy_last_error"],
               "forward_best_step": fwd["best_step"], "readout_threshold": threshold,
               "readout_threshold_chamfer": {str(k): v for k, v in threshold_scores.items()},
               "materials": index.materials, "source": SOURCE_KEY,
               "avg_neighbours": None, "torch_threads": torch.get_num_threads()}
    write_json_atomic(summary_path, summary)
    log.info("NeRF-dy: autoencoder %d steps in %.1f s (val PSNR %.2f dB, class accuracy %.3f); forward model "
             "latent error %.4f against copy-last's %.4f (validation, whole episodes)", summary["steps"],
             summary["autoencoder_time_s"],
             summary["val_psnr"] or float("nan"), summary["val_class_accuracy"] or float("nan"),
             fwd["val_error"], fwd["copy_last_error"])
    return summary


def train_autoencoder(cfg: DictConfig, index: DatasetIndex, model: NerfDy, out_dir: Path,
                      fast: bool) -> tuple[NerfDy, dict]:
    """Phase 1 with Lightning (checkpoints and resume in ``out_dir``); returns the model at
    its best validation loss (eval mode) and the summary's autoencoder entries. A finished
    autoencoder (``autoencoder.json`` in ``out_dir``) is loaded, not trained again."""
    done = out_dir / AUTOENCODER_DONE
    if done.exists() and not fast:
        ae = json.loads(done.read_text())
        ae["autoencoder_checkpoint"] = str(recorded_file(ae["autoencoder_checkpoint"], out_dir))
        state = load_checkpoint(ae["autoencoder_checkpoint"])["state_dict"]
        model.load_state_dict({k.removeprefix("model."): v for k, v in state.items() if k.startswith("model.")})
        log.info("NeRF-dy autoencoder reused: %s", ae["autoencoder_checkpoint"])
        return model.eval(), {**ae, "autoencoder_reused": True}
    ae_summary = _fit_autoencoder(cfg, index, model, out_dir, fast)
    if not fast:
        write_json_atomic(done, ae_summary)
    return model.eval(), ae_summary


def _fit_autoencoder(cfg: DictConfig, index: DatasetIndex, model: NerfDy, out_dir: Path, fast: bool) -> dict:
    n = cfg.dynamics.nerf_dy
    ae = n.autoencoder
    dm = MultiViewDataModule(index, frames_per_batch=int(ae.frames_per_batch), rays_per_frame=int(ae.rays_per_frame),
                             n_source=n_views(cfg.scale, cfg.scenario), fg_fraction=float(ae.fg_fraction),
                             train_frames_per_epoch=int(ae.frames_per_epoch), val_frames=int(ae.val_frames),
                             val_rays=int(ae.rays_per_frame), preload=True, num_workers=0, seed=int(cfg.seed))
    module = AutoencoderModule(model, lr=float(ae.lr), n_samples=int(n.n_samples),
                               occupancy_voxel=grid_voxel_m(cfg.scenario, cfg.scale),
                               rgb_weight=float(ae.rgb_weight), class_weight=float(ae.class_weight),
                               occupancy_weight=float(ae.occupancy_weight),
                               occupancy_solid_weight=float(ae.occupancy_solid_weight))
    trainer = make_trainer(cfg, "nerf_dy", out_dir, max_epochs=10**6, monitor="val/loss", max_steps=int(ae.max_steps))
    t0 = time.perf_counter()
    trainer.fit(module, datamodule=dm, ckpt_path=None if fast else resume_checkpoint(out_dir))
    took = time.perf_counter() - t0
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items() if v.numel() == 1}
    best = save_fast_dev_run(trainer, out_dir) if fast else (trainer.checkpoint_callback.best_model_path
                                                             or str(out_dir / "last.ckpt"))
    module.load_state_dict(load_checkpoint(best)["state_dict"])
    if "val/loss" not in metrics and not fast:     # resumed at its step budget: nothing was validated
        metrics = {k: float(v) for k, v in trainer.validate(module, datamodule=dm, verbose=False)[0].items()}
    return {
        "autoencoder_checkpoint": best, "autoencoder_time_s": took, "steps": trainer.global_step,
        "epochs": trainer.current_epoch, "val_loss": metrics.get("val/loss"), "val_psnr": metrics.get("val/psnr"),
        "val_class_accuracy": metrics.get("val/class_accuracy")}


def readout_threshold(model: NerfDy, cfg: DictConfig, index: DatasetIndex,
                      episodes: list[LatentEpisode]) -> tuple[float, dict]:
    """The decoder's occupancy threshold, chosen on the validation episodes' encoded frames
    (``readout.choose_threshold``; candidates ``dynamics.nerf_dy.threshold_candidates``).
    Its density is not our NeRF's: no visual hull trained it, so the scale's read-out
    threshold (0.9 at small scale) left whole frames without a fluid point."""
    latents = [z for e in episodes for z in e.z]
    truths = [(pos, e.class_id) for e in episodes for pos in e.positions]
    classes = free_class_ids(list(index.classes), list(index.materials))
    best, scores = choose_threshold(model, latents, truths, Readout.of(read_grid(cfg)), classes,
                                    [float(t) for t in cfg.dynamics.nerf_dy.threshold_candidates])
    log.info("NeRF-dy read-out threshold %.2f (validation Chamfer of the decoded frames, m: %s)", best,
             ", ".join(f"{t:g}: {v:.4f}" for t, v in scores.items()))
    return best, scores


def load(checkpoint: str | Path, cfg: DictConfig) -> NerfDyPredictor:
    """The trained model of ``nerf_dy.pt`` with its read-out: the scene's grid, the
    threshold chosen on validation (the scale's read-out threshold for a file without
    one) and the free classes."""
    ckpt = load_checkpoint(checkpoint)
    if "config" not in ckpt or "state_dict" not in ckpt:
        raise ValueError(f"{checkpoint} is not a NeRF-dy model file (no config / state_dict)")
    model = NerfDy(ckpt["config"])
    model.load_state_dict(ckpt["state_dict"])
    classes = free_class_ids(ckpt["config"]["classes"], list(cfg.scenario.materials))
    threshold = float(ckpt["config"].get("threshold", cfg.perception.readout.threshold))
    return NerfDyPredictor(model, read_grid(cfg), threshold, classes)
