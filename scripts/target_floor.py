"""Where a FluidPour rollout's liquid ends: in the target, beside it, or through its floor.

    python -m scripts.target_floor <run dir>/eval [overrides of that run] [--method learned]

For each saved rollout (``eval/rollouts/<split>/<episode>.h5``) of the test and
extrapolate splits, at the last step: the share of the predicted fluid points over the
target container's footprint (inside its inner box in x and y), the share of those below
the inner floor (they went through the bottom: the simulator's never do), and the share
inside the inner box (the poured fraction the evaluation scores), next to the
simulator's at the same frame. The overrides name the run's dataset (they compose the
same config, e.g. ``seed=1``).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from intphys.dynamics.stage import frame_stride
from intphys.evaluate.quantities import box_frame, target_inner
from intphys.evaluate.rollout_files import read_rollouts
from intphys.shared.compose import compose_run_config
from intphys.shared.dataset import DatasetIndex
from intphys.shared.episode import Episode, read_episode


@dataclass
class FloorShares:
    """Shares of one cloud's fluid: over the target's footprint, of those below its inner
    floor, and inside the inner box (NaN: no point in the denominator)."""

    footprint: float
    below_floor: float
    inside: float


def floor_shares(points: np.ndarray, pose: np.ndarray, inner: np.ndarray) -> FloorShares:
    """points (K, 3) of fluid; pose (7,) of the target; inner (3,) its inner size (m)."""
    if len(points) == 0:
        return FloorShares(np.nan, np.nan, np.nan)
    local = box_frame(points, pose)                                     # the target's frame, centre at 0
    over = (np.abs(local[:, :2]) <= inner[:2] / 2).all(axis=1)
    below = local[:, 2] < -inner[2] / 2
    inside = over & (np.abs(local[:, 2]) <= inner[2] / 2)
    return FloorShares(float(over.mean()), float(below[over].mean()) if over.any() else np.nan,
                       float(inside.mean()))



def episode_shares(ep: Episode, points: np.ndarray, class_id: np.ndarray, start_frame: int = 0
                   ) -> tuple[FloorShares, FloorShares]:
    """(predicted, simulated) shares at a rollout's last step: points (H, N, 3), class_id
    (N,); ``ep`` read at the model's frame stride (its frame k is the model's step k)."""
    fluid = ep.classes.index("fluid")
    frame = start_frame + len(points)
    pose = np.asarray(ep.shapes["target_container"]["pose"][frame], dtype=np.float64)
    inner = target_inner(ep)
    return (floor_shares(points[-1][class_id == fluid], pose, inner),
            floor_shares(ep.positions[frame][ep.class_id == fluid], pose, inner))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("eval_dir", type=Path, help="<run dir>/eval of a FluidPour run")
    ap.add_argument("overrides", nargs="*", help="that run's config overrides (its dataset)")
    ap.add_argument("--method", default="learned")
    args = ap.parse_args(argv)
    cfg = compose_run_config(["scenario=fluid_pour", *args.overrides])
    index, stride = DatasetIndex.from_config(cfg), frame_stride(cfg)
    print(f"| split | episode | over the footprint, {args.method} | of those below the floor | inside "
          "| simulator: over / below / inside |")
    print("|---|---|---|---|---|---|")
    for split in ("test", "extrapolate"):
        for path in index.episode_paths(split):
            saved = args.eval_dir / "rollouts" / split / path.name
            if not saved.exists():
                continue
            r = read_rollouts(saved)[args.method]
            p, s = episode_shares(read_episode(path, images=False, frame_stride=stride), r.points, r.class_id, r.start_frame)
            print(f"| {split} | {path.stem} | {p.footprint:.2f} | {p.below_floor:.2f} | {p.inside:.2f} | "
                  f"{s.footprint:.2f} / {s.below_floor:.2f} / {s.inside:.2f} |")


if __name__ == "__main__":
    main()
