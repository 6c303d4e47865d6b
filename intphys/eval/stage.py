"""``python run.py stage=evaluate``: learned rollouts against the simulator's particles.

For every test episode (interpolate ``test`` and ``extrapolate``, reported separately) the
learned model, the same model with bfloat16 matrix products (``learned_bf16``, for error
against run time; ``eval.bf16_rollouts``) and the copy-last baseline roll out from the
inferred cloud of frame 0 with the known shape states, and every step is scored against
the simulator's particles (Chamfer, EMD; per material). The perception error (inferred
clouds vs particles), the time of every stage, the physics engine's own time and the
stiff/extreme cases are reported next to the errors. Outputs in ``<run dir>/eval/``: metrics.json, metrics.csv,
report.md, error curves, error-vs-run-time plot, rollout GIFs; the same in TensorBoard.
"""

from __future__ import annotations

import copy
import json
import logging
import statistics
from functools import partial
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, open_dict
from tqdm import tqdm

from intphys.baselines import copy_last
from intphys.data.dataset import DatasetIndex, MissingStageOutput, write_json_atomic
from intphys.data.episode import read_episode
from intphys.data.points_io import read_point_clouds
from intphys.dynamics import inference
from intphys.eval import plots
from intphys.eval.report import write_csv, write_report
from intphys.eval.rollouts import fps_indices, free_classes, hold_last, run_rollout, score_step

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
        raise MissingStageOutput(f"no trained dynamics model at {path.parent}. Make it with: python run.py "
                                 f"stage=dynamics scenario={cfg.scenario.name} scale={cfg.scale.name}")
    return json.loads(path.read_text())


def _stage_json(path: Path) -> dict:
    return json.loads(path.read_text()) if path.exists() else {}


def start_cloud(cfg, clouds, ep, free: dict[int, str], name: str) -> tuple[np.ndarray, np.ndarray]:
    """Frame-0 cloud of the free classes: inferred (default) or simulator particles."""
    if cfg.dynamics.data.source == "particles":
        keep = np.isin(ep.class_id, list(free))
        return ep.positions[0][keep], ep.class_id[keep]
    pts, cls = clouds[0]
    keep = np.isin(cls, list(free))
    if not keep.any():
        log.warning("%s frame 0: the inferred cloud has no free-material points; episode skipped", name)
    return pts[keep], cls[keep]


