"""``python run.py stage=evaluate``: learned rollouts against the simulator's particles.

For every test episode (interpolate ``test`` and ``extrapolate``, reported separately) the
learned model, the same model with bfloat16 matrix products (``learned_bf16``, for error
against run time; ``eval.bf16_rollouts``) and the copy-last baseline roll out from the
inferred cloud of frame 0 with the known shape states, and every step is scored against
the simulator's particles (Chamfer, EMD; per material), for motion (centroid motion ratio,
centroid error, density-matched Chamfer over the rollout and its last third:
``intphys.evaluate.motion``) and for the scene's own physical quantities (``scenario.quantities``:
``intphys.evaluate.quantities``). The perception floor (the inferred clouds' density-matched
Chamfer), the perception error, the time of every stage, the physics engine's own time and
the stiff/extreme cases are reported next to the errors. Outputs in ``<run dir>/eval/``:
metrics.json, metrics.csv, report.md, per-step curves, error-vs-run-time plot, rollout GIFs
(3-D, prediction beside the simulator), the predicted rollouts (``rollouts/<split>/<episode>.h5``,
``intphys.evaluate.rollout_files``); the same numbers and figures in TensorBoard.

This module runs the loop (``run``: set-up, one ``evaluate_split`` per split, the
report); the pieces live beside it: ``methods`` (what rolls out), ``summary`` (scores and
aggregates), ``stiff`` (the stiff cases), ``figures`` (plots, GIFs, TensorBoard).
"""

from __future__ import annotations

import json
import logging
import statistics
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from omegaconf import DictConfig
from tqdm import tqdm

from intphys.dynamics import data as dynamics_data
from intphys.dynamics import inference
from intphys.dynamics.kernels import NATIVE_BF16
from intphys.dynamics.nerf_dy import stage as nerf_dy_stage
from intphys.dynamics.nerf_dy.readout import nerf_dy_rollout
from intphys.dynamics.probe import curve_tail
from intphys.dynamics.stage import frame_stride
from intphys.evaluate.figures import VideoInput, log_tensorboard, make_figures, video_input
from intphys.evaluate.methods import active_methods, bf16_rollouts_on, copy_last_rollout, runs_bf16
from intphys.evaluate.motion import (
    above_floor,
    particle_error,
    perception_floor,
    summarise_floor,
    summarise_particle_error,
)
from intphys.evaluate.quantities import Quantity, resolve
from intphys.evaluate.report import write_csv, write_report
from intphys.evaluate.rollout_files import write_rollouts
from intphys.evaluate.rollouts import free_classes, run_rollout, score_step
from intphys.evaluate.stiff import StiffInput, stiff_cases
from intphys.evaluate.summary import (
    _first,
    bounded,
    copy_last_verdicts,
    score_episode,
    summarise_method,
    summary_numbers,
)
from intphys.shared.config import ConfigError
from intphys.shared.dataset import DatasetIndex, MissingStageOutput, make_command, write_json_atomic
from intphys.shared.episode import Episode, read_episode
from intphys.shared.paths import dynamics_key, existing_points_dir, perception_dir, recorded_file
from intphys.shared.points_io import read_point_clouds

log = logging.getLogger("intphys.evaluate")


def dynamics_summary(cfg: DictConfig, index: DatasetIndex) -> dict:
    """The trained dynamics stage's summary (checkpoint path), or a clear error."""
    key = dynamics_key(cfg, model_source_key(cfg))
    path = index.stage_dir("dynamics", key) / "summary.json"
    if not path.exists():
        raise MissingStageOutput(f"no trained dynamics model at {path.parent}. "
                                 f"Make it with: {make_command('dynamics', cfg)}")
    summary = json.loads(path.read_text())
    summary["checkpoint"] = str(recorded_file(summary["checkpoint"], path.parent))
    return summary


def validation_score(dyn: dict) -> dict | None:
    """``curve_tail`` of the trained model's ``curve.csv`` (next to its checkpoint): the
    mean validation late Chamfer, motion ratio and copy-last's over the last epochs.
    None for a model without one (copy-last; NeRF-dy keeps its own forward curve)."""
    if not dyn.get("checkpoint"):
        return None
    return curve_tail(Path(dyn["checkpoint"]).parent / "curve.csv")


def model_source_key(cfg: DictConfig) -> str:
    """What the trained model's key names as its input: images (NeRF-dy), the inferred
    clouds' points key, or the simulator's particles."""
    if cfg.baseline.name == "nerf_dy":
        return nerf_dy_stage.SOURCE_KEY
    return existing_points_dir(cfg).name if cfg.dynamics.data.source == "inferred" else "particles"


