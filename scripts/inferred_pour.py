"""How much of the liquid the inferred clouds put in FluidPour's target, against the simulator.

    python -m scripts.inferred_pour [scenario=fluid_pour] [--stride 4]

For every episode of the dataset, at every ``stride``-th frame: the share of the inferred
cloud's fluid points inside the target container's inner box, next to the simulator's
poured fraction (the share of its fluid particles there), and the fluid point counts of
the first and last clouds. Then a summary over the episodes: the range of both shares at
the last frame, their correlation across episodes and mean absolute difference, and the
inferred share before the simulator's liquid reaches the target (points labelled fluid
inside the empty target). With ``--regions``, where the clouds are right and wrong: per
region (inside the source container, inside the target, elsewhere) the share of the
inferred fluid points with a simulated fluid particle within ``--radius`` (precision)
and the share of the particles with an inferred point within it (recall), over the
validation and test episodes at every (2 x ``stride``)-th frame. A dynamics model
trained on the clouds can at best learn what they hold (docs/dynamics.md, "what limits FluidPour"). Reads the points stage's clouds
of the run the overrides name.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from intphys.evaluate.quantities import fraction_inside, inside_box, source_inner, target_inner
from intphys.points.stage import points_dir
from intphys.shared.compose import compose_run_config
from intphys.shared.dataset import DatasetIndex
from intphys.shared.episode import Episode, read_episode
from intphys.shared.points_io import read_point_clouds

# The simulator's share below which its liquid has not reached the target yet.
NOT_POURED = 0.01


@dataclass
class PourSeries:
    """One episode at frames 0, s, 2s, ...: inferred (F,) and simulated (F,) shares of the
    fluid inside the target (NaN where a cloud has no fluid point), counts (F,) of the
    inferred fluid points."""

    frames: np.ndarray
    inferred: np.ndarray
    simulated: np.ndarray
    counts: np.ndarray


def pour_series(ep: Episode, clouds: list[tuple[np.ndarray, np.ndarray]], stride: int = 4) -> PourSeries:
    """Shares of ``ep``'s fluid inside its target for the inferred ``clouds`` (one
    (points (K_t, 3), class_id (K_t,)) pair per frame) and for the simulator's particles."""
    fluid = ep.classes.index("fluid")
    frames = np.arange(0, min(len(clouds), ep.n_frames), stride)
    inferred = [clouds[t][0][clouds[t][1] == fluid] for t in frames]      # ragged: (K_t, 3) per frame
    poses, inner = ep.shapes["target_container"]["pose"][frames], target_inner(ep)
    return PourSeries(frames, fraction_inside(inferred, poses, inner),
                      fraction_inside(ep.positions[frames][:, ep.class_id == fluid], poses, inner),
                      np.array([len(p) for p in inferred], dtype=np.float64))


def summarise(series: dict[str, PourSeries]) -> dict[str, float]:
    """Last-frame ranges, correlation and mean |difference| across episodes; the mean
    inferred share over the frames before the simulator's liquid reaches the target."""
    last_inf = np.array([s.inferred[-1] for s in series.values()])
    last_sim = np.array([s.simulated[-1] for s in series.values()])
    before = np.concatenate([s.inferred[s.simulated < NOT_POURED] for s in series.values()])
    ok = np.isfinite(last_inf)
    corr = float(np.corrcoef(last_inf[ok], last_sim[ok])[0, 1]) if ok.sum() > 2 else float("nan")
    return {"last_inferred_min": float(np.nanmin(last_inf)), "last_inferred_max": float(np.nanmax(last_inf)),
            "last_simulated_min": float(last_sim.min()), "last_simulated_max": float(last_sim.max()),
            "last_correlation": corr, "last_mean_abs_difference": float(np.nanmean(np.abs(last_inf - last_sim))),
            "inferred_share_before_pour": float(np.nanmean(before)) if before.size else float("nan")}


REGIONS = ("source", "target", "elsewhere")


def _regions(x: np.ndarray, poses: dict[str, np.ndarray], inner: dict[str, np.ndarray]) -> np.ndarray:
    """(K,) index into ``REGIONS`` of points x (K, 3): source, target, else elsewhere."""
    code = np.full(len(x), 2)
    for k, name in ((1, "target"), (0, "source")):
        code[inside_box(x, poses[name], inner[name])] = k
    return code


