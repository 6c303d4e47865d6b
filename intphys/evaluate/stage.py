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
"""

from __future__ import annotations

import copy
import json
import logging
import statistics
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, open_dict
from tqdm import tqdm

from intphys.dynamics import copy_last, inference
from intphys.evaluate import plots
from intphys.evaluate.motion import (
    MaterialMotion,
    above_floor,
    perception_floor,
    score_motion,
    summarise_floor,
    summarise_motion,
)
from intphys.evaluate.quantities import (
    Quantity,
    QuantitySeries,
    resolve,
    summarise_quantity,
)
from intphys.evaluate.report import write_csv, write_report
from intphys.evaluate.rollout_files import write_rollouts
from intphys.evaluate.rollouts import (
    RolloutResult,
    free_classes,
    hold_last,
    run_rollout,
    score_step,
)
from intphys.shared.dataset import (
    DatasetIndex,
    MissingStageOutput,
    make_command,
    write_json_atomic,
)
from intphys.shared.episode import Episode, read_episode
from intphys.shared.points_io import read_point_clouds
from intphys.shared.pointsets import fps_indices
from intphys.shared.training import make_logger

log = logging.getLogger("intphys.evaluate")


def _learned(model, init_points, init_class, shape_points, horizon, bf16: bool = False):
    return inference.rollout(model, init_points, init_class, shape_points, horizon, n_past=0, return_info=True,
                             bf16=bf16)


def _copy_last(model, init_points, init_class, shape_points, horizon):
    return copy_last.rollout(None, init_points, init_class, shape_points, horizon)


METHODS = {"learned": _learned, "learned_bf16": partial(_learned, bf16=True), "copy_last": _copy_last}


def active_methods(ev: DictConfig) -> dict:
    """The rollout methods this evaluation runs: learned (float32), copy-last, and the
    learned model with bfloat16 matrix products unless ``eval.bf16_rollouts`` is off."""
    return {m: fn for m, fn in METHODS.items() if m != "learned_bf16" or ev.bf16_rollouts}


def dynamics_summary(cfg: DictConfig, index: DatasetIndex) -> dict:
    """The trained dynamics stage's summary (checkpoint path), or a clear error."""
    from intphys.dynamics.stage import dynamics_key, points_dir

    source = cfg.dynamics.data.source
    key = dynamics_key(cfg, points_dir(cfg).name if source == "inferred" else "particles")
    path = index.stage_dir("dynamics", key) / "summary.json"
    if not path.exists():
        raise MissingStageOutput(f"no trained dynamics model at {path.parent}. "
                                 f"Make it with: {make_command('dynamics', cfg)}")
    return json.loads(path.read_text())


def _stage_json(path: Path) -> dict:
    return json.loads(path.read_text()) if path.exists() else {}


def start_cloud(cfg, clouds, ep: Episode, free: dict[int, str], name: str) -> tuple[np.ndarray, np.ndarray]:
    """Frame-0 cloud of the free classes: inferred (default), or for the ground-truth-particle
    baseline the particle subset its training draws for this episode (same seed and name)."""
    if cfg.dynamics.data.source == "particles":
        from intphys.dynamics.data import particle_subset  # the selection training uses

        idx = particle_subset(ep.class_id, ep.classes, list(cfg.scenario.materials),
                              cfg.dynamics.data.max_particles, int(cfg.seed), name)
        return ep.positions[0][idx], ep.class_id[idx]
    pts, cls = clouds[0]
    keep = np.isin(cls, list(free))
    if not keep.any():
        log.warning("%s frame 0: the inferred cloud has no free-material points; episode skipped", name)
    return pts[keep], cls[keep]


@dataclass
class EpisodeScores:
    """One method's rollout of one episode: per-step errors, motion per material, scene quantities."""

    rollout: RolloutResult
    motion: dict[str, MaterialMotion]
    quantities: dict[str, QuantitySeries]


