"""The evaluation's figures: per-step error curves, error against run time, the scene
quantities, rollout GIFs (prediction beside the simulator); the same numbers and images
in TensorBoard."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from intphys.evaluate import plots
from intphys.evaluate.motion import floor_name
from intphys.evaluate.rollouts import RolloutResult
from intphys.shared.episode import Episode
from intphys.shared.training import make_logger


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
    label = floor_name(metrics.get("floor_source"))
    floor = {f"{label} / {s}": np.array(f["per_step"], dtype=float)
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
        _add_curve(tb, f"eval/{s}/{floor_name(metrics.get('floor_source')).replace(' ', '_')}", f["per_step"])
    for name, (_, img) in figures.items():
        if img.ndim == 3:
            tb.add_image(f"eval/{name}", img, dataformats="HWC")
        else:  # a rollout GIF (T, H, W, 3): eight frames as an image strip (TensorBoard's
            # video summary needs moviepy 1.x, which Genesis's moviepy 2 replaces)
            tb.add_images(f"eval/{name}", img[np.linspace(0, len(img) - 1, min(8, len(img))).astype(int)],
                          dataformats="NHWC")
    tb.flush()
