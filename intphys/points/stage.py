"""The points stage: labelled point clouds read out of the trained perception field.

``run(cfg)`` reads, for every frame of every episode (all splits), the clouds of the
finished perception run (``points.extract``: grid, threshold, labels, FPS), writes one
``<episode>.h5`` per episode under ``<dataset>/points/<points key>`` and scores them
against the simulator's particles (``points.quality``). A file whose checkpoint stamp
matches is reused, so an interrupted run resumes where it stopped.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import h5py
import numpy as np
from omegaconf import DictConfig

from intphys.perception.stage import load_trained
from intphys.points.extract import Grid, PointExtractor
from intphys.points.quality import chamfer_by_class
from intphys.points.solids import shape_boxes, solid_masks
from intphys.shared.config import fps_ratio, render_opacity
from intphys.shared.dataset import SPLIT_NAMES, DatasetIndex, write_json_atomic
from intphys.shared.episode import read_episode
from intphys.shared.locks import key_lock
from intphys.shared.materials import MATERIAL_OF_CLASS
from intphys.shared.paths import perception_key, points_dir, points_key, readout_grid
from intphys.shared.points_io import read_point_clouds, write_point_clouds
from intphys.shared.training import resolve_accelerator

log = logging.getLogger("intphys.points")


def read_grid(cfg: DictConfig) -> Grid:
    """The read-out grid of the scenario at this scale."""
    centre, extent, resolution = readout_grid(cfg)
    return Grid(centre, extent, resolution)


def see_through_classes(cfg: DictConfig, classes: list[str]) -> tuple[int, ...]:
    """Class ids the carving treats as background: with ``readout.see_through_glass``, the
    scenario's translucent classes (``scenario.render.opacity`` below 1); else none."""
    if not cfg.perception.readout.get("see_through_glass", False):
        return ()
    return tuple(classes.index(name) for name, a in render_opacity(cfg.scenario).items() if a < 1.0)


def make_extractor(cfg: DictConfig, index: DatasetIndex) -> PointExtractor:
    r = cfg.perception.readout
    classes = index.classes
    return PointExtractor(grid=read_grid(cfg), classes=tuple(range(1, len(classes))), n_classes=len(classes),
                          fps_ratio=fps_ratio(cfg.scenario, cfg.scale), threshold=float(r.threshold),
                          carve=bool(r.carve), dilate_px=int(r.dilate_px), block=int(r.block),
                          frames_per_encode=int(r.frames_per_encode),
                          occluder_threshold=float(r.occluder_threshold), min_views=int(r.min_views),
                          min_neighbours=int(r.get("min_neighbours", 0)),
                          see_through=see_through_classes(cfg, list(classes)),
                          free_classes=tuple(i for i, c in enumerate(classes)
                                             if MATERIAL_OF_CLASS.get(c) in index.materials))


class KnownSolids:
    """Per episode, the (T, G) mask of grid points inside a known shape's walls
    (``perception.readout.carve_known_solids``; ``points.solids``); the boxes of each
    setting are built once."""

    def __init__(self, cfg: DictConfig, grid_points: np.ndarray):
        self.cfg, self.grid_points, self.boxes = cfg, grid_points, {}

    def of(self, ep) -> np.ndarray:
        setting = str(ep.attrs["setting"])
        if setting not in self.boxes:
            self.boxes[setting] = shape_boxes(self.cfg, setting)
        poses = {name: ep.shapes[name]["pose"] for name in self.boxes[setting] if name in ep.shapes}
        return solid_masks(self.grid_points, self.boxes[setting], poses)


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


def run(cfg: DictConfig) -> dict:
    """Read labelled point clouds for every frame of every episode (all splits); Chamfer vs. particles."""
    with key_lock(points_dir(cfg), f"[points] {points_key(cfg)}"):   # one job reads a key's clouds at a time
        return _read_clouds(cfg)


def _read_clouds(cfg: DictConfig) -> dict:
    index = DatasetIndex.from_config(cfg)
    encoder, field, ckpt = load_trained(cfg)
    device = "cuda" if resolve_accelerator(str(cfg.device)) == "gpu" else "cpu"
    encoder, field = encoder.to(device), field.to(device)
    out_dir = points_dir(cfg)
    out_dir.mkdir(parents=True, exist_ok=True)
    extractor = make_extractor(cfg, index)
    carve_solids = bool(cfg.perception.readout.get("carve_known_solids", False))
    solids = KnownSolids(cfg, extractor.points.numpy().astype(np.float64)) if carve_solids else None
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
                                           device=device, solids=None if solids is None else solids.of(ep))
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
                    "carve_known_solids": carve_solids,
                    "in_solid_dropped": int(sum(fc.stats.get("in_solid", 0) for fc in frames)),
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
