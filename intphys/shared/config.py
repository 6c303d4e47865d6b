"""Start-up validation of the composed config and the sizes derived from it.

Every check raises ``ConfigError`` naming the key and what is allowed, before any
stage does work. Derived lengths (delta, d_min, grid extent) come from the paper's
numbers in the scenario file and the scene's ``unit_m`` — never written twice.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from pathlib import Path

from hydra.utils import get_class
from omegaconf import DictConfig, OmegaConf, open_dict

from intphys.shared.stages import STAGE_CHOICES

DEVICES = ("cpu", "cuda", "auto")
MATERIALS = ("fluid", "rigid", "granular")
SPLITS = ("interpolate", "extrapolate")
DATASET_SPLITS = ("train", "val", "test", "extrapolate")
STIFF_CASES = ("long_horizon", "fast_actions", "dense_cloud", "sparse_cloud")
EXTENT_UNITS = ("cm", "paper")


class ConfigError(ValueError):
    """An invalid configuration value; the message names the key and the allowed values."""


def _require(ok: bool, key: str, value, allowed: str) -> None:
    if not ok:
        raise ConfigError(f"invalid config: {key}={value!r}; allowed: {allowed}")


def _positive_int(cfg: DictConfig, key: str, minimum: int = 1) -> None:
    value = _get(cfg, key)
    _require(isinstance(value, int) and not isinstance(value, bool) and value >= minimum, _path(cfg, key), value,
             f"an integer >= {minimum}")


def _positive_float(cfg: DictConfig, key: str) -> None:
    value = _get(cfg, key)
    _require(isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0
             and math.isfinite(value), _path(cfg, key), value, "a finite number > 0")


def _path(node: DictConfig, key: str) -> str:
    """Full dotted name of ``key`` under ``node`` (e.g. 'scale.frames')."""
    parent = node._get_full_key(None) if hasattr(node, "_get_full_key") else ""
    return f"{parent}.{key}" if parent else key


def _get(cfg: DictConfig, dotted: str):
    node = cfg
    for part in dotted.split("."):
        if not isinstance(node, DictConfig) or part not in node:
            raise ConfigError(f"invalid config: missing key {_path(cfg, dotted)!r}")
        node = node[part]
    return node


def _one_of(cfg: DictConfig, key: str, allowed: Sequence[str]) -> None:
    value = _get(cfg, key)
    _require(value in allowed, _path(cfg, key), value, " | ".join(map(str, allowed)))


def validate(cfg: DictConfig) -> None:
    """Check the whole composed config; raise ``ConfigError`` on the first bad value."""
    _one_of(cfg, "stage", STAGE_CHOICES)
    _one_of(cfg, "device", DEVICES)
    _positive_int(cfg, "seed", minimum=0)
    _positive_int(cfg, "data_seed", minimum=0)
    validate_scale(cfg.scale)
    validate_scenario(cfg.scenario)
    validate_generate(cfg.generate)
    validate_eval(cfg.eval)
    if cfg.eval.get("fast_actions_settings") is not None:
        _subset(cfg.eval, "fast_actions_settings", list(cfg.scenario.settings))
    validate_perception(cfg.perception, cfg.scale, cfg.scenario)
    validate_dynamics(cfg.dynamics)
    validate_trainer(cfg.trainer)
    validate_logger(cfg.logger)
    validate_callbacks(cfg.callbacks)
    validate_dynamics_steps(cfg.dynamics, cfg.scale)
    validate_epochs(cfg.dynamics, cfg.scenario)


def validate_dynamics_steps(d: DictConfig, scale: DictConfig) -> None:
    """The rollout windows fit in an episode of ``scale.frames`` frames taken every
    ``dynamics.frame_stride``-th frame."""
    steps = -(-int(scale.frames) // int(d.frame_stride)) - 1
    for key in ("horizon", "val_horizon"):
        value = _get(d.data, key)
        if value is not None:
            _require(value <= steps, _path(d.data, key), value,
                     f"an integer <= {steps} (model steps in {scale.frames} frames at "
                     f"dynamics.frame_stride={d.frame_stride})")


def _optional_positive_int(cfg: DictConfig, key: str) -> None:
    if _get(cfg, key) is not None:
        _positive_int(cfg, key)


def _bool(cfg: DictConfig, key: str) -> None:
    value = _get(cfg, key)
    _require(isinstance(value, bool), _path(cfg, key), value, "true | false")


def _subset(cfg: DictConfig, key: str, allowed: Sequence[str]) -> None:
    value = list(_get(cfg, key))
    _require(all(v in allowed for v in value), _path(cfg, key), value, f"a list drawn from {list(allowed)}")


def validate_eval(ev: DictConfig) -> None:
    _subset(ev, "splits", DATASET_SPLITS)
    _subset(ev, "stiff_cases", STIFF_CASES)
    _optional_positive_int(ev, "horizon")
    _optional_positive_int(ev, "max_episodes")
    _positive_int(ev, "emd_points")
    _bool(ev, "videos")
    bf16 = _get(ev, "bf16_rollouts")
    _require(isinstance(bf16, bool) or bf16 == "auto", "eval.bf16_rollouts", bf16, "true | false | auto")
    _bool(ev, "save_rollouts")
    tol = _get(ev, "tie_tolerance")
    _require(isinstance(tol, (int, float)) and not isinstance(tol, bool) and 0 <= tol < 1,
             "eval.tie_tolerance", tol, "a relative tolerance in [0, 1)")


def _non_negative_float(cfg: DictConfig, key: str) -> None:
    value = _get(cfg, key)
    _require(isinstance(value, (int, float)) and not isinstance(value, bool) and value >= 0
             and math.isfinite(value), _path(cfg, key), value, "a finite number >= 0")


def _optional_positive_float(cfg: DictConfig, key: str) -> None:
    if _get(cfg, key) is not None:
        _positive_float(cfg, key)


def _fraction(cfg: DictConfig, key: str, closed_low: bool = True) -> None:
    value = _get(cfg, key)
    low_ok = (lambda v: v >= 0) if closed_low else (lambda v: v > 0)
    _require(isinstance(value, (int, float)) and not isinstance(value, bool) and low_ok(value) and value <= 1,
             _path(cfg, key), value, f"a number in {'[' if closed_low else '('}0, 1]")


def _optimizer(cfg: DictConfig) -> None:
    _require(bool(_get(cfg, "_target_")), _path(cfg, "_target_"), cfg.get("_target_"), "an optimizer class path")
    _target(cfg)
    _positive_float(cfg, "lr")


PLATEAU_MODES = ("min", "max")


def _scheduler(cfg: DictConfig | None) -> None:
    """``null`` (a constant rate) or a ``_partial_`` scheduler factory whose class imports;
    a plateau rule's ``mode``, ``factor`` and ``patience`` are checked as well."""
    if cfg is None:
        return
    _target(cfg)
    if "mode" in cfg:
        _one_of(cfg, "mode", PLATEAU_MODES)
    if "factor" in cfg:
        _fraction(cfg, "factor", closed_low=False)
    if "patience" in cfg:
        _positive_int(cfg, "patience", minimum=0)
    if "T_max" in cfg:                      # a cosine schedule's length, in optimizer steps
        t_max = _get(cfg, "T_max")
        _require(isinstance(t_max, int) and not isinstance(t_max, bool) and t_max >= 1, _path(cfg, "T_max"), t_max,
                 "an integer >= 1 (optimizer steps; it follows dynamics.max_steps at small scale: "
                 "set one, or switch the schedule off with dynamics.scheduler=null)")
    if "eta_min" in cfg:
        _non_negative_float(cfg, "eta_min")