def run_evaluate(cfg: DictConfig) -> dict:
    index = DatasetIndex.from_config(cfg)
    dyn = dynamics_summary(cfg, index)
    model = inference.load_dynamics(dyn["checkpoint"])
    from intphys.dynamics.stage import points_dir
    from intphys.perception.stage import perception_dir

    pts_dir = points_dir(cfg) if cfg.dynamics.data.source == "inferred" else None
    free = free_classes(index.classes, index.materials)
    out_dir = Path(cfg.paths.output_dir) / "eval"
    out_dir.mkdir(parents=True, exist_ok=True)
    bounds = np.array(index.meta["bounds_m"])
    ev = cfg.eval
    methods = active_methods(ev)
    results = {m: {} for m in methods}
    perception_err: dict[str, dict[str, float]] = {}
    engine_times, gifs, engine_name = [], {}, "genesis"
    stiff_inputs = []
    for split in ev.splits:
        paths = index.episode_paths(split)[: ev.max_episodes or None]
        per_method = {m: [] for m in methods}
        perc = {m: [] for m in sorted(set(free.values()))}
        for path in tqdm(paths, desc=f"evaluate {split}", unit="episode"):
            ep = read_episode(path, images=False)
            name = path.stem
            clouds = read_point_clouds(pts_dir / f"{name}.h5")[0] if pts_dir else None
            init_p, init_c = start_cloud(cfg, clouds, ep, free, name)
            if len(init_p) == 0:
                continue
            horizon = min(int(ev.horizon or ep.n_frames - 1), ep.n_frames - 1)
            shapes = {n: ep.shapes[n]["points"] for n in index.shapes}
            for m, fn in methods.items():
                r = run_rollout(fn, model, init_p, init_c, shapes, ep.positions, ep.class_id, horizon, free,
                                int(ev.emd_points), bounds)
                per_method[m].append(r)
                if m == "learned" and split not in gifs:
                    gifs[split] = (r.pred, ep.positions[1:horizon + 1][:, np.isin(ep.class_id, list(free))],
                                   ep.intrinsics[0], ep.extrinsics[0], name)
            if clouds is not None:
                for t, (p, c) in enumerate(clouds):
                    for mat, (ch, _) in score_step(p, c, ep.positions[t], ep.class_id, free, 0).items():
                        if np.isfinite(ch):
                            perc[mat].append(ch)
            engine_times.append(ep.attrs["sim"]["wall_time_s"] / max(ep.n_frames - 1, 1))
            engine_name = ep.attrs["sim"].get("engine", "genesis")
            if split == "test" and len(stiff_inputs) < 2:
                stiff_inputs.append((name, ep, init_p, init_c, shapes, horizon))
        for m in methods:
            results[m][split] = aggregate(per_method[m])
        perception_err[split] = {k: float(np.mean(v)) for k, v in perc.items() if v}
    stiff = stiff_cases(cfg, model, stiff_inputs, free, bounds) if ev.stiff_cases else []
    extra = results["learned"].get("extrapolate", {})
    if ev.stiff_cases and extra.get("episodes"):
        # The extrapolate setting (more liquid / grains than any training setting) is a
        # stiff case too: its health comes from the split's own rollouts.
        stiff.append({"case": "extrapolate", "episodes": extra["episodes"], "finite": extra["finite"],
                      "bounded": extra["clamped"] == 0, "chamfer": extra["chamfer_mean"],
                      "note": "all extrapolate episodes; Chamfer as in the rollout error table"})
    perception = _stage_json(perception_dir(cfg) / "done.json")
    points = _stage_json(pts_dir / "summary.json") if pts_dir else {}
    engine_step = statistics.median(engine_times) if engine_times else None
    learned_step = _first(results["learned"], "time_per_step_s")
    timings = {
        "perception_train_s": perception.get("train_time_s"),
        "points_per_frame_s": points.get("time_per_frame_s"),
        "dynamics_train_s": dyn.get("train_time_s"),
        "dynamics_per_step_s": learned_step,
        "dynamics_per_step_bf16_s": _first(results.get("learned_bf16", {}), "time_per_step_s"),
        "dynamics_per_rollout_s": _first(results["learned"], "time_per_rollout_s"),
        "engine_per_frame_s": engine_step,
        "engine": engine_name,
        "speedup_vs_engine": (engine_step / learned_step) if engine_step and learned_step else None,
    }
    metrics = {"scenario": cfg.scenario.name, "scale": cfg.scale.name, "materials": index.materials,
               "dynamics_checkpoint": dyn["checkpoint"], "methods": results,
               "perception_chamfer": perception_err, "timings": timings, "stability": stiff,
               "avg_neighbours": dyn.get("avg_neighbours"), "radius_m": dyn.get("radius_m"),
               "beats_copy_last": {s: bool(results["learned"][s]["chamfer_mean"]
                                           < results["copy_last"][s]["chamfer_mean"])
                                   for s in results["learned"] if results["learned"][s]["episodes"]}}
    figures = make_figures(cfg, metrics, gifs, out_dir)
    write_json_atomic(out_dir / "metrics.json", metrics)
    write_csv(out_dir / "metrics.csv", metrics)
    report = write_report(out_dir / "report.md", metrics, figures)
    log_tensorboard(cfg, metrics, figures, gifs)
    return {"report": str(report), "metrics": str(out_dir / "metrics.json"), **summary_numbers(metrics)}


def _first(by_split: dict, key: str):
    vals = [v[key] for v in by_split.values() if v.get(key) is not None]
    return vals[0] if vals else None


def aggregate(rs: list) -> dict:
    """Means over episodes: per material and overall, per-step curves, timing, health."""
    if not rs:
        return {"episodes": 0, "chamfer_mean": None, "emd_mean": None}
    mats = sorted(rs[0].chamfer)
    out = {"episodes": len(rs), "finite": all(r.finite for r in rs), "clamped": sum(r.clamped for r in rs)}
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


