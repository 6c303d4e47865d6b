"""Data-generation speed: simulated frames/s, rendering ms/frame (all views) and bytes
per episode, per scene and scale; median over several episodes.

    python -m benchmarks.bench_generate [--scales tiny small] [--episodes 3] [--setting env4]

Rendering is compared with a naive baseline measured in the same run: one ray-casting
scene (BVH) built per view instead of one per frame for all views.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from intphys.generate.episodes import assemble_episode, make_engine
from intphys.generate.raycast import MultiViewRenderer
from intphys.shared.config import render_opacity
from intphys.generate.scenes import make_scene
from intphys.shared.cameras import camera_rig
from intphys.shared.compose import compose_config, scenario_names
from intphys.shared.config import n_views, settle_frames
from intphys.shared.episode import write_episode

SCENES = scenario_names()   # every conf/scenario/*.yaml


def bench(scenario: str, scale: str, setting: str, episodes: int, engine: str = "genesis") -> dict:
    with tempfile.TemporaryDirectory(prefix="bench_generate_") as tmp:   # the episodes are removed
        return _bench(scenario, scale, setting, episodes, engine, Path(tmp))


def _bench(scenario: str, scale: str, setting: str, episodes: int, engine: str, tmp: Path) -> dict:
    cfg = compose_config([f"scenario={scenario}", f"scale={scale}", f"generate.engine={engine}"], tmp)
    sc, sc_scale = cfg.scenario, cfg.scale
    scene = make_scene(sc)
    spec = scene.build_setting(sc_scale, setting)
    engine = make_engine(cfg, spec)
    res = int(sc_scale.resolution)
    K, E = camera_rig(sc.cameras, n_views(sc_scale, sc), res)
    renderer = MultiViewRenderer(K, E, res, res, list(sc.classes), opacity=render_opacity(sc))
    naive = [MultiViewRenderer(K[v:v + 1], E[v:v + 1], res, res, list(sc.classes), opacity=render_opacity(sc))
             for v in range(len(K))]
    fps, render_ms, naive_ms, sizes = [], [], [], []
    for i in range(episodes):
        rng = np.random.default_rng(i)
        ep = scene.sample_episode(spec, rng, int(sc_scale.frames))
        sim = engine.run(ep, settle_frames=settle_frames(cfg))
        fps.append(sim.particles.shape[0] / sim.wall_time_s)
        episode, rt = assemble_episode(cfg, spec, ep, sim, renderer, rng)
        render_ms.append(1000 * rt / sim.particles.shape[0])
        # Naive: same meshes, one BVH per view (re-render a few frames only).
        t0 = time.perf_counter()
        n = min(5, sim.particles.shape[0])
        for t in range(n):
            _, _ = naive_frame(cfg, spec, ep, sim, naive, t, rng)
        naive_ms.append(1000 * (time.perf_counter() - t0) / n)
        path = write_episode(tmp / f"e{i}.h5", episode)
        sizes.append(path.stat().st_size)
    return {"scene": scenario, "scale": scale, "setting": setting, "particles": spec.particles.n,
            "substeps": spec.substeps, "build_s": engine.build_time_s, "frames_per_s": statistics.median(fps),
            "render_ms": statistics.median(render_ms), "naive_render_ms": statistics.median(naive_ms),
            "mb_per_episode": statistics.median(sizes) / 1e6, "views": len(K), "resolution": res}


def naive_frame(cfg, spec, ep, sim, naive, t, rng):
    """Render frame ``t`` with one renderer (one BVH) per view."""
    from intphys.generate.geometry import quat_to_matrix
    from intphys.generate.raycast import boxes_mesh, spheres_mesh
    from intphys.generate.scenes import shape_poses

    T = sim.particles.shape[0]
    meshes = [spheres_mesh(sim.particles[t], 0.6 * spec.particles.size, spec.particles.class_id)]
    for s in spec.shapes:
        pose = shape_poses(s, ep.q.get(s.name), T)[t]
        R = quat_to_matrix(pose[3:])
        meshes.append(boxes_mesh((s.boxes[:, 0] @ R.T + pose[:3]).astype(np.float32),
                                 s.boxes[:, 1].astype(np.float32), R, s.class_id))
    return [r.render(meshes) for r in naive], None


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scales", nargs="+", default=["tiny", "small"])
    ap.add_argument("--scenes", nargs="+", default=list(SCENES))
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--setting", default="env4")
    ap.add_argument("--quick", action="store_true",
                    help="a smoke run of the table: tiny scale, one scene, one episode, the analytic stand-in "
                         "instead of Genesis (numbers not for quoting)")
    args = ap.parse_args(argv)
    engine = "genesis"
    if args.quick:
        args.scales, args.scenes, args.episodes, engine = ["tiny"], ["granular_push"], 1, "analytic"
    rows = [bench(s, k, args.setting, args.episodes, engine) for k in args.scales for s in args.scenes]
    print(f"\nmedian of {args.episodes} episodes per row, setting {args.setting}, {rows[0]['views']} views")
    head = ("scene", "scale", "particles", "substeps", "build s", "sim frames/s", "render ms/frame",
            "naive render ms", "speed-up", "MB/episode")
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for r in rows:
        print(f"| {r['scene']} | {r['scale']} ({r['resolution']}px) | {r['particles']} | {r['substeps']} | "
              f"{r['build_s']:.1f} | {r['frames_per_s']:.2f} | {r['render_ms']:.1f} | {r['naive_render_ms']:.1f} | "
              f"{r['naive_render_ms'] / r['render_ms']:.2f}x | {r['mb_per_episode']:.2f} |")


if __name__ == "__main__":
    main()
