"""What a Chamfer loss against the inferred clouds prefers: no motion or the true motion?

    python scripts/objective_check.py [scenario=fluid_pour] [--split train] [--stride 4]

For windows from frame 0 of each episode of the split, k frames ahead, it prints the mean
Chamfer distance to the inferred cloud of frame k of: the inferred cloud of frame 0
(copy-last), that cloud shifted by the simulator's centroid motion, and the simulator's
particles thinned by FPS to the same count (the true future). Free material ``fluid``
(or the scene's first). Reads the points stage's clouds of the default run
(docs/dynamics.md, "The ladder").
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from intphys.points.stage import points_dir
from intphys.shared.compose import compose_run_config
from intphys.shared.dataset import DatasetIndex
from intphys.shared.episode import read_episode
from intphys.shared.points_io import read_point_clouds
from intphys.shared.pointsets import chamfer_distance, fps_indices


def cd(a: np.ndarray, b: np.ndarray) -> float:
    return float(chamfer_distance(torch.from_numpy(a.astype(np.float32)), torch.from_numpy(b.astype(np.float32))))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("overrides", nargs="*", help="config overrides, e.g. scenario=fluid_pour")
    ap.add_argument("--split", default="train")
    ap.add_argument("--stride", type=int, default=4, help="frames between the compared clouds")
    args = ap.parse_args(argv)
    cfg = compose_run_config(args.overrides)
    index = DatasetIndex.from_config(cfg)
    free = [c for c in ("fluid", "granular", "cube") if c in index.classes][0]
    cls = index.classes.index(free)
    rows: dict[int, list[tuple[float, float, float]]] = {}
    for path in index.episode_paths(args.split):
        ep = read_episode(path, images=False)
        clouds, _ = read_point_clouds(points_dir(cfg) / path.name)
        inferred = [p[c == cls] for p, c in clouds]
        sim = ep.positions[:, ep.class_id == cls]
        start = inferred[0]
        if len(start) < 2:
            continue
        for k in range(args.stride, len(inferred), args.stride):
            if len(inferred[k]) < 2:
                continue
            shift = sim[k].mean(0) - sim[0].mean(0)
            true = sim[k][fps_indices(sim[k], len(start))]
            rows.setdefault(k, []).append((cd(start, inferred[k]), cd(start + shift, inferred[k]),
                                           cd(true, inferred[k])))
    print(f"{cfg.scenario.name}, {args.split} split, {free}: Chamfer (m) to the inferred cloud k frames ahead")
    print("| frames ahead | copy-last | shifted start | simulator (FPS) | episodes |")
    print("|---|---|---|---|---|")
    for k, v in sorted(rows.items()):
        a = np.array(v)
        print(f"| {k} | {a[:, 0].mean():.4f} | {a[:, 1].mean():.4f} | {a[:, 2].mean():.4f} | {len(a)} |")


if __name__ == "__main__":
    main()
