"""The generate stage's wall time against its worker count (``generate.workers``): a
whole dataset from an empty cache, the run's own dataset plus the fast-action one, as
``python run.py stage=generate`` makes them.

    python -m benchmarks.bench_generate_workers [--scene fluid_pour] [--scale tiny]
                                                [--workers 1 2] [--repeats 3] [--quick]

Each repeat starts from an empty data cache; Genesis's own kernel cache (~/.cache) is
kept, as on any machine after its first run. The table gives the median wall time per
worker count, the ratio against the first count (the baseline, measured in the same
invocation), and whether every repeat stored the same episodes as the baseline's first
(bit for bit: an episode must not depend on the worker count).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from intphys.generate.pool import available_cores, generate_in_workers
from intphys.generate.stage import datasets_of_run
from intphys.shared.compose import compose_config
from intphys.shared.dataset import DatasetIndex, dataset_root
from intphys.shared.episode import read_episode


def positions_of(cfgs) -> dict[str, np.ndarray]:
    """Every stored episode's particle positions, by dataset and episode name."""
    out = {}
    for d, cfg in enumerate(cfgs):
        ds = DatasetIndex.load(dataset_root(cfg))
        for split in ("train", "val", "test", "extrapolate"):
            for path in ds.episode_paths(split):
                out[f"{d}/{path.stem}"] = read_episode(path, images=False).positions
    return out


def same_episodes(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def time_generation(scene: str, scale: str, workers: int, overrides: list[str]) -> tuple[float, dict, int]:
    """One generation into an empty cache (removed afterwards): wall seconds, positions,
    episodes stored."""
    with tempfile.TemporaryDirectory(prefix="bench_generate_workers_") as cache:
        cfg = compose_config([f"scenario={scene}", f"scale={scale}", f"generate.workers={workers}", *overrides],
                             Path(cache))
        cfgs = datasets_of_run(cfg)
        t0 = time.perf_counter()
        generate_in_workers(cfgs, workers)
        wall = time.perf_counter() - t0
        pos = positions_of(cfgs)
    return wall, pos, len(pos)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="fluid_pour")
    ap.add_argument("--scale", default="tiny")
    ap.add_argument("--workers", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true",
                    help="a smoke run of the table: the analytic stand-in engine, tiny GranularPush, "
                         "1 and 2 workers, 1 repeat (numbers not for quoting)")
    args = ap.parse_args(argv)
    overrides: list[str] = []
    if args.quick:
        args.scene, args.scale, args.workers, args.repeats = "granular_push", "tiny", [1, 2], 1
        overrides = ["generate.engine=analytic"]
    rows, reference, base = [], None, None
    for workers in args.workers:
        times, same, count = [], True, 0
        for r in range(args.repeats):
            wall, pos, count = time_generation(args.scene, args.scale, workers, overrides)
            reference = pos if reference is None else reference
            same = same and same_episodes(reference, pos)
            times.append(wall)
            print(f"{workers} worker(s), repeat {r + 1}: {wall:.1f} s, {count} episodes", flush=True)
        med = statistics.median(times)
        base = med if base is None else base
        rows.append((workers, count, med, med / base, same))
    print(f"\n{args.scene}, {args.scale} scale, the run's dataset + the fast-action one, empty data cache, "
          f"median of {args.repeats}, {available_cores()} cores")
    head = ("workers", "episodes", "wall s", f"ratio vs {args.workers[0]}", "same episodes as the baseline")
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for workers, count, med, ratio, same in rows:
        print(f"| {workers} | {count} | {med:.1f} | {ratio:.2f}x | {'yes' if same else 'NO'} |")


if __name__ == "__main__":
    main()