def _finite_number(cfg: DictConfig, key: str) -> None:
    value = _get(cfg, key)
    _require(isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value),
             _path(cfg, key), value, "a finite number")


def _optional_existing_file(cfg: DictConfig, key: str) -> None:
    value = _get(cfg, key)
    _require(value is None or Path(str(value)).is_file(), _path(cfg, key), value,
             "null, or the path of an existing local file (weights are never downloaded)")


BACKBONES = ("resnet18", "resnet34")


def _target(cfg: DictConfig, key: str = "_target_") -> None:
    """``_target_`` names an importable class (checked by import path only: no stage is imported here)."""
    value = _get(cfg, key)
    try:
        ok = isinstance(value, str) and isinstance(get_class(value), type)
    except (ImportError, ValueError, AttributeError):
        ok = False
    _require(ok, _path(cfg, key), value, "the import path of a class (module.Class)")


def validate_perception(p: DictConfig, scale: DictConfig, sc: DictConfig) -> None:
    """Every perception key the training and the read-out use (docs/perception.md)."""
    for group in (p.encoder, p.field, p.renderer, p.module, p.data):
        _target(group)
    _one_of(p.encoder, "backbone", BACKBONES)
    _optional_existing_file(p.encoder, "weights")
    _positive_int(p.encoder, "n_layers")
    for key in ("width", "n_blocks"):
        _positive_int(p.field, key)
    combine = _get(p.field, "combine_layer")
    _require(isinstance(combine, int) and 0 <= combine <= p.field.n_blocks, _path(p.field, "combine_layer"), combine,
             f"an integer in 0..{p.field.n_blocks} (perception.field.n_blocks)")
    for key in ("n_freqs", "n_dir_freqs"):
        _positive_int(p.field, key, minimum=0)
    _positive_float(p.field, "density_scale")
    _finite_number(p.field, "density_bias")
    for key in ("n_samples", "chunk_rays", "n_probe"):
        _positive_int(p.renderer, key)
    _positive_int(p.renderer, "n_fine", minimum=0)
    _positive_float(p.renderer, "sigma_max")
    for key in ("rgb_weight", "mask_weight", "occupancy_weight", "occupancy_solid_weight"):
        _non_negative_float(p.module, key)
    _bool(p.module, "hull")
    _positive_int(p.module, "hull_dilate_px", minimum=0)
    _optimizer(p.optimizer)
    _scheduler(p.get("scheduler"))
    d = p.data
    for key in ("frames_per_batch", "rays_per_frame", "val_frames", "val_rays", "frame_stride"):
        _positive_int(d, key)
    views = min(int(scale.views), len(sc.cameras.elevations_deg))
    n_source = _get(d, "n_source")
    _require(isinstance(n_source, int) and not isinstance(n_source, bool) and 1 <= n_source <= views,
             _path(d, "n_source"), n_source, f"an integer in 1..{views} (the views rendered at this scale)")
    _fraction(d, "fg_fraction")
    _optional_positive_int(d, "train_frames_per_epoch")
    _bool(d, "preload")
    _positive_int(d, "num_workers", minimum=0)
    _positive_int(p.train, "max_epochs")
    _optional_positive_int(p.train, "max_steps")
    r = p.readout
    for key in ("threshold", "occluder_threshold"):
        value = _get(r, key)
        _require(isinstance(value, (int, float)) and not isinstance(value, bool) and 0 < value < 1,
                 _path(r, key), value, "an occupancy in (0, 1)")
    _bool(r, "carve")
    _bool(r, "see_through_glass")
    _bool(r, "carve_known_solids")
    _positive_int(r, "dilate_px", minimum=0)
    _positive_int(r, "min_neighbours", minimum=0)
    min_views = _get(r, "min_views")
    _require(isinstance(min_views, int) and not isinstance(min_views, bool) and 1 <= min_views <= views,
             _path(r, "min_views"), min_views, f"an integer in 1..{views} (the views rendered at this scale)")
    for key in ("block", "frames_per_encode"):
        _positive_int(r, key)


