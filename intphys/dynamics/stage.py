"""``python run.py stage=dynamics``: train the graph dynamics model on inferred point clouds.

Builds the data module, the simulator (sizes from the scene, statistics from the data)
and the ``DynamicsModule`` from the config, trains with Lightning (TensorBoard,
best/last checkpoints, resume from ``last.ckpt``), then rolls the best model out on the
test split against the copy-last baseline. Outputs live under
``<dataset>/dynamics/<key>/`` (key: the dynamics config, the scene's delta/d_min, the
point-cloud source, the seed); a finished key is reused, not retrained.

Outputs also hold ``curve.csv``: after each validation epoch, whole-episode rollouts of
the validation episodes scored against the simulator (``probe.py``).

Summary: checkpoint, key, train_time_s, epochs, avg_neighbours, val_loss, vel_scale,
radius_m, d_min_m (the spacing loss's threshold, from the clouds' spacing),
val_motion_ratio / val_late_chamfer (the last probe), test_chamfer / copy_last_chamfer
(mean Chamfer over the rollout steps of the test episodes, against the clouds the model
trains on), beats_copy_last, clamped.
``baseline=copy_last`` trains nothing and returns a summary without a checkpoint;
``baseline=nerf_dy`` trains NeRF-dy instead (``intphys.dynamics.nerf_dy.stage``).
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import lightning as L
import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from intphys.dynamics.data import EpisodeClouds, PointCloudDataModule, acceleration_rms, velocity_scale
from intphys.dynamics.inference import load_dynamics, rollout
from intphys.dynamics.module import DynamicsModule
from intphys.dynamics.nerf_dy import stage as nerf_dy_stage
from intphys.dynamics.physics import ParticleSimulator, StepInfo
from intphys.dynamics.probe import RolloutProbe
from intphys.shared.config import check_observed_history, d_min_m, dynamics_epochs
from intphys.shared.dataset import DatasetIndex, write_json_atomic
from intphys.shared.locks import key_lock
from intphys.shared.materials import class_materials
from intphys.shared.paths import dynamics_key, existing_points_dir, radius_m
from intphys.shared.pointsets import chamfer_distance, median_nearest_distance
from intphys.shared.training import make_trainer, resume_checkpoint, save_fast_dev_run

log = logging.getLogger("intphys.dynamics")
STAGE = "dynamics"
# Velocity-scale floor as a fraction of delta per frame, for scenes where no shape moves.
VEL_SCALE_FLOOR = 1e-3
GRAVITY_M_S2 = 9.81


def build_datamodule(cfg: DictConfig, index: DatasetIndex, clouds_dir: Path | None) -> PointCloudDataModule:
    """``dynamics.data`` (``_target_``: the DataModule) with what the dataset and the scene give."""
    d = cfg.dynamics
    check_observed_history(d)      # also at start-up; here for callers that build it directly
    # _partial_ first, objects second: instantiate would turn the DatasetIndex into a config.
    make = instantiate(d.data, _partial_=True)
    return make(index=index, points_dir=clouds_dir, classes=index.classes, materials=index.materials,
                n_history=int(d.n_history), shape_spacing=float(d.graph.shape_spacing) * radius_m(cfg),
                seed=int(cfg.seed), frame_stride=frame_stride(cfg))


def frame_stride(cfg: DictConfig) -> int:
    """s: the frames one model step spans (``dynamics.frame_stride``; docs/dynamics.md)."""
    return int(cfg.dynamics.get("frame_stride", 1))


def normalisation_scale(index: DatasetIndex, dm: PointCloudDataModule, radius: float) -> float:
    """Metres/step per normalised velocity unit (a step spans ``dm.frame_stride`` frames).

    From the dataset metadata when it has the shapes' per-frame displacement statistics
    (``stats.shape_displacement_mean/std``: RMS displacement magnitude, times the stride),
    else computed from the training episodes' moving shapes. Shapes, not particles: the simulator's
    particles are ground truth that the model must not depend on.
    """
    stats = index.meta.get("stats") or {}
    mean, std = stats.get("shape_displacement_mean"), stats.get("shape_displacement_std")
    if mean is not None and std is not None:
        value = float(np.sqrt(np.sum(np.square(mean)) + np.sum(np.square(std))))
        if np.isfinite(value) and value > VEL_SCALE_FLOOR * radius:
            return value * dm.frame_stride
    return velocity_scale(dm.episodes("train"), floor=VEL_SCALE_FLOOR * radius)


def acceleration_scale(step_dt: float) -> float:
    """Metres/step^2 per normalised acceleration unit: g dt^2, the velocity change that
    gravity gives in one model step of ``step_dt`` seconds (physics.py's integration)."""
    return GRAVITY_M_S2 * float(step_dt) ** 2


# dynamics.acceleration_unit=data: at least this share of g dt^2 (a scene at rest).
ACC_UNIT_FLOOR = 1e-3


def acceleration_unit(cfg: DictConfig, dm: PointCloudDataModule) -> float:
    """Metres/step^2 per normalised acceleration unit (``acc_scale``).

    ``dynamics.acceleration_unit``: ``gravity`` (default) g dt^2, a physical unit known
    without the data; ``data`` the RMS per-step acceleration of the training episodes
    (``acceleration_rms``: the particles' own with correspondence, else the moving
    shapes'), so the network's outputs are of order 1 as learned simulators normalise
    them (docs/dynamics.md, "Accelerations in the data's unit")."""
    gravity = acceleration_scale(cfg.scenario.frame_dt * frame_stride(cfg))
    if str(cfg.dynamics.get("acceleration_unit", "gravity")) == "gravity":
        return gravity
    return acceleration_rms(dm.episodes("train"), floor=ACC_UNIT_FLOOR * gravity)


def build_simulator(cfg: DictConfig, index: DatasetIndex, vel_scale: float,
                    acc_scale: float | None = None) -> ParticleSimulator:
    """The ParticleSimulator of ``cfg``; ``acc_scale`` (m/step^2) defaults to g dt^2."""
    d, g = cfg.dynamics, cfg.dynamics.graph
    radius = radius_m(cfg)
    gravity_unit = acceleration_scale(cfg.scenario.frame_dt * frame_stride(cfg))
    acc_scale = gravity_unit if acc_scale is None else float(acc_scale)
    return ParticleSimulator(
        classes=index.classes, materials=index.materials, n_history=d.n_history, radius=radius,
        max_neighbours=g.max_neighbours, network=OmegaConf.to_container(d.network, resolve=True),
        vel_scale=vel_scale, acc_scale=acc_scale,
        bounds=index.meta.get("bounds_m", list(cfg.scenario.bounds_m)),
        rigid_link_radius=g.rigid_link_radius * radius, shape_spacing=g.shape_spacing * radius,
        feature_clip=g.feature_clip, gravity=[0.0, 0.0, -gravity_unit / acc_scale] if d.gravity_prior else None,
        frame_stride=frame_stride(cfg), shape_velocities=bool(d.shape_velocities),
        shape_pose=str(d.shape_pose), boundary_features=bool(d.get("boundary_features", False)),
        bounds_gradient=str(d.get("bounds_gradient", "none")),
        integrator=str(d.get("integrator", "second_order")),
        coarse_cell=float(g.get("coarse_cell_scale", 2.0)) * radius,
        shape_radius=None if g.get("shape_radius_scale", 1.0) == 1.0 else float(g.shape_radius_scale) * radius)


def median_spacing(episodes: Sequence[EpisodeClouds], max_frames: int = 64) -> float | None:
    """Median distance from a free point to its nearest neighbour (metres) over up to
    ``max_frames`` frames spread through ``episodes``; None without a frame of >= 2 points."""
    return median_nearest_distance([f[0] for ep in episodes for f in ep.frames], max_frames)


def spacing_threshold(cfg: DictConfig, dm: PointCloudDataModule) -> float:
    """d_min of the spacing loss, metres. With ``dynamics.loss.d_min_factor`` f: f x the
    median nearest-neighbour distance of the training clouds, so the loss penalises
    clumping *of the cloud it is applied to* (a constant 0.08 paper units = 16 mm at
    FluidPour's scale pushed apart a correct 7.9 mm-spaced particle cloud); null: the
    scenario's constant ``d_min`` (the paper's)."""
    factor = cfg.dynamics.loss.get("d_min_factor")
    if factor is None:
        return d_min_m(cfg.scenario)
    spacing = median_spacing(dm.episodes("train"))
    return float(factor) * spacing if spacing else d_min_m(cfg.scenario)


def build_module(cfg: DictConfig, simulator: ParticleSimulator, d_min: float) -> DynamicsModule:
    """``dynamics.module`` (``_target_``: the LightningModule) with the simulator, d_min,
    the loss weights (``dynamics.loss``) and the optimizer / scheduler factories."""
    d = cfg.dynamics
    loss = {k: float(v) for k, v in d.loss.items() if k.endswith("_weight")}
    make = instantiate(d.module, _partial_=True)
    return make(simulator=simulator, d_min=d_min, loss=loss, optimizer=instantiate(d.optimizer),
                scheduler=instantiate(d.scheduler) if d.scheduler else None,
                thin_targets=d.loss.get("thin_targets"))


def rollout_probe(index: DatasetIndex, dm: PointCloudDataModule, out_dir: Path) -> RolloutProbe:
    """The validation-rollout probe (``probe.py``) over the episodes that validate."""
    split = "val" if dm.episodes("val") else "train"
    free = [c for c, k in enumerate(class_materials(index.classes, index.materials)) if k >= 0]
    return RolloutProbe(dm.val_episodes(), index.episode_paths(split), free, out_dir / "curve.csv",
                        frame_stride=dm.frame_stride)


def rollout_chamfer(predict: Callable, episodes: Sequence[EpisodeClouds], n_history: int,
                    horizon: int | None = None, info: StepInfo | None = None) -> float:
    """Mean Chamfer distance over the steps of rollouts from frame 0 of each episode.

    ``predict(init_points, init_kind, shape_points, horizon) -> (H, N, 3)``; targets are the
    episodes' own clouds (all free materials together). Frames with an empty side are skipped.
    """
    values = []
    for ep in episodes:
        H = ep.n_frames - 1 if horizon is None else min(int(horizon), ep.n_frames - 1)
        pos, kind = ep.frames[0]
        if len(pos) == 0 or H < 1:
            continue
        shapes = np.concatenate([np.repeat(ep.shapes[:1], max(n_history - 1, 0), axis=0), ep.shapes[:H + 1]])
        pred = predict(pos, kind, shapes, H, info)
        for k in range(H):
            target = torch.as_tensor(ep.frames[k + 1][0])
            if len(target):
                values.append(float(chamfer_distance(pred[k], target)))
    return float(np.mean(values)) if values else float("nan")


def _model_predictor(model: ParticleSimulator) -> Callable:
    # Episode clouds carry material indices; the public API takes dataset class ids.
    class_of_kind = {int(k): c for c, k in enumerate(model.kind_of_class.tolist()) if k >= 0}

    def predict(pos, kind, shapes, horizon, info):
        cls = np.array([class_of_kind[int(k)] for k in kind], dtype=np.int64)
        out, step_info = rollout(model, pos, cls, [shapes], horizon, return_info=True)
        if info is not None:
            info.n_edges += step_info.n_edges
            info.n_free += step_info.n_free
            info.n_clamped += step_info.n_clamped
        return out

    return predict


def _copy_last(pos, kind, shapes, horizon, info):
    from intphys.dynamics.copy_last import rollout as copy_last_rollout

    return copy_last_rollout(None, pos, kind, None, horizon)


def run(cfg: DictConfig) -> dict:
    """Train (or reuse) the dynamics model of ``cfg``; return the summary (module docstring)."""
    threads = cfg.dynamics.get("num_threads")
    if not threads:
        return _run_dynamics(cfg)
    # Small graphs gain nothing from a second thread, and lose a lot to a busy machine.
    before = torch.get_num_threads()
    torch.set_num_threads(int(threads))
    try:
        return _run_dynamics(cfg)
    finally:
        torch.set_num_threads(before)


def _run_dynamics(cfg: DictConfig) -> dict:
    index = DatasetIndex.from_config(cfg)
    if cfg.baseline.name == "copy_last":
        return {"baseline": "copy_last", "checkpoint": None, "key": None, "train_time_s": 0.0}
    if cfg.baseline.name == "nerf_dy":      # latent dynamics from images: its own model and training
        return nerf_dy_stage.run(cfg)
    source = cfg.dynamics.data.source
    clouds_dir = existing_points_dir(cfg) if source == "inferred" else None
    key = dynamics_key(cfg, clouds_dir.name if clouds_dir else "particles")
    out_dir = index.stage_dir(STAGE, key)
    with key_lock(out_dir, f"dynamics {key}"):     # a job training the same model: wait, then reuse it
        return _train_or_reuse(cfg, index, key, out_dir, clouds_dir)


def _train_or_reuse(cfg: DictConfig, index: DatasetIndex, key: str, out_dir: Path, clouds_dir: Path | None) -> dict:
    source = cfg.dynamics.data.source
    summary_path = out_dir / "summary.json"
    fast = bool(cfg.trainer.fast_dev_run)
    if summary_path.exists() and not fast:
        log.info("dynamics %s already trained: %s", key, out_dir)
        return json.loads(summary_path.read_text())

    L.seed_everything(cfg.seed, workers=True)
    dm = build_datamodule(cfg, index, clouds_dir)
    dm.setup("fit")
    vel_scale = normalisation_scale(index, dm, radius_m(cfg))
    d_min = spacing_threshold(cfg, dm)
    module = build_module(cfg, build_simulator(cfg, index, vel_scale, acceleration_unit(cfg, dm)), d_min)
    extra = [rollout_probe(index, dm, out_dir), *weight_averaging(cfg.dynamics.get("ema_decay"))]
    if cfg.dynamics.max_time_s:
        from lightning.pytorch.callbacks import Timer
        extra.append(Timer(duration={"seconds": float(cfg.dynamics.max_time_s)}, interval="step"))
    out_dir.mkdir(parents=True, exist_ok=True)
    short = epoch_cap_warning(cfg.dynamics.get("max_steps"), dynamics_epochs(cfg.dynamics, cfg.scenario),
                              batches_per_epoch(len(dm.train_dataloader()), cfg.trainer.get("limit_train_batches")))
    if short and not fast:
        log.warning(short)
    trainer = make_trainer(cfg, STAGE, out_dir, max_epochs=dynamics_epochs(cfg.dynamics, cfg.scenario),
                           monitor=cfg.dynamics.get("checkpoint_metric", "val/loss"),
                           max_steps=int(cfg.dynamics.get("max_steps") or -1), extra_callbacks=extra,
                           **clip_override(cfg.dynamics.get("gradient_clip_val")))
    t0 = time.perf_counter()
    trainer.fit(module, datamodule=dm, ckpt_path=None if fast else resume_checkpoint(out_dir))
    train_time = time.perf_counter() - t0
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items() if v.numel() == 1}
    summary = {"key": key, "checkpoint": None, "train_time_s": train_time, "epochs": trainer.current_epoch,
               "steps": trainer.global_step,
               "avg_neighbours": metrics.get("val/avg_neighbours", metrics.get("train/avg_neighbours")),
               "val_loss": metrics.get("val/loss"), "vel_scale": vel_scale, "radius_m": radius_m(cfg),
               "d_min_m": d_min,
               "val_motion_ratio": metrics.get("val/motion_ratio"), "val_late_chamfer": metrics.get("val/late_chamfer"),
               "materials": index.materials, "source": source,
               # Training is bit-identical for one thread count, not across counts (the
               # reductions' order differs): this is the count that reproduces the model.
               "torch_threads": torch.get_num_threads()}
    log.info("dynamics: %.1f s, average neighbours %.1f, val loss %s", train_time,
             summary["avg_neighbours"] or 0.0, summary["val_loss"])
    if fast:
        best = save_fast_dev_run(trainer, out_dir)
    else:
        best = trainer.checkpoint_callback.best_model_path or str(out_dir / "last.ckpt")
    summary["checkpoint"] = best
    summary.update(check_against_copy_last(load_dynamics(best), dm, cfg.dynamics.eval_horizon))
    write_json_atomic(summary_path, summary)
    log.info("dynamics test rollouts: Chamfer %.5f vs copy-last %.5f", summary["test_chamfer"],
             summary["copy_last_chamfer"])
    return summary


