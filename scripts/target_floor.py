"""Where a FluidPour rollout's liquid ends: in the target, beside it, or through its floor.

    python -m scripts.target_floor <run dir>/eval [overrides of that run] [--method learned] [--clouds]

For each saved rollout (``eval/rollouts/<split>/<episode>.h5``) of the test and
extrapolate splits, at the last step: the share of the predicted fluid points over the
target container's footprint (inside its inner box in x and y), the share of those below
the inner floor (they went through the bottom: the simulator's never do), and the share
inside the inner box (the poured fraction the evaluation scores), next to the
simulator's at the same frame. The overrides name the run's dataset (they compose the
same config, e.g. ``seed=1``). ``--clouds`` adds the same shares of the inferred cloud
of that frame (the run's read-out, what the model was trained on): how far perception
alone is from the simulator. The last line gives the mean absolute poured-fraction error
of each against the simulator.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from intphys.dynamics.stage import frame_stride
from intphys.evaluate.quantities import target_inner
from intphys.generate.geometry import to_shape_frame
from intphys.evaluate.rollout_files import read_rollouts
from intphys.shared.compose import compose_run_config
from intphys.shared.dataset import DatasetIndex
from intphys.shared.episode import Episode, read_episode
from intphys.shared.paths import existing_points_dir
from intphys.shared.points_io import read_point_clouds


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
    local = to_shape_frame(points, pose)                                # the target's frame, centre at 0
    over = (np.abs(local[:, :2]) <= inner[:2] / 2).all(axis=1)
    below = local[:, 2] < -inner[2] / 2
    inside = over & (np.abs(local[:, 2]) <= inner[2] / 2)
    return FloorShares(float(over.mean()), float(below[over].mean()) if over.any() else np.nan,
                       float(inside.mean()))



def episode_shares(ep: Episode, points: np.ndarray, class_id: np.ndarray, start_frame: int = 0,
                   cloud: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[FloorShares, ...]:
    """(predicted, simulated) shares at a rollout's last step, and the inferred cloud's
    when ``cloud`` (points (K, 3), class ids (K,): the read-out of that frame) is given:
    points (H, N, 3), class_id (N,); ``ep`` read at the model's frame stride (its frame k
    is the model's step k)."""
    fluid = ep.classes.index("fluid")
    frame = last_frame(points, start_frame)
    pose = np.asarray(ep.shapes["target_container"]["pose"][frame], dtype=np.float64)
    inner = target_inner(ep)
    out = (floor_shares(points[-1][class_id == fluid], pose, inner),
           floor_shares(ep.positions[frame][ep.class_id == fluid], pose, inner))
    return out if cloud is None else (*out, floor_shares(cloud[0][cloud[1] == fluid], pose, inner))


def last_frame(points: np.ndarray, start_frame: int = 0) -> int:
    """The frame (at the model's stride) a rollout of ``points (H, N, 3)`` ends on."""
    return start_frame + len(points)


def _row(s: FloorShares) -> str:
    return f"{s.footprint:.2f} | {s.below_floor:.2f} | {s.inside:.2f}"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("eval_dir", type=Path, help="<run dir>/eval of a FluidPour run")
    ap.add_argument("overrides", nargs="*", help="that run's config overrides (its dataset)")
    ap.add_argument("--method", default="learned")
    ap.add_argument("--clouds", action="store_true", help="also the run's inferred cloud of the same frame")
    args = ap.parse_args(argv)
    cfg = compose_run_config(["scenario=fluid_pour", *args.overrides])
    index, stride = DatasetIndex.from_config(cfg), frame_stride(cfg)
    clouds_dir = existing_points_dir(cfg) if args.clouds else None
    head = f"| split | episode | over the footprint, {args.method} | of those below the floor | inside "
    cols = "|---|---|---|---|---|---|"
    if clouds_dir:
        head, cols = head + "| inferred cloud: over / below / inside ", cols + "---|"
    print(head + "| simulator: over / below / inside |")
    print(cols)
    errors: dict[str, list[float]] = {}
    for split in ("test", "extrapolate"):
        for path in index.episode_paths(split):
            saved = args.eval_dir / "rollouts" / split / path.name
            if not saved.exists():
                continue
            r = read_rollouts(saved)[args.method]
            cloud = None
            if clouds_dir:
                cloud = read_point_clouds(clouds_dir / path.name)[0][::stride][last_frame(r.points, r.start_frame)]
            ep = read_episode(path, images=False, frame_stride=stride)
            p, s, *c = episode_shares(ep, r.points, r.class_id, r.start_frame, cloud)
            errors.setdefault(f"{split} {args.method}", []).append(abs(p.inside - s.inside))
            extra = ""
            if c:
                errors.setdefault(f"{split} inferred cloud", []).append(abs(c[0].inside - s.inside))
                extra = f"{c[0].footprint:.2f} / {c[0].below_floor:.2f} / {c[0].inside:.2f} | "
            print(f"| {split} | {path.stem} | {_row(p)} | {extra}{s.footprint:.2f} / {s.below_floor:.2f} / "
                  f"{s.inside:.2f} |")
    print("mean |inside - simulator's| at the last step: " +
          ", ".join(f"{k} {np.nanmean(v):.3f}" for k, v in errors.items()))


if __name__ == "__main__":
    main()