def score_episode(r: RolloutResult, ep: Episode, init_p: np.ndarray, free: dict[int, str],
                  quantities: dict[str, Quantity]) -> EpisodeScores:
    """Motion and scene quantities of rollout ``r`` (from ``init_p (N, 3)``) over the steps the simulator has."""
    pred = r.pred[:min(r.steps, ep.n_frames - 1)]
    return EpisodeScores(r, score_motion(pred, r.pred_class, init_p, ep.positions, ep.class_id, free),
                         {n: q.compute(ep, init_p, pred, r.pred_class) for n, q in quantities.items()})


def summarise_method(scores: list[EpisodeScores], quantities: dict[str, Quantity]) -> dict:
    """One method's split-level numbers (``aggregate``, ``summarise_motion``, quantities)."""
    return {**aggregate([s.rollout for s in scores]), **summarise_motion([s.motion for s in scores]),
            "quantities": {n: summarise_quantity([s.quantities[n] for s in scores], q.unit)
                           for n, q in quantities.items()}}


@dataclass
class VideoInput:
    """What a rollout GIF shows (H steps): predicted (H, N, 3) and simulated (H, P, 3)
    matter with a colour per point, each shape's surface points (H, M, 3)."""

    name: str
    pred: np.ndarray
    pred_colours: np.ndarray
    truth: np.ndarray
    truth_colours: np.ndarray
    shapes: list[np.ndarray]


def video_input(r: RolloutResult, ep: Episode, free: dict[int, str], shape_names: list[str], name: str) -> VideoInput:
    """Rollout ``r`` of ``ep`` as its GIF shows it: steps 1..H, the free matter coloured by material."""
    steps = min(r.steps, ep.n_frames - 1)
    keep = np.isin(ep.class_id, list(free))

    def colours(cls):
        return np.array([plots.MATERIAL_COLOURS.get(free[int(c)], "k") for c in cls])

    return VideoInput(name, r.pred[:steps], colours(r.pred_class), ep.positions[1:steps + 1][:, keep],
                      colours(ep.class_id[keep]), [ep.shapes[n]["points"][1:steps + 1] for n in shape_names])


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


def evaluate_split(st: EvalSetup, split: str) -> SplitOutcome:
    """Roll every method out on the split's episodes and score them."""
    ev = st.cfg.eval
    paths = st.index.episode_paths(split)[: ev.max_episodes or None]
    per_method = {m: [] for m in st.methods}
    perc = {m: [] for m in sorted(set(st.free.values()))}
    floors = []
    out = SplitOutcome({}, {}, None)
    stride = st.model.frame_stride   # every method is scored on the frames one model step reaches
    for path in tqdm(paths, desc=f"evaluate {split}", unit="episode"):
        ep = read_episode(path, images=False, frame_stride=stride)
        name = path.stem
        clouds = read_point_clouds(st.pts_dir / f"{name}.h5")[0][::stride] if st.pts_dir else None
        init_p, init_c = start_cloud(st.cfg, clouds, ep, st.free, name)
        if len(init_p) == 0:
            continue
        horizon = min(int(ev.horizon or ep.n_frames - 1), ep.n_frames - 1)
        shapes = {n: ep.shapes[n]["points"] for n in st.index.shapes}
        rollouts = {m: run_rollout(fn, st.model, init_p, init_c, shapes, ep.positions, ep.class_id, horizon,
                                   st.free, int(ev.emd_points), st.bounds, float(ep.attrs["dt"]))
                    for m, fn in st.methods.items()}
        for m, r in rollouts.items():
            per_method[m].append(score_episode(r, ep, init_p, st.free, st.quantities))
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
            floors.append(perception_floor(clouds, ep.positions, ep.class_id, st.free, horizon))
        # Per model step: the simulator's time for the frames one step spans.
        out.engine_times.append(ep.attrs["sim"]["wall_time_s"] / max(ep.n_frames - 1, 1))
        out.engine_name = ep.attrs["sim"].get("engine", "genesis")
        if split == "test" and len(out.stiff_inputs) < 2:
            out.stiff_inputs.append((name, ep, init_p, init_c, shapes, horizon))
    out.methods = {m: summarise_method(per_method[m], st.quantities) for m in st.methods}
    out.perception = {k: float(np.mean(v)) for k, v in perc.items() if v}
    if floors:
        out.floor = summarise_floor(floors)
        for v in out.methods.values():
            v["above_floor"] = above_floor(v["late_chamfer"], out.floor["late_chamfer"])
    return out