def clip_override(clip) -> dict:
    """Trainer arguments for ``dynamics.gradient_clip_val``: none when null (the trainer's
    own setting stands), else the global-norm clip at that value."""
    return {} if clip is None else {"gradient_clip_val": float(clip), "gradient_clip_algorithm": "norm"}


def weight_averaging(decay) -> list:
    """The EMA callback for ``dynamics.ema_decay`` (none when null). It comes after the
    rollout probe in the callback list: Lightning calls the hooks in list order, so the
    probe's ``on_validation_epoch_end`` still runs on the averaged weights, before the
    callback swaps the current ones back."""
    if decay is None:
        return []
    from lightning.pytorch.callbacks import EMAWeightAveraging

    return [EMAWeightAveraging(decay=float(decay))]


def batches_per_epoch(n_batches: int, limit) -> int:
    """The training batches Lightning runs an epoch: all ``n_batches``, or ``trainer.limit_train_batches``
    of them (an int: a count; a float: a share)."""
    if limit is None:
        return n_batches
    return min(n_batches, int(limit)) if isinstance(limit, int) else int(n_batches * float(limit))


def epoch_cap_warning(max_steps: int | None, epochs: int, batches_per_epoch: int) -> str | None:
    """What to tell the user when the epoch cap ends training before the step budget (few
    windows per epoch, e.g. whole-episode windows): the model then trains fewer steps than
    ``dynamics.max_steps`` says. None when the budget is reached first (or there is none)."""
    if not max_steps or max_steps <= 0 or batches_per_epoch <= 0:
        return None
    reachable = epochs * batches_per_epoch
    if reachable >= max_steps:
        return None
    return (f"dynamics.max_steps={max_steps} will not be reached: dynamics.epochs={epochs} x "
            f"{batches_per_epoch} batches an epoch ends training at step {reachable}; raise dynamics.epochs "
            f"to at least {-(-max_steps // batches_per_epoch)} to train the whole budget")


def check_against_copy_last(model: ParticleSimulator, dm: PointCloudDataModule, horizon: int | None) -> dict:
    """Rollout Chamfer of ``model`` and of copy-last on the test split (val when test is empty)."""
    episodes = dm.episodes("test") or dm.val_episodes()
    info = StepInfo()
    ours = rollout_chamfer(_model_predictor(model), episodes, model.n_history, horizon, info)
    copy = rollout_chamfer(_copy_last, episodes, model.n_history, horizon)
    return {"test_chamfer": ours, "copy_last_chamfer": copy, "beats_copy_last": bool(ours < copy),
            "test_avg_neighbours": info.avg_neighbours, "clamped": info.n_clamped}