def load_model(cfg: DictConfig, checkpoint: str):
    """The trained model the ``learned`` rows roll out, and the rollout methods it runs."""
    ev = cfg.eval
    if cfg.baseline.name == "nerf_dy":
        return nerf_dy_stage.load(checkpoint, cfg), {"learned": nerf_dy_rollout, "copy_last": copy_last_rollout}
    model = inference.load_dynamics(checkpoint)
    methods = active_methods(ev, model=model)
    if not runs_bf16(model) and bf16_rollouts_on(ev):
        log.info("learned_bf16 left out: this model (LayerNorm or global context) runs its rollouts "
                 "in float32 only (intphys/dynamics/network.py)")
    elif "learned_bf16" not in methods and ev.bf16_rollouts == "auto":
        log.info("learned_bf16 left out: this CPU has no native bfloat16 products "
                 "(eval.bf16_rollouts=true runs them emulated, slower than float32)")
    elif "learned_bf16" in methods and not NATIVE_BF16:
        log.warning("learned_bf16: this CPU has no native bfloat16 products; they are emulated "
                    "(slower than float32), so its time per step says little about bfloat16")
    return model, methods


def _stage_json(path: Path) -> dict:
    return json.loads(path.read_text()) if path.exists() else {}


def _subset(cfg, ep: Episode, name: str) -> np.ndarray:
    """The particle subset the ground-truth-particle baseline's training draws for this
    episode (same seed and name): indices into the simulator's particles."""
    return dynamics_data.particle_subset(ep.class_id, ep.classes, list(cfg.scenario.materials),
                                         cfg.dynamics.data.max_particles, int(cfg.seed), name)