CHECKPOINT_METRICS = ("val/loss", "val/late_chamfer")
# dynamics.loss.thin_targets: how a target material is thinned to the predicted count (losses.py).
THIN_TARGETS = (None, "random", "fps")
# dynamics.shape_pose: the frame whose shape pose builds the graph of a step (physics.py).
SHAPE_POSES = ("current", "next")
# How the training gradient passes the position clamp into the scene bounds (physics.py).
BOUNDS_GRADIENTS = ("none", "straight_through")
# dynamics.acceleration_unit: what one normalised acceleration unit is (stage.acceleration_unit).
ACCELERATION_UNITS = ("gravity", "data")
# dynamics.integrator: how the network's output moves a point (physics.py).
INTEGRATORS = ("second_order", "first_order")


def validate_dynamics(d: DictConfig) -> None:
    """Every dynamics key the training recipe reads (docs/dynamics.md)."""
    for group in (d.network, d.module, d.data):
        _target(group)
    _positive_int(d, "n_history")
    _positive_int(d, "frame_stride")
    _bool(d, "gravity_prior")
    _bool(d, "shape_velocities")
    _bool(d, "boundary_features")
    _one_of(d, "shape_pose", SHAPE_POSES)
    _one_of(d, "bounds_gradient", BOUNDS_GRADIENTS)
    if "acceleration_unit" in d:
        _one_of(d, "acceleration_unit", ACCELERATION_UNITS)
    if "integrator" in d:
        _one_of(d, "integrator", INTEGRATORS)
        _require(not (d.integrator == "first_order" and d.gravity_prior), _path(d, "gravity_prior"),
                 d.gravity_prior, "false with dynamics.integrator=first_order (a displacement has no gravity term)")
    for key in ("hidden", "steps", "encoder_layers"):
        _positive_int(d.network, key)
    for key in ("encoder_final_relu", "layer_norm", "global_context", "zero_init_output"):
        _bool(d.network, key)
    if "coarse_steps" in d.network:
        _positive_int(d.network, "coarse_steps", minimum=0)
    g = d.graph
    for key in ("delta_scale", "scale_delta_factor", "shape_spacing", "rigid_link_radius", "feature_clip"):
        _positive_float(g, key)
    _positive_int(g, "max_neighbours")
    if "shape_radius_scale" in g:
        _positive_float(g, "shape_radius_scale")
    if "coarse_cell_scale" in g:
        _positive_float(g, "coarse_cell_scale")
    for key in ("chamfer_weight", "spacing_weight", "emd_weight", "position_weight"):
        _non_negative_float(d.loss, key)
    _optional_positive_float(d.loss, "d_min_factor")
    if "thin_targets" in d.loss:
        _one_of(d.loss, "thin_targets", THIN_TARGETS)
    _one_of(d.data, "source", ("inferred", "particles"))
    _bool(d.data, "burn_in")
    _bool(d.module, "observed_history")
    check_observed_history(d)
    if "observed_windows" in d.data:
        _bool(d.data, "observed_windows")
        check_observed_windows(d)
    if "rotate_z" in d.data:
        _bool(d.data, "rotate_z")
    _non_negative_float(d.module, "input_noise_m")
    _positive_int(d.module, "figure_steps")
    _positive_int(d.data, "horizon")
    _optional_positive_int(d.data, "val_horizon")
    for key in ("batch_size", "start_stride"):
        _positive_int(d.data, key)
    _optional_positive_int(d.data, "max_particles")
    if "train_episodes" in d.data:
        _optional_positive_int(d.data, "train_episodes")
    _positive_int(d.data, "num_workers", minimum=0)
    _optimizer(d.optimizer)
    _scheduler(d.get("scheduler"))
    _optional_positive_float(d, "max_time_s")
    _optional_positive_int(d, "max_steps")
    _optional_positive_int(d, "num_threads")
    _optional_positive_int(d, "eval_horizon")
    if "gradient_clip_val" in d:
        _optional_positive_float(d, "gradient_clip_val")
    ema = _get(d, "ema_decay")
    _require(ema is None or (isinstance(ema, (int, float)) and not isinstance(ema, bool) and 0 < ema < 1),
             _path(d, "ema_decay"), ema, "a decay in (0, 1), or null (no weight averaging)")
    _one_of(d, "checkpoint_metric", CHECKPOINT_METRICS)
    if d.get("nerf_dy") is not None:
        validate_nerf_dy(d.nerf_dy)
    if d.checkpoint_metric != "val/loss" and d.data.source != "particles":
        raise ConfigError(f"invalid config: dynamics.checkpoint_metric={d.checkpoint_metric} scores rollouts "
                          f"with the simulator's particles; allowed with dynamics.data.source=inferred: val/loss")