def versus_copy_last(ours: float, base: float, tolerance: float) -> str:
    """"beats copy-last" when ``ours`` is at least ``tolerance`` (relative) below the
    copy-last error ``base``, "does not beat copy-last" when that far above, else "ties copy-last"."""
    if not 0 <= tolerance < 1:
        raise ValueError(f"eval.tie_tolerance={tolerance}; allowed: a relative tolerance in [0, 1)")
    if abs(ours - base) < tolerance * base:
        return "ties copy-last"
    return "beats copy-last" if ours < base else "does not beat copy-last"


def copy_last_verdicts(results: dict, tolerance: float) -> dict[str, str]:
    """Per split with episodes: the learned mean Chamfer against copy-last's (``versus_copy_last``)."""
    ours, base = results["learned"], results["copy_last"]
    return {s: versus_copy_last(v["chamfer_mean"], base[s]["chamfer_mean"], tolerance) for s, v in ours.items()
            if v["episodes"] and v["chamfer_mean"] is not None and base[s]["chamfer_mean"] is not None}


def stage_timings(cfg: DictConfig, dyn: dict, results: dict, engine_times: list[float], engine: str,
                  pts_dir: Path | None) -> dict:
    """Time of every stage and of the physics engine, for the error-against-run-time table."""
    from intphys.perception.stage import perception_dir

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
        "dynamics_per_rollout_s": _first(results["learned"], "time_per_rollout_s"),
        "engine_per_frame_s": engine_step,
        "engine": engine,
        "speedup_vs_engine": (engine_step / learned_step) if engine_step and learned_step else None,
    }


def run(cfg: DictConfig) -> dict:
    index = DatasetIndex.from_config(cfg)
    dyn = dynamics_summary(cfg, index)
    from intphys.dynamics.stage import points_dir

    ev = cfg.eval
    st = EvalSetup(cfg, index, inference.load_dynamics(dyn["checkpoint"]), active_methods(ev),
                   free_classes(index.classes, index.materials), resolve(list(cfg.scenario.get("quantities") or [])),
                   points_dir(cfg) if cfg.dynamics.data.source == "inferred" else None,
                   np.array(index.meta["bounds_m"]), Path(cfg.paths.output_dir) / "eval")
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
    stiff = stiff_cases(cfg, st.model, stiff_inputs, st.free, st.bounds) if ev.stiff_cases else []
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
               "source": cfg.dynamics.data.source,
               "frame_stride": st.model.frame_stride,   # steps, curves and videos are every s-th frame
               "perception_chamfer": perception_err, "perception_floor": floors,
               "quantities": list(st.quantities),
               "timings": stage_timings(cfg, dyn, results, engine_times, engine_name, st.pts_dir),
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


def _first(by_split: dict, key: str):
    vals = [v[key] for v in by_split.values() if v.get(key) is not None]
    return vals[0] if vals else None


def aggregate(rs: list) -> dict:
    """Means over episodes: per material and overall, per-step curves, timing, health."""
    if not rs:
        return {"episodes": 0, "chamfer_mean": None, "emd_mean": None}
    mats = sorted(rs[0].chamfer)
    out = {"episodes": len(rs), "finite": all(r.finite for r in rs), "clamped": sum(r.clamped for r in rs),
           "max_speed_m_s": max_speed(rs)}
    for metric in ("chamfer", "emd"):
        per_mat = {}
        for m in mats:
            vals = [getattr(r, metric)[m] for r in rs if len(getattr(r, metric)[m])]
            per_mat[m] = float(np.nanmean(np.concatenate(vals))) if vals else None
        out[metric] = per_mat
        out[f"{metric}_mean"] = float(np.nanmean([v for v in per_mat.values() if v is not None])) \
            if any(v is not None for v in per_mat.values()) else None
        # Per-step curve averaged over materials and episodes (episodes may differ in length).
        steps = max(len(getattr(r, metric)[m]) for r in rs for m in mats)
        curve = np.full((len(rs) * len(mats), steps), np.nan)
        for i, r in enumerate(rs):
            for j, m in enumerate(mats):
                v = getattr(r, metric)[m]
                curve[i * len(mats) + j, :len(v)] = v
        out[f"{metric}_per_step"] = np.nanmean(curve, axis=0).tolist() if steps else []
    out["time_per_rollout_s"] = float(np.median([r.time_s for r in rs]))
    out["time_per_step_s"] = float(np.median([r.time_s / max(r.steps, 1) for r in rs]))
    return out


