"""Point read-out speed: grid query + threshold + segmentation + FPS per frame, naive vs. carved.

    python -m benchmarks.bench_points [--scales paper small] [--scenarios fluid_pour ...]
                                      [--repeats 5] [--frames 3] [--threads 2]

For each scale and scene a few frames are made by the analytic stand-in generator
(real renderer, the scale's image size and particle counts), and the scale's
perception config is built: at ``paper`` the 40^3 / 70^3 grids and the paper-width
field (5 blocks of 512), at ``small`` the small grids and field. The network runs with
random weights; so that threshold, segmentation and FPS see realistic point counts,
its density output is replaced (after it is computed, so its cost stays in the timing)
by one that is opaque within one voxel of the frame's true particles and shape points.

Per frame, the median over ``--repeats`` runs of ``PointExtractor.frame``: "naive"
evaluates the field on the whole grid, "carved" only where the masks of all views allow
(identical clouds, checked). The encoder (all views, once per frame) is timed apart.
The ratio is naive / carved within the same run. Shared machines: the load average is
printed with the table.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from intphys.generate.synthetic import write_synthetic_dataset
from intphys.perception.stage import build_parts
from intphys.perception.views import encode_views
from intphys.points.extract import Grid, Projection
from intphys.points.stage import make_extractor
from intphys.shared.cameras import camera_centres
from intphys.shared.compose import compose_config, scenario_names
from intphys.shared.dataset import DatasetIndex
from intphys.shared.episode import read_episode

SCENES = scenario_names()   # every conf/scenario/*.yaml


class TrueOccupancyField(nn.Module):
    """Runs ``field.density`` (cost), returns density 1e4 on voxels near the true points."""

    def __init__(self, field: nn.Module, grid: Grid, occupied: torch.Tensor):
        super().__init__()
        self.field, self.grid, self.occupied = field, grid, occupied

    def density(self, x, views):
        net = self.field.density(x, views)
        n = self.grid.resolution
        ijk = ((x[0] - torch.from_numpy(self.grid.origin).float()) / self.grid.voxel).floor().long().clamp(0, n - 1)
        occ = self.occupied[(ijk[:, 0] * n + ijk[:, 1]) * n + ijk[:, 2]]
        return net * 0.0 + occ.float()[None] * 1e4


def true_occupancy(grid: Grid, points: np.ndarray) -> torch.Tensor:
    """Grid cells (G,) within one voxel (3x3x3) of any of points (N, 3)."""
    n = grid.resolution
    ijk = np.floor((points - grid.origin) / grid.voxel).astype(int)
    ijk = ijk[np.all((ijk >= 0) & (ijk < n), axis=1)]
    occ = torch.zeros(1, 1, n, n, n)
    occ[0, 0, ijk[:, 0], ijk[:, 1], ijk[:, 2]] = 1.0
    occ = torch.nn.functional.max_pool3d(occ, 3, stride=1, padding=1)
    return occ.view(-1) > 0.5


def bench(scale: str, scene: str, root: Path, frames: int, repeats: int) -> dict:
    cfg = compose_config([f"scenario={scene}", f"scale={scale}", "generate.engine=analytic", "device=cpu",
                          "scale.trajectories_per_setting=1", f"scale.frames={max(frames, 3)}"], root)
    write_synthetic_dataset(cfg)
    index = DatasetIndex.from_config(cfg)
    ep = read_episode(index.episode_paths("test")[0] if index.episode_paths("test") else index.episode_paths("train")[0])
    encoder, field, _ = build_parts(cfg)
    encoder.eval(), field.eval()
    ex = make_extractor(cfg, index)
    T, V, H, W = ep.masks.shape
    K, E = torch.from_numpy(ep.intrinsics).float(), torch.from_numpy(ep.extrinsics).float()
    proj = Projection.of(ex.points, K, E, (H, W))
    cams = camera_centres(E)
    rows = {"encoder": [], "naive": [], "carved": [], "carved_pts": [], "kept": []}
    for t in range(frames):
        gt = np.concatenate([ep.positions[t]] + [s["points"][t] for s in ep.shapes.values()])
        stand_in = TrueOccupancyField(field, ex.grid, true_occupancy(ex.grid, gt))
        masks = torch.from_numpy(ep.masks[t]).long()
        imgs = torch.from_numpy(ep.images[t][None]).permute(0, 1, 4, 2, 3).float() / 255.0
        with torch.inference_mode():
            enc_times = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                views = encode_views(encoder, imgs, K[None], E[None])
                enc_times.append(time.perf_counter() - t0)
        rows["encoder"].append(statistics.median(enc_times))
        clouds = {}
        for mode in ("naive", "carved"):
            ex.carve = mode == "carved"
            times = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                clouds[mode] = ex.frame(stand_in, views, masks, proj, cams)
                times.append(time.perf_counter() - t0)
            rows[mode].append(statistics.median(times))
        if not np.array_equal(clouds["naive"].points, clouds["carved"].points):
            raise AssertionError(f"{scale}/{scene} frame {t}: carved and naive clouds differ")
        rows["carved_pts"].append(clouds["carved"].stats["carved"])
        rows["kept"].append(clouds["carved"].stats["kept"])
    med = {k: statistics.median(v) for k, v in rows.items()}
    return {"scale": scale, "scene": scene, "grid": f"{ex.grid.resolution}^3", "images": f"{V}x{H}x{W}",
            "width": f"{cfg.perception.field.n_blocks}x{cfg.perception.field.width}", **med,
            "ratio": med["naive"] / med["carved"]}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scales", nargs="+", default=["paper", "small"])
    ap.add_argument("--scenarios", nargs="+", default=list(SCENES))
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--frames", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--root", default=None, help="data folder (default: a temporary one)")
    ap.add_argument("--quick", action="store_true",
                    help="a smoke run: tiny scale, one scene, one frame, one repeat (numbers not for quoting)")
    args = ap.parse_args(argv)
    if args.quick:
        args.scales, args.scenarios, args.repeats, args.frames = ["tiny"], ["granular_push"], 1, 1
    torch.set_num_threads(args.threads)
    with tempfile.TemporaryDirectory(prefix="bench_points_") as scratch:   # removed at the end
        root = Path(args.root) if args.root else Path(scratch)
        results = [bench(s, sc, root, args.frames, args.repeats) for s in args.scales for sc in args.scenarios]
    print(f"\nthreads {torch.get_num_threads()}, load average {os.getloadavg()[0]:.2f}, "
          f"median of {args.repeats} runs x {args.frames} frames\n")
    print("| scale | scene | grid | images | field | encoder s | naive s/frame | carved s/frame | naive/carved "
          "| carved points | kept points |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in results:
        print(f"| {r['scale']} | {r['scene']} | {r['grid']} | {r['images']} | {r['width']} | {r['encoder']:.3f} "
              f"| {r['naive']:.3f} | {r['carved']:.3f} | {r['ratio']:.1f}x | {r['carved_pts']:.0f} "
              f"| {r['kept']:.0f} |")


if __name__ == "__main__":
    main()