def validate_nerf_dy(n: DictConfig) -> None:
    """The NeRF-dy baseline's sizes and training settings (conf/baseline/nerf_dy.yaml)."""
    for key in ("latent", "n_anchors", "n_samples"):
        _positive_int(n, key)
    if not n.encoder_channels or any(int(c) < 1 for c in n.encoder_channels):
        raise ConfigError(f"invalid config: dynamics.nerf_dy.encoder_channels={list(n.encoder_channels)}; "
                          "allowed: a non-empty list of positive integers")
    for key in ("width", "n_blocks"):
        _positive_int(n.field, key)
    _positive_int(n.field, "n_freqs", minimum=0)
    for key in ("hidden", "layers"):
        _positive_int(n.forward, key)
    ae = n.autoencoder
    for key in ("max_steps", "frames_per_batch", "rays_per_frame", "frames_per_epoch", "val_frames"):
        _positive_int(ae, key)
    _positive_float(ae, "lr")
    _fraction(ae, "fg_fraction")
    for key in ("rgb_weight", "class_weight", "occupancy_weight", "occupancy_solid_weight"):
        _non_negative_float(ae, key)
    f = n.forward_training
    for key in ("steps", "horizon", "batch_size", "val_every"):
        _positive_int(f, key)
    _positive_float(f, "lr")
    for key in ("latent_noise", "weight_decay"):
        _non_negative_float(f, key)
    cands = list(n.threshold_candidates)
    if not cands or not all(isinstance(t, (int, float)) and 0 < t < 1 for t in cands):
        raise ConfigError(f"invalid config: dynamics.nerf_dy.threshold_candidates={cands}; "
                          "allowed: a non-empty list of occupancies in (0, 1)")