def max_speed(rs: list) -> float | None:
    """Fastest predicted point over rollouts ``rs`` (m/s); None when no rollout has one."""
    speeds = [r.max_speed_m_s for r in rs if np.isfinite(r.max_speed_m_s)]
    return float(max(speeds)) if speeds else None


def bounded(finite: bool, speed: float | None, cfg) -> bool:
    """A rollout stays physical: finite, and no predicted point faster than the speed
    every simulated episode must stay under (``generate.checks.max_speed_m_s``). Points
    clamped at the scene's floor are matter resting on the table, not a divergence, so
    the clamp count is reported beside this, not part of it."""
    return bool(finite and speed is not None and speed <= float(cfg.generate.checks.max_speed_m_s))


def stiff_cases(cfg, model, inputs, free, bounds) -> list[dict]:
    """The stiff/extreme cases; each: finite, bounded, error (mean Chamfer)."""
    ev = cfg.eval
    rows = []

    def record(case, rs, note):
        if not rs:
            return
        finite = all(r.finite for r in rs)
        rows.append({"case": case, "episodes": len(rs), "finite": finite,
                     "bounded": bounded(finite, max_speed(rs), cfg), "max_speed_m_s": max_speed(rs),
                     "clamped": sum(r.clamped for r in rs),
                     "chamfer": float(np.nanmean([r.mean_chamfer for r in rs])), "note": note})

    def roll(init_p, init_c, shapes, ep, horizon):
        return run_rollout(_learned, model, init_p, init_c, shapes, ep.positions, ep.class_id, horizon, free,
                           int(ev.emd_points), bounds, float(ep.attrs["dt"]))

    if "long_horizon" in ev.stiff_cases:
        rs = [roll(p, c, hold_last(s, 2 * h + 1), ep, 2 * h) for _, ep, p, c, s, h in inputs]
        record("long_horizon", rs, "2x the evaluation horizon; shapes held still after the episode ends; "
                                   "error over the frames the simulator has")
    for case, factor in (("dense_cloud", 4), ("sparse_cloud", 0.25)):
        if case not in ev.stiff_cases:
            continue
        rs = []
        for _, ep, p, c, s, h in inputs:
            if factor > 1:
                spacing = _median_spacing(p)
                rng = np.random.default_rng(0)
                p2 = np.concatenate([p] + [p + rng.normal(0, 0.2 * spacing, p.shape) for _ in range(factor - 1)])
                c2 = np.tile(c, factor)
            else:
                idx = fps_indices(p, max(1, int(len(p) * factor)))
                p2, c2 = p[idx], c[idx]
            rs.append(roll(p2.astype(np.float32), c2, s, ep, h))
        record(case, rs, f"start cloud with {factor}x the inferred points")
    if "fast_actions" in ev.stiff_cases:
        rs = fast_action_rollouts(cfg, roll, inputs, free, model.frame_stride)
        record("fast_actions", rs, "episodes generated with actions 2x as fast; start from simulator "
                                   "particles thinned (FPS) to the inferred cloud size")
    return rows