def floor_clouds(cfg, clouds, ep: Episode, name: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per frame (points, class_id) that set the floor of the density-matched Chamfer: the
    inferred clouds (the perception floor), or for the ground-truth-particle baseline its
    particle subset at every frame (the subset floor: a model that moved every particle
    exactly as the simulator did would score this, the sampling's own error)."""
    if cfg.dynamics.data.source == "particles":
        idx = _subset(cfg, ep, name)
        return [(ep.positions[t][idx], ep.class_id[idx]) for t in range(len(ep.positions))]
    return clouds


def start_cloud(cfg, clouds, ep: Episode, free: dict[int, str], name: str) -> tuple[np.ndarray, np.ndarray]:
    """Frame-0 cloud of the free classes: inferred (default), or for the ground-truth-particle
    baseline the particle subset its training draws for this episode (same seed and name)."""
    if cfg.dynamics.data.source == "particles":
        idx = _subset(cfg, ep, name)
        return ep.positions[0][idx], ep.class_id[idx]
    pts, cls = clouds[0]
    keep = np.isin(cls, list(free))
    if not keep.any():
        log.warning("%s frame 0: the inferred cloud has no free-material points; episode skipped", name)
    return pts[keep], cls[keep]


@dataclass
class EvalSetup:
    """What every split's evaluation shares."""

    cfg: DictConfig
    index: DatasetIndex
    model: object
    methods: dict
    free: dict[int, str]
    quantities: dict[str, Quantity]
    pts_dir: Path | None
    bounds: np.ndarray
    out_dir: Path
    stride: int = 1          # frames per model step: every method is scored on frames 0, s, 2s, ...


@dataclass
class SplitOutcome:
    """One split's numbers (per method, perception error and floor) and what the run
    gathers from it (engine times, stiff-case inputs, the GIF's rollout)."""

    methods: dict[str, dict]
    perception: dict[str, float]
    floor: dict | None
    engine_times: list[float] = field(default_factory=list)
    engine_name: str = "genesis"
    stiff_inputs: list = field(default_factory=list)
    video: VideoInput | None = None


@dataclass
class EpisodeStart:
    """What every method's rollout of one episode starts from."""

    ep: Episode                        # at the model's stride
    clouds: list | None                # the inferred clouds per frame (points, class ids), or None
    points: np.ndarray                 # (N, 3) start cloud
    class_id: np.ndarray               # (N,)
    shapes: dict[str, np.ndarray]      # shape -> (T, M, 3)
    horizon: int
    model: object                      # the model, bound to this episode if it starts from images


def episode_start(st: EvalSetup, path: Path) -> EpisodeStart | None:
    """The start of a rollout of episode ``path``; None when its start cloud is empty."""
    ep = read_episode(path, images=False, frame_stride=st.stride)
    clouds = read_point_clouds(st.pts_dir / f"{path.stem}.h5")[0][::st.stride] if st.pts_dir else None
    init_p, init_c = start_cloud(st.cfg, clouds, ep, st.free, path.stem)
    if len(init_p) == 0:
        return None
    horizon = min(int(st.cfg.eval.horizon or ep.n_frames - 1), ep.n_frames - 1)
    shapes = {n: ep.shapes[n]["points"] for n in st.index.shapes}
    # A model that starts from images (NeRF-dy) is bound to this episode's frame 0.
    model = st.model.for_episode(path) if hasattr(st.model, "for_episode") else st.model
    return EpisodeStart(ep, clouds, init_p, init_c, shapes, horizon, model)


def evaluate_split(st: EvalSetup, split: str) -> SplitOutcome:
    """Roll every method out on the split's episodes and score them."""
    ev = st.cfg.eval
    paths = st.index.episode_paths(split)[: ev.max_episodes or None]
    per_method = {m: [] for m in st.methods}
    per_particle = {m: [] for m in st.methods}
    perc = {m: [] for m in sorted(set(st.free.values()))}
    floors = []
    out = SplitOutcome({}, {}, None)
    for path in tqdm(paths, desc=f"evaluate {split}", unit="episode"):
        start = episode_start(st, path)
        if start is None:
            continue
        name, ep, clouds, horizon, model = path.stem, start.ep, start.clouds, start.horizon, start.model
        init_p, init_c, shapes = start.points, start.class_id, start.shapes
        rollouts = {m: run_rollout(fn, model, init_p, init_c, shapes, ep.positions, ep.class_id, horizon,
                                   st.free, int(ev.emd_points), st.bounds, float(ep.attrs["dt"]))
                    for m, fn in st.methods.items()}
        for m, r in rollouts.items():
            per_method[m].append(score_episode(r, ep, init_p, st.free, st.quantities))
        if st.cfg.dynamics.data.source == "particles":     # the prediction keeps the particles' order
            subset = _subset(st.cfg, ep, name)
            for m, r in rollouts.items():
                steps = min(r.steps, ep.n_frames - 1)
                per_particle[m].append(particle_error(r.pred, ep.positions, subset, steps))
        if ev.save_rollouts:
            write_rollouts(st.out_dir / "rollouts" / split / f"{name}.h5", name, split,
                           {m: (r.pred, r.pred_class) for m, r in rollouts.items()})
        if out.video is None:
            out.video = video_input(rollouts["learned"], ep, st.free, st.index.shapes, name)
        if clouds is not None:
            for t, (p, c) in enumerate(clouds):
                for mat, (ch, _) in score_step(p, c, ep.positions[t], ep.class_id, st.free, 0).items():
                    if np.isfinite(ch):
                        perc[mat].append(ch)
        floors.append(perception_floor(floor_clouds(st.cfg, clouds, ep, name), ep.positions, ep.class_id,
                                       st.free, horizon))
        # Per model step: the simulator's time for the frames one step spans.
        out.engine_times.append(ep.attrs["sim"]["wall_time_s"] / max(ep.n_frames - 1, 1))
        out.engine_name = ep.attrs["sim"].get("engine", "genesis")
        if split == "test" and len(out.stiff_inputs) < 2:
            out.stiff_inputs.append(StiffInput(name, ep, init_p, init_c, shapes, horizon, model))
    out.methods = {m: summarise_method(per_method[m], st.quantities) for m in st.methods}
    for m, errors in per_particle.items():
        if errors:
            out.methods[m]["particle_error"] = summarise_particle_error(errors)
    out.perception = {k: float(np.mean(v)) for k, v in perc.items() if v}
    if floors:
        out.floor = summarise_floor(floors)
        for v in out.methods.values():
            v["above_floor"] = above_floor(v["late_chamfer"], out.floor["late_chamfer"])
    return out


def stage_timings(cfg: DictConfig, dyn: dict, results: dict, engine_times: list[float], engine: str,
                  pts_dir: Path | None) -> dict:
    """Time of every stage and of the physics engine, for the error-against-run-time table."""
    perception = _stage_json(perception_dir(cfg) / "done.json")
    points = _stage_json(pts_dir / "summary.json") if pts_dir else {}
    engine_step = statistics.median(engine_times) if engine_times else None
    learned_step = _first(results["learned"], "time_per_step_s")
    return {
        "perception_train_s": perception.get("train_time_s"),
        "points_per_frame_s": points.get("time_per_frame_s"),
        "dynamics_train_s": dyn.get("train_time_s"),
        "dynamics_per_step_s": learned_step,
        "dynamics_per_step_bf16_s": _first(results.get("learned_bf16", {}), "time_per_step_s"),
        "bf16_native": NATIVE_BF16,
        "dynamics_per_rollout_s": _first(results["learned"], "time_per_rollout_s"),
        "engine_per_frame_s": engine_step,
        "engine": engine,
        "speedup_vs_engine": (engine_step / learned_step) if engine_step and learned_step else None,
    }


def model_stride(cfg: DictConfig, model) -> int:
    """The run's frames per model step (``dynamics.frame_stride``), checked against the
    trained model's own (a checkpoint trained at another stride cannot be scored here)."""
    stride = frame_stride(cfg)
    trained = getattr(model, "frame_stride", stride)
    if trained != stride:
        raise ConfigError(f"invalid config: dynamics.frame_stride={stride}, but the trained model steps "
                          f"{trained} frames at a time; allowed: {trained}")
    return stride


def eval_setup(cfg: DictConfig) -> tuple[EvalSetup, dict]:
    """The trained model of ``cfg`` with what every split's evaluation shares, and the
    dynamics stage's summary (also for ``benchmarks/bench_rollouts.py``)."""
    index = DatasetIndex.from_config(cfg)
    dyn = dynamics_summary(cfg, index)
    model, methods = load_model(cfg, dyn["checkpoint"])
    st = EvalSetup(cfg, index, model, methods,
                   free_classes(index.classes, index.materials), resolve(list(cfg.scenario.get("quantities") or [])),
                   existing_points_dir(cfg) if cfg.dynamics.data.source == "inferred" else None,
                   np.array(index.meta["bounds_m"]), Path(cfg.paths.output_dir) / "eval", model_stride(cfg, model))
    return st, dyn


def run(cfg: DictConfig) -> dict:
    ev = cfg.eval
    st, dyn = eval_setup(cfg)
    index = st.index
    st.out_dir.mkdir(parents=True, exist_ok=True)
    results = {m: {} for m in st.methods}
    perception_err, floors, videos = {}, {}, {}
    engine_times, engine_name, stiff_inputs = [], "genesis", []
    for split in ev.splits:
        out = evaluate_split(st, split)
        for m, v in out.methods.items():
            results[m][split] = v
        perception_err[split] = out.perception
        if out.floor is not None:
            floors[split] = out.floor
        if out.video is not None:
            videos[split] = out.video
        engine_times += out.engine_times
        engine_name = out.engine_name if out.engine_times else engine_name
        stiff_inputs += out.stiff_inputs
    stiff = (stiff_cases(cfg, st.model, stiff_inputs, st.free, st.bounds, st.methods["learned"])
             if ev.stiff_cases else [])
    extra = results["learned"].get("extrapolate", {})
    if ev.stiff_cases and extra.get("episodes"):
        # The extrapolate setting (more liquid / grains than any training setting) is a
        # stiff case too: its health comes from the split's own rollouts.
        stiff.append({"case": "extrapolate", "episodes": extra["episodes"], "finite": extra["finite"],
                      "bounded": bounded(extra["finite"], extra["max_speed_m_s"], cfg),
                      "max_speed_m_s": extra["max_speed_m_s"], "chamfer": extra["chamfer_mean"],
                      "note": "all extrapolate episodes; Chamfer as in the rollout error table"})
    verdicts = copy_last_verdicts(results, float(ev.tie_tolerance))
    metrics = {"scenario": cfg.scenario.name, "scale": cfg.scale.name, "materials": index.materials,
               "dynamics_checkpoint": dyn["checkpoint"], "methods": results,
               # What "learned" is in this run: the model from inferred clouds, or a baseline
               # (gt_particles: the same model trained on the simulator's particles).
               "model": cfg.baseline.name if cfg.baseline.name != "none" else "learned",
               "ablation": cfg.ablation.name, "seed": int(cfg.seed), "data_seed": int(cfg.data_seed),
               "source": cfg.dynamics.data.source,
               "frame_stride": st.stride,   # steps, curves and videos are every s-th frame
               "perception_chamfer": perception_err, "perception_floor": floors,
               # What sets that floor: the inferred clouds, or the baseline's particle subset.
               "floor_source": "particle subset" if cfg.dynamics.data.source == "particles" else "inferred clouds",
               "quantities": list(st.quantities),
               "timings": stage_timings(cfg, dyn, results, engine_times, engine_name, st.pts_dir),
               # The validation split's score from training (what picks defaults), beside test's.
               "validation": validation_score(dyn),
               "stability": stiff, "avg_neighbours": dyn.get("avg_neighbours"), "radius_m": dyn.get("radius_m"),
               "tie_tolerance": float(ev.tie_tolerance), "versus_copy_last": verdicts,
               "beats_copy_last": {s: v == "beats copy-last" for s, v in verdicts.items()},
               "rollouts_dir": "rollouts" if ev.save_rollouts else None}
    figures = make_figures(cfg, metrics, videos, st.bounds, st.out_dir)
    write_json_atomic(st.out_dir / "metrics.json", metrics)
    write_csv(st.out_dir / "metrics.csv", metrics)
    report = write_report(st.out_dir / "report.md", metrics, figures)
    log_tensorboard(cfg, metrics, figures)
    return {"report": str(report), "metrics": str(st.out_dir / "metrics.json"), **summary_numbers(metrics)}