def check_observed_history(d: DictConfig) -> None:
    """Observed velocities need correspondence: only the simulator's particles have it."""
    if d.module.observed_history and d.data.source != "particles":
        raise ConfigError("invalid config: dynamics.module.observed_history=true needs "
                          "dynamics.data.source=particles (inferred clouds have no correspondence); "
                          "allowed with dynamics.data.source=inferred: false")


def check_observed_windows(d: DictConfig) -> None:
    """Windows from the simulator's observed state come on top of burn-in windows, and
    only the simulator's particles have an observed history."""
    if d.data.observed_windows and not (d.data.burn_in and d.data.source == "particles"
                                        and d.module.observed_history):
        raise ConfigError("invalid config: dynamics.data.observed_windows=true needs dynamics.data.burn_in=true, "
                          "dynamics.data.source=particles and dynamics.module.observed_history=true (got "
                          f"burn_in={d.data.burn_in}, source={d.data.source}, "
                          f"observed_history={d.module.observed_history}); allowed otherwise: false")


def validate_epochs(d: DictConfig, sc: DictConfig) -> None:
    """Dynamics epochs: ``dynamics.epochs`` (one number for every scene) or, when it is
    null, the scene's own ``scenario.dynamics_epochs``."""
    if _get(d, "epochs") is None:
        _positive_int(sc, "dynamics_epochs")
    else:
        _positive_int(d, "epochs")


def fast_actions_settings(cfg: DictConfig) -> list[str]:
    """The settings the fast_actions stiff case regenerates: ``eval.fast_actions_settings``,
    or when it is null the scene's last interpolate setting."""
    chosen = cfg.eval.get("fast_actions_settings")
    if chosen is not None:
        return list(chosen)
    return [[name for name, s in cfg.scenario.settings.items() if s.split == "interpolate"][-1]]