def region_counts(ep: Episode, clouds: list[tuple[np.ndarray, np.ndarray]], stride: int = 8,
                  radius: float = 0.035) -> dict[str, np.ndarray]:
    """Per region (``REGIONS``: the source container's inner box, the target's, the rest),
    summed over frames 0, stride, ...: [inferred fluid points, of them within ``radius``
    of a simulated fluid particle, simulated fluid particles, of them within ``radius``
    of an inferred fluid point] (4,) counts. A region is decided per point and frame."""
    fluid = ep.classes.index("fluid")
    inner = {"source": source_inner(ep), "target": target_inner(ep)}
    out = {r: np.zeros(4, dtype=np.int64) for r in REGIONS}
    for t in range(0, min(len(clouds), ep.n_frames), stride):
        sim = ep.positions[t][ep.class_id == fluid]
        inf = clouds[t][0][clouds[t][1] == fluid]
        near_sim = cKDTree(sim).query(inf)[0] <= radius if len(sim) and len(inf) else np.zeros(len(inf), bool)
        near_inf = cKDTree(inf).query(sim)[0] <= radius if len(sim) and len(inf) else np.zeros(len(sim), bool)
        poses = {name: np.asarray(ep.shapes[f"{name}_container"]["pose"][t], dtype=np.float64) for name in inner}
        r_inf, r_sim = _regions(inf, poses, inner), _regions(sim, poses, inner)
        for k, name in enumerate(REGIONS):
            out[name] += [(r_inf == k).sum(), (near_sim & (r_inf == k)).sum(),
                          (r_sim == k).sum(), (near_inf & (r_sim == k)).sum()]
    return out


def _share(a: int, b: int) -> str:
    return f"{a / b:.2f}" if b else "-"


def _row(values: np.ndarray) -> str:
    return " ".join(f"{x:.2f}" for x in values)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("overrides", nargs="*", help="config overrides, e.g. seed=1")
    ap.add_argument("--stride", type=int, default=4, help="frames between the rows (the small scale's model step)")
    ap.add_argument("--regions", action="store_true", help="also: precision and recall per region (val, test)")
    ap.add_argument("--radius", type=float, default=0.035, help="metres: a point is right with a particle this near")
    args = ap.parse_args(argv)
    cfg = compose_run_config(["scenario=fluid_pour", *args.overrides])
    index = DatasetIndex.from_config(cfg)
    series = {}
    totals = {r: np.zeros(4, dtype=np.int64) for r in REGIONS}
    print("| episode | split | inferred share in the target, per frame | simulator's | fluid points, first / last |")
    print("|---|---|---|---|---|")
    for split in ("train", "val", "test", "extrapolate"):
        for path in index.episode_paths(split):
            ep = read_episode(path, images=False)
            clouds = read_point_clouds(points_dir(cfg) / path.name)[0]
            s = series[path.stem] = pour_series(ep, clouds, args.stride)
            if args.regions and split in ("val", "test"):
                for r, c in region_counts(ep, clouds, 2 * args.stride, args.radius).items():
                    totals[r] += c
            print(f"| {path.stem} | {split} | {_row(s.inferred)} | {_row(s.simulated)} | "
                  f"{int(s.counts[0])} / {int(s.counts[-1])} |")
    summary = summarise(series)
    print(f"\nlast frame: inferred {summary['last_inferred_min']:.2f}-{summary['last_inferred_max']:.2f}, "
          f"simulator {summary['last_simulated_min']:.2f}-{summary['last_simulated_max']:.2f}; "
          f"correlation {summary['last_correlation']:.2f}, mean |difference| {summary['last_mean_abs_difference']:.3f}; "
          f"inferred share before the pour {summary['inferred_share_before_pour']:.3f}")
    if args.regions:
        print(f"\nval + test, every {2 * args.stride}th frame, within {args.radius * 100:.1f} cm:")
        print("| region | inferred fluid points | near a particle (precision) | particles | near an inferred point (recall) |")
        print("|---|---|---|---|---|")
        for r, (n_inf, ok_inf, n_sim, ok_sim) in totals.items():
            print(f"| {r} | {n_inf} | {_share(ok_inf, n_inf)} | {n_sim} | {_share(ok_sim, n_sim)} |")


if __name__ == "__main__":
    main()