def fast_action_rollouts(cfg, roll, inputs, free, frame_stride: int = 1) -> list:
    from intphys.generate.stage import generate_isolated

    fast = copy.deepcopy(cfg)  # a shallow DictConfig copy would share (and change) cfg.generate
    with open_dict(fast):
        fast.generate.speed_factor = float(cfg.generate.speed_factor) * 2
        fast.scale.trajectories_per_setting = 1
        fast.scenario.settings = {k: cfg.scenario.settings[k] for k in cfg.eval.fast_actions_settings}
    try:
        ds = DatasetIndex.load(generate_isolated(fast)["root"])
    except Exception as e:  # noqa: BLE001 - reported in the stability table, not fatal
        log.warning("fast-action episodes could not be generated: %s", e)
        return []
    n_init = int(np.median([len(p) for _, _, p, _, _, _ in inputs])) if inputs else 64
    rs = []
    for path in [p for split in ("train", "val", "test", "extrapolate") for p in ds.episode_paths(split)]:
        ep = read_episode(path, images=False, frame_stride=frame_stride)
        keep = np.isin(ep.class_id, list(free))
        p0, c0 = ep.positions[0][keep], ep.class_id[keep]
        idx = fps_indices(p0, n_init)
        shapes = {n: ep.shapes[n]["points"] for n in ds.shapes}
        rs.append(roll(p0[idx], c0[idx], shapes, ep, ep.n_frames - 1))
    return rs


def _median_spacing(p: np.ndarray) -> float:
    if len(p) < 2:
        return 0.01
    t = torch.from_numpy(p[:512])
    d = torch.cdist(t, t)
    d.fill_diagonal_(float("inf"))
    return float(d.min(1).values.median())


def _curves(methods: dict, key: str) -> dict[str, np.ndarray]:
    """``{"<method> / <split>": per-step curve}`` of ``key`` (None -> NaN: a gap in the plot)."""
    return {f"{m} / {s}": np.array(v[key], dtype=float) for m, by in methods.items() for s, v in by.items()
            if v.get(key)}


def _quantity_figure(metrics: dict, name: str, path: Path, title: str) -> np.ndarray | None:
    """Per-step plot of one scene quantity: each method's prediction and the simulator's
    value (dashed), or each method's error for a quantity that is an error."""
    q = {m: {s: v["quantities"][name] for s, v in by.items() if name in v.get("quantities", {})}
         for m, by in metrics["methods"].items()}
    unit = next((x["unit"] for by in q.values() for x in by.values()), "")
    if any(x["pred_per_step"] for by in q.values() for x in by.values()):
        curves = _curves(q, "pred_per_step")
        # copy-last never has a non-finite step: its simulator curve has no gaps.
        sim = q.get("copy_last") or next(iter(q.values()))
        refs = {f"simulator / {s}": np.array(x["sim_per_step"], dtype=float) for s, x in sim.items()
                if x["sim_per_step"]}
    else:
        curves, refs = _curves(q, "abs_error_per_step"), None
    if not curves:
        return None
    return plots.error_curves(curves, f"{name} ({unit})", title, path, refs)


def make_figures(cfg, metrics: dict, videos: dict[str, VideoInput], bounds: np.ndarray, out_dir: Path) -> dict:
    """Every figure of the report: ``{name: (path, RGB array or GIF frames)}``."""
    figs = {}
    scene = cfg.scenario.name
    floor = {f"perception floor / {s}": np.array(f["per_step"], dtype=float)
             for s, f in metrics["perception_floor"].items() if f["per_step"]}
    for key, ylabel, what, refs in (("chamfer_per_step", "Chamfer (m)", "Chamfer", floor),
                                    ("emd_per_step", "EMD (m)", "EMD", None),
                                    ("chamfer_matched_per_step", "density-matched Chamfer (m)",
                                     "density-matched Chamfer", floor)):
        curves = _curves(metrics["methods"], key)
        if curves:
            path = out_dir / f"{key}.png"
            figs[key] = (path, plots.error_curves(curves, ylabel, f"{scene}: {what} per step", path, refs))
    for name in metrics["quantities"]:
        path = out_dir / f"{name}_per_step.png"
        img = _quantity_figure(metrics, name, path, f"{scene}: {name} per step")
        if img is not None:
            figs[f"{name}_per_step"] = (path, img)
    pts = [{"label": f"{m} / {s}", "time_s": v["time_per_step_s"], "error": v["chamfer_mean"]}
           for m, by in metrics["methods"].items() for s, v in by.items() if v.get("chamfer_mean") is not None]
    if pts:
        path = out_dir / "error_vs_runtime.png"
        figs["error_vs_runtime"] = (path, plots.error_vs_runtime(
            pts, f"{scene} ({cfg.scale.name}): error against run time", path,
            metrics["timings"]["engine_per_frame_s"]))
    if cfg.eval.videos:
        shown = {s: v for s, v in videos.items() if len(v.pred)}   # a zero-step rollout has nothing to show
        for split, v in shown.items():
            path = out_dir / f"rollout_{split}_{v.name}.gif"
            figs[f"rollout_{split}"] = (path, plots.rollout_video(v.pred, v.pred_colours, v.truth, v.truth_colours,
                                                                  v.shapes, bounds, "learned", path))
    return figs