def fast_actions_config(cfg: DictConfig) -> DictConfig:
    """The config of the fast_actions stiff case's dataset: the run's, with every action
    twice as fast and one trajectory of each ``fast_actions_settings`` setting (its own
    cache key). The generate stage makes it beside the run's dataset; the evaluation
    makes it itself if it is missing."""
    fast = copy.deepcopy(cfg)   # a shallow DictConfig copy would share (and change) cfg.generate
    with open_dict(fast):
        fast.generate.speed_factor = float(cfg.generate.speed_factor) * 2
        fast.scale.trajectories_per_setting = 1
        fast.scenario.settings = {k: cfg.scenario.settings[k] for k in fast_actions_settings(cfg)}
    return fast


def dynamics_epochs(d: DictConfig, sc: DictConfig) -> int:
    """The epochs dynamics trains for (see ``validate_epochs``)."""
    return int(sc.dynamics_epochs if d.epochs is None else d.epochs)


ENGINES = ("genesis", "analytic")


def settle_frames(cfg: DictConfig) -> int:
    """Frames the matter settles before frame 0: the scene's own (``scenario.settle_frames``)
    where it has one, else ``generate.settle_frames``."""
    own = cfg.scenario.get("settle_frames")
    return int(cfg.generate.settle_frames if own is None else own)


def validate_generate(g: DictConfig) -> None:
    _one_of(g, "engine", ENGINES)
    workers = g.get("workers", "auto")
    _require(workers == "auto" or (isinstance(workers, int) and not isinstance(workers, bool) and workers >= 1),
             "generate.workers", workers, "auto or a positive integer")
    _bool(g, "strict")
    _positive_int(g, "settle_frames", minimum=0)
    _positive_int(g, "max_retries", minimum=0)
    _positive_float(g, "speed_factor")
    _positive_float(g, "substep_multiplier")
    _require(0 < g.train_fraction <= 1, "generate.train_fraction", g.train_fraction, "a number in (0, 1]")
    _require(0 <= g.val_fraction < 1, "generate.val_fraction", g.val_fraction, "a number in [0, 1)")
    for k in ("max_speed_m_s", "wall_tolerance", "escape_tolerance", "leak_tolerance"):
        _positive_float(g.checks, k)


def validate_scale(scale: DictConfig) -> None:
    for key in ("trajectories_per_setting", "frames", "views", "resolution", "shape_points", "gt_max_particles"):
        _positive_int(scale, key)
    _require(scale.frames >= 3, "scale.frames", scale.frames, "an integer >= 3 (velocities need history)")
    for key in ("particle_count_factor", "substep_factor", "grid_resolution_factor"):
        _positive_float(scale, key)
    _positive_float(scale, "fps_ratio_factor")
    _require(scale.particle_count_factor <= 1.0, "scale.particle_count_factor", scale.particle_count_factor,
             "a number in (0, 1]")


def _per_scale(sc: DictConfig, key: str, check, what: str, scales: Sequence[str] | None = None) -> None:
    """``scenario.<key>`` (a dotted path): null, or a scene's own value per scale name, each
    passing ``check``; ``scales``: the scale names that read it (None: any)."""
    own = OmegaConf.select(sc, key)
    _require(own is None or isinstance(own, DictConfig), f"scenario.{key}", own,
             f"null, or a mapping from scale names to {what}")
    for name in own or {}:
        _require(scales is None or name in scales, f"scenario.{key}", dict(own),
                 f"a mapping from {' | '.join(scales or ())} to {what}")
        check(own, name)


# Scales whose yaml reads a scene's step budget for a baseline (scenario.<baseline>.max_steps):
# only small trains for a fixed number of steps; tiny and paper train for epochs.
STEP_BUDGET_SCALES = ("small",)