def stiff_cases(cfg, model, inputs, free, bounds) -> list[dict]:
    """The stiff/extreme cases; each: finite, bounded, error (mean Chamfer)."""
    ev = cfg.eval
    rows = []

    def record(case, rs, note):
        if not rs:
            return
        rows.append({"case": case, "episodes": len(rs), "finite": all(r.finite for r in rs),
                     "bounded": all(r.clamped == 0 for r in rs),
                     "chamfer": float(np.nanmean([r.mean_chamfer for r in rs])), "note": note})

    def roll(init_p, init_c, shapes, ep, horizon):
        return run_rollout(_learned, model, init_p, init_c, shapes, ep.positions, ep.class_id, horizon, free,
                           int(ev.emd_points), bounds)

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
        rs = fast_action_rollouts(cfg, roll, inputs, free)
        record("fast_actions", rs, "episodes generated with actions 2x as fast; start from simulator "
                                   "particles thinned (FPS) to the inferred cloud size")
    return rows


def fast_action_rollouts(cfg, roll, inputs, free) -> list:
    from intphys.sim.isolated import generate_isolated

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
        ep = read_episode(path, images=False)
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


def make_figures(cfg, metrics, gifs, out_dir: Path) -> dict:
    figs = {}
    for metric in ("chamfer", "emd"):
        curves = {f"{m} / {s}": np.array(v[f"{metric}_per_step"]) for m, by in metrics["methods"].items()
                  for s, v in by.items() if v.get(f"{metric}_per_step")}
        if curves:
            path = out_dir / f"{metric}_per_step.png"
            figs[f"{metric}_per_step"] = (path, plots.error_curves(curves, f"{metric} (m)",
                                                                   f"{cfg.scenario.name}: {metric} per step", path))
    pts = [{"label": f"{m} / {s}", "time_s": v["time_per_step_s"], "error": v["chamfer_mean"]}
           for m, by in metrics["methods"].items() for s, v in by.items() if v.get("chamfer_mean") is not None]
    if pts:
        path = out_dir / "error_vs_runtime.png"
        figs["error_vs_runtime"] = (path, plots.error_vs_runtime(
            pts, f"{cfg.scenario.name} ({cfg.scale.name}): error against run time", path,
            metrics["timings"]["engine_per_frame_s"]))
    if cfg.eval.videos:
        for split, (pred, truth, K, E, name) in gifs.items():
            path = out_dir / f"rollout_{split}_{name}.gif"
            figs[f"rollout_{split}"] = (path, plots.rollout_gif(pred, truth, K, E, path))
    return figs


def log_tensorboard(cfg, metrics, figures, gifs) -> None:
    if cfg.logger.name != "tensorboard":
        return
    from lightning.pytorch.loggers import TensorBoardLogger

    tb = TensorBoardLogger(save_dir=str(cfg.logger.save_dir), name="evaluate", version="").experiment
    for m, by in metrics["methods"].items():
        for s, v in by.items():
            for metric in ("chamfer", "emd"):
                for k, val in enumerate(v.get(f"{metric}_per_step") or []):
                    tb.add_scalar(f"eval/{s}/{m}/{metric}", val, k + 1)
    for name, (_, img) in figures.items():
        if img.ndim == 3:
            tb.add_image(f"eval/{name}", img, dataformats="HWC")
        else:  # a rollout GIF (T, H, W, 3): eight frames as an image strip (TensorBoard's
            # video summary needs moviepy 1.x, which Genesis's moviepy 2 replaces)
            tb.add_images(f"eval/{name}", img[np.linspace(0, len(img) - 1, min(8, len(img))).astype(int)],
                          dataformats="NHWC")
    tb.flush()


def summary_numbers(metrics: dict) -> dict:
    ours, base = metrics["methods"]["learned"], metrics["methods"]["copy_last"]
    return {
        "chamfer": {s: v["chamfer_mean"] for s, v in ours.items()},
        "emd": {s: v["emd_mean"] for s, v in ours.items()},
        "copy_last_chamfer": {s: v["chamfer_mean"] for s, v in base.items()},
        "bf16_chamfer": {s: v["chamfer_mean"] for s, v in metrics["methods"].get("learned_bf16", {}).items()},
        "beats_copy_last": metrics["beats_copy_last"],
        "perception_chamfer": metrics["perception_chamfer"],
        "timings": metrics["timings"],
        "stability": [{k: r[k] for k in ("case", "finite", "bounded") if k in r} for r in metrics["stability"]],
    }