SUMMARY_SCALARS = ("motion_ratio", "centroid_error", "chamfer_matched", "late_chamfer")


def _add_curve(tb, tag: str, values) -> None:
    for k, val in enumerate(values or []):
        if val is not None:
            tb.add_scalar(tag, val, k + 1)


def log_tensorboard(cfg, metrics: dict, figures: dict) -> None:
    """Curves, scalars and figures to the configured logger's writer (when it has one)."""
    logger = make_logger(cfg, "evaluate")
    tb = getattr(logger, "experiment", None)
    if not hasattr(tb, "add_scalar"):
        return
    for m, by in metrics["methods"].items():
        for s, v in by.items():
            for key in ("chamfer", "emd", "chamfer_matched"):
                _add_curve(tb, f"eval/{s}/{m}/{key}", v.get(f"{key}_per_step"))
            for name, q in v.get("quantities", {}).items():
                _add_curve(tb, f"eval/{s}/{m}/{name}", q["pred_per_step"] or q["abs_error_per_step"])
                if m == "copy_last" and q["sim_per_step"]:
                    _add_curve(tb, f"eval/{s}/simulator/{name}", q["sim_per_step"])
            for key in SUMMARY_SCALARS:
                for mat, val in (v.get(key) or {}).items():
                    if val is not None:
                        tb.add_scalar(f"eval/{s}/{m}/{key}/{mat}", val, 0)
    for s, f in metrics["perception_floor"].items():
        _add_curve(tb, f"eval/{s}/perception_floor", f["per_step"])
    for name, (_, img) in figures.items():
        if img.ndim == 3:
            tb.add_image(f"eval/{name}", img, dataformats="HWC")
        else:  # a rollout GIF (T, H, W, 3): eight frames as an image strip (TensorBoard's
            # video summary needs moviepy 1.x, which Genesis's moviepy 2 replaces)
            tb.add_images(f"eval/{name}", img[np.linspace(0, len(img) - 1, min(8, len(img))).astype(int)],
                          dataformats="NHWC")
    tb.flush()


def _mean(values) -> float | None:
    vals = [v for v in values if v is not None]
    return float(np.mean(vals)) if vals else None


def summary_numbers(metrics: dict) -> dict:
    """What the CLI prints after a run (``intphys.cli.pipeline_summary``)."""
    ours, base = metrics["methods"]["learned"], metrics["methods"]["copy_last"]
    return {
        "chamfer": {s: v["chamfer_mean"] for s, v in ours.items()},
        "emd": {s: v["emd_mean"] for s, v in ours.items()},
        "copy_last_chamfer": {s: v["chamfer_mean"] for s, v in base.items()},
        "bf16_chamfer": {s: v["chamfer_mean"] for s, v in metrics["methods"].get("learned_bf16", {}).items()},
        "beats_copy_last": metrics["beats_copy_last"],
        "versus_copy_last": metrics["versus_copy_last"],
        "late_chamfer": {s: v.get("late_chamfer_mean") for s, v in ours.items()},
        "copy_last_late_chamfer": {s: v.get("late_chamfer_mean") for s, v in base.items()},
        "floor_late_chamfer": {s: _mean(f["late_chamfer"].values()) for s, f in metrics["perception_floor"].items()},
        "motion_ratio": {s: v.get("motion_ratio") or {} for s, v in ours.items()},
        "quantity_last_error": {s: {n: q["last_abs_error"] for n, q in v.get("quantities", {}).items()}
                                for s, v in ours.items()},
        "perception_chamfer": metrics["perception_chamfer"],
        "timings": metrics["timings"],
        "stability": [{k: r[k] for k in ("case", "finite", "bounded") if k in r} for r in metrics["stability"]],
    }