def validate_scenario(sc: DictConfig) -> None:
    _positive_float(sc, "unit_m")
    for m in sc.materials:
        _require(m in MATERIALS, "scenario.materials", list(sc.materials), f"a list drawn from {list(MATERIALS)}")
    _require(len(sc.materials) > 0, "scenario.materials", list(sc.materials), "at least one material")
    _require(list(sc.classes)[:1] == ["background"], "scenario.classes", list(sc.classes),
             "a list starting with 'background'")
    _require("rigid" in sc.materials or not sc.cubes, "scenario.cubes", sc.cubes,
             "false unless 'rigid' is among scenario.materials")
    _positive_float(sc, "frame_dt")
    if sc.get("settle_frames") is not None:
        _positive_int(sc, "settle_frames", minimum=0)
    _positive_float(sc, "delta")
    _positive_float(sc, "d_min")
    _require(0 < sc.fps_ratio <= 1, "scenario.fps_ratio", sc.fps_ratio, "a number in (0, 1]")
    _per_scale(sc, "fps_ratio_factor", _positive_float, "factors ({small: 4.0})")
    _per_scale(sc, "trajectories_per_setting", _positive_int, "trajectory counts ({small: 10})")
    for name, block in sc.items():      # a baseline's own settings for this scene (scenario.gt_particles)
        if isinstance(block, DictConfig) and "max_steps" in block:
            _per_scale(sc, f"{name}.max_steps", _positive_int, "step counts ({small: 1680})", STEP_BUDGET_SCALES)
    _positive_int(sc.grid, "resolution", minimum=2)
    _positive_float(sc.grid, "extent")
    _one_of(sc.grid, "extent_unit", EXTENT_UNITS)
    _require(len(sc.settings) > 0, "scenario.settings", dict(sc.settings), "at least one setting")
    n_interp = 0
    for s in sc.settings.values():       # the scene class checks its own setting keys (Scene.validate)
        _one_of(s, "split", SPLITS)
        n_interp += s.split == "interpolate"
    _require(n_interp > 0, "scenario.settings", list(sc.settings), "at least one interpolate setting")
    for name, a in ((sc.get("render") or {}).get("opacity") or {}).items():
        _require(name in list(sc.classes)[1:], f"scenario.render.opacity.{name}", a,
                 f"a key drawn from the scene's classes {list(sc.classes)[1:]}")
        _require(isinstance(a, (int, float)) and not isinstance(a, bool) and 0 < a <= 1,
                 f"scenario.render.opacity.{name}", a,
                 "a number in (0, 1] (1 = opaque)")
    cams = sc.cameras
    _require(len(cams.elevations_deg) == len(cams.azimuths_deg), "scenario.cameras.azimuths_deg",
             list(cams.azimuths_deg), "as many entries as scenario.cameras.elevations_deg")
    _require(0 < cams.fov_deg < 180, "scenario.cameras.fov_deg", cams.fov_deg, "a number in (0, 180)")


# Trainer arguments each stage sets itself (make_trainer): given in ``trainer``, they would
# be replaced without a word, so they are refused with the key that sets them.
STAGE_SET_TRAINER_KEYS = {
    "max_epochs": "perception.train.max_epochs (perception), dynamics.epochs (dynamics)",
    "max_steps": "perception.train.max_steps (perception), dynamics.max_steps (dynamics)",
    "max_time": "dynamics.max_time_s",
    "logger": "the logger group (logger=tensorboard | none)",
    "callbacks": "the callbacks group (+callbacks.<name>={_target_: ...})",
    "default_root_dir": "paths.cache_dir (each stage trains in its cache folder)",
}
PRECISIONS = ("64-true", "32-true", "16-true", "bf16-true", "16-mixed", "bf16-mixed", "64", "32", "16", "bf16",
              64, 32, 16)


