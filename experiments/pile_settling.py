"""How a GranularPush pile settles on the table, for several table frictions.

    python -m experiments.pile_settling [--frictions 0.1,0.5,1.0] [--setting env1]
        [--frames 20] [--seed 0] [overrides ...]      # e.g. scale=paper

Each friction builds the scene's setting in Genesis with
``scenario.granular.floor_friction`` set to it, places the pile as an episode would (the
pusher parked beside it), lets it settle for ``--frames`` frames with the pusher still and
describes the pile it leaves. Sand holds a mound; a pile that slides apart on its base
into a sheet a grain or two thick, or whose grains collapse onto each other, is not sand
(docs/simulation.md, "The table's friction").
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from omegaconf import open_dict
from scipy.spatial import cKDTree

COLUMNS = ("floor friction", "height (cm)", "mean height (cm)", "footprint (cm)", "nearest grain / grain size",
           "clumped grains", "settle (s)")


def pile_stats(points: np.ndarray, grain_size: float) -> dict[str, float]:
    """Shape of a settled pile. points (N, 3) metres, the table at z = 0.

    height: the 99th percentile of z (one stray grain does not set it); footprint: the
    larger of the x and y widths between the 2nd and 98th percentiles; nearest: the median
    distance to the nearest other grain over the grain size (about 1 for packed grains);
    clumped: the fraction of grains closer than half a grain size to another.
    """
    z = points[:, 2]
    lo, hi = np.percentile(points[:, :2], [2, 98], axis=0)
    d = cKDTree(points).query(points, k=2)[0][:, 1]
    return {"height_m": float(np.percentile(z, 99)), "mean_height_m": float(z.mean()),
            "footprint_m": float((hi - lo).max()), "nearest_over_size": float(np.median(d) / grain_size),
            "clumped": float((d < 0.5 * grain_size).mean())}


def settle(cfg, setting: str, frames: int, seed: int) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Settled pile (N, 3) of ``setting`` after ``frames`` frames at rest, the block it
    started as (its size, (3,) metres), its grain size, seconds."""
    from intphys.generate.episodes import make_engine
    from intphys.generate.scenes import make_scene

    scene = make_scene(cfg.scenario)
    spec = scene.build_setting(cfg.scale, setting)
    engine = make_engine(cfg, spec)
    episode = scene.sample_episode(spec, np.random.default_rng(seed), 1)
    t0 = time.perf_counter()
    result = engine.run(episode, settle_frames=frames)
    return result.particles[0], spec.particles.extent, spec.particles.size, time.perf_counter() - t0


def table(rows: list[tuple[float, dict[str, float], float]]) -> str:
    """Markdown table of (friction, pile_stats, seconds) rows."""
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for friction, s, seconds in rows:
        lines.append(f"| {friction:g} | {s['height_m'] * 100:.1f} | {s['mean_height_m'] * 100:.2f} | "
                     f"{s['footprint_m'] * 100:.1f} | {s['nearest_over_size']:.2f} | {s['clumped']:.0%} | "
                     f"{seconds:.0f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> str:
    from intphys.shared.compose import compose_config

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frictions", default="0.1,0.5,1.0", help="comma-separated table frictions")
    ap.add_argument("--setting", default="env1", help="a key of scenario.settings")
    ap.add_argument("--frames", type=int, default=20, help="frames the pile settles")
    ap.add_argument("--seed", type=int, default=0, help="where the pile and the pusher start")
    ap.add_argument("overrides", nargs="*", help="Hydra overrides (scenario is granular_push)")
    args = ap.parse_args(argv)
    cfg = compose_config(["scenario=granular_push", *args.overrides], None)
    rows = []
    for friction in (float(f) for f in args.frictions.split(",")):
        with open_dict(cfg):
            cfg.scenario.granular.floor_friction = friction
        points, block, size, seconds = settle(cfg, args.setting, args.frames, args.seed)
        rows.append((friction, pile_stats(points, size), seconds))
        print(f"floor friction {friction:g}: done in {seconds:.0f} s", flush=True)
    block_cm = " x ".join(f"{b * 100:.1f}" for b in block)
    text = (f"{cfg.scenario.name} {args.setting}, scale={cfg.scale.name}: {len(points)} grains of "
            f"{size * 1000:.0f} mm, a block of {block_cm} cm settled for {args.frames} frames\n\n" + table(rows))
    print(text)
    return text


if __name__ == "__main__":
    main()