def validate_trainer(t: DictConfig) -> None:
    """``conf/trainer``: a Lightning Trainer built by ``instantiate``; any Trainer flag may be
    added (``+trainer.<flag>=...``), except those the stages set."""
    _target(t)
    for key, instead in STAGE_SET_TRAINER_KEYS.items():
        if key in t:
            raise ConfigError(f"invalid config: trainer.{key}={t[key]!r} is set by each stage; "
                              f"allowed: leave it out and use {instead}")
    _one_of(t, "accelerator", (*DEVICES, "gpu"))
    _one_of(t, "precision", PRECISIONS)
    devices = _get(t, "devices")
    _require(devices == "auto" or (isinstance(devices, int) and not isinstance(devices, bool) and devices >= 1),
             "trainer.devices", devices, "an integer >= 1 | auto")
    for key in ("num_nodes", "log_every_n_steps"):
        if key in t:
            _positive_int(t, key)
    for key in ("enable_progress_bar", "enable_model_summary", "deterministic"):
        if key in t:
            _bool(t, key)
    if "gradient_clip_val" in t:
        _optional_positive_float(t, "gradient_clip_val")


def validate_logger(lg: DictConfig) -> None:
    """``conf/logger``: none (no ``_target_``) or a Lightning logger class."""
    if lg.get("_target_"):
        _target(lg)


def validate_callbacks(cb: DictConfig) -> None:
    """``conf/callbacks``: every entry names its class (``_target_``); null removes one."""
    for name in cb:
        node = cb[name]
        if node is None:
            continue
        _require(isinstance(node, DictConfig) and "_target_" in node, f"callbacks.{name}",
                 node if not isinstance(node, DictConfig) else dict(node), "a mapping with a _target_ class path")
        _target(node)


# ---- derived lengths -------------------------------------------------------------------

def paper_to_m(sc: DictConfig, value: float) -> float:
    """A length in the paper's scene units (Table 2, delta, d_min) in metres."""
    return float(value) * float(sc.unit_m)


def delta_m(sc: DictConfig) -> float:
    """Neighbour radius of the dynamics graph, metres."""
    return paper_to_m(sc, sc.delta)


def d_min_m(sc: DictConfig) -> float:
    """Spacing-loss threshold, metres."""
    return paper_to_m(sc, sc.d_min)


def grid_extent_m(sc: DictConfig) -> float:
    """Edge of the point read-out cube, metres (paper cm are real cm; else paper units)."""
    g = sc.grid
    return float(g.extent) * 0.01 if g.extent_unit == "cm" else paper_to_m(sc, g.extent)


def grid_resolution(sc: DictConfig, scale: DictConfig) -> int:
    """Grid points per edge at this scale (the paper's resolution x the scale's factor)."""
    return max(4, int(round(sc.grid.resolution * scale.grid_resolution_factor)))


def grid_voxel_m(sc: DictConfig, scale: DictConfig) -> float:
    """Cell edge of the read-out grid, metres (its extent over its resolution)."""
    return grid_extent_m(sc) / grid_resolution(sc, scale)


def render_opacity(scenario) -> dict[str, float]:
    """The scenario's ``render.opacity`` as {class name: opacity}; {} = everything opaque."""
    r = scenario.get("render") or {}
    return {str(k): float(v) for k, v in (r.get("opacity") or {}).items()}


def fps_ratio(sc: DictConfig, scale: DictConfig) -> float:
    """Share of the read-out points farthest point sampling keeps: the scene's (paper)
    ratio x the scale's ``fps_ratio_factor`` (the scene's own for this scale, when its
    ``scenario.fps_ratio_factor`` names the scale), at most 1. A coarser grid has fewer
    occupied cells, so a coarse scale keeps a larger share to reach graphs of a few
    hundred nodes (docs/dynamics.md)."""
    own = sc.get("fps_ratio_factor") or {}
    factor = own[scale.name] if scale.name in own else scale.get("fps_ratio_factor", 1.0)
    return min(1.0, float(sc.fps_ratio) * float(factor))


def n_views(scale: DictConfig, sc: DictConfig) -> int:
    """Views rendered: the scale's count, capped by the cameras the scenario defines."""
    return min(int(scale.views), len(sc.cameras.elevations_deg))
