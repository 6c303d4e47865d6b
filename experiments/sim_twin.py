"""How predictable is the simulator? Each stored episode simulated again, as is and perturbed.

    python -m experiments.sim_twin scenario=granular_push [overrides ...]
        [--split test] [--episodes 4] [--offset 1e-4] [--perturb rerun,pusher,scene]

Every episode of the split is simulated again from its own random stream (the same
setting, substeps and start as when it was generated), in up to three ways:

- ``rerun``: unchanged. It must give back the stored particles; if it does not, the
  generator is not deterministic and the difference is the first reference.
- ``pusher``: every kinematic shape's translation joints offset by ``--offset`` metres
  along x and y for the whole episode (0.1 mm by default: far below a grain, a camera
  pixel or anything a model is told).
- ``scene``: the matter's start and the shapes moved together by the same offset, then
  the twin's particles moved back by it. The physics is translation-invariant; the
  solver's grid is not, so this measures what the grid's alignment alone changes. A
  shape without joints (FluidPour's target) stays where it is, so there the twin is
  also 0.1 mm off relative to it.

The twins of an episode run one after the other on one engine; Genesis's SPH keeps the
previous run's neighbour order through ``scene.reset()``, so a liquid's rerun differs
from the stored episode at float precision (docs/simulation.md, "Determinism"), itself
a perturbation far below the offset.

Each twin's copy of the ground-truth-particle baseline's subset (the same indices:
``dynamics.data.max_particles``, ``seed``) is scored against the stored episode as the
evaluation scores a prediction: the density-matched late Chamfer over the last third of
the rollout at the model's frame stride, against copy-last from the same subset. A
twin's ratio is what a model that were the simulator itself, started from a state known
to within the offset, would score: a bar below it asks for more than the simulated
motion determines (docs/dynamics.md, "The simulator against itself").
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from intphys.shared.pointsets import late_start, matched_chamfer

PERTURBATIONS = ("rerun", "pusher", "scene")
# Joints that translate a shape (the rest, e.g. yaw, are angles and stay as they are).
TRANSLATION_JOINTS = {"x": 0, "y": 1}


def perturbed_episode(spec, joints: dict[str, tuple[str, ...]], perturb: str, offset: float):
    """A copy of the EpisodeSpec ``spec`` changed as ``perturb`` says (``PERTURBATIONS``).

    joints: shape name -> its joint names, in the order of ``spec.q``'s columns. The
    offset goes along x and y to every translation joint (and, for ``scene``, to the
    matter's and the cubes' start)."""
    if perturb not in PERTURBATIONS:
        raise ValueError(f"perturb={perturb!r}; allowed: {', '.join(PERTURBATIONS)}")
    if perturb == "rerun":
        return spec
    q = {}
    for name, traj in spec.q.items():
        traj = np.array(traj, dtype=np.float64)
        for k, joint in enumerate(joints[name]):
            if joint in TRANSLATION_JOINTS:
                traj[:, k] += offset
        q[name] = traj
    shift = np.array([offset, offset, 0.0])
    if perturb == "pusher":
        return dataclasses.replace(spec, q=q)
    return dataclasses.replace(spec, q=q, particle_centre=np.asarray(spec.particle_centre) + shift,
                               cube_pos=np.asarray(spec.cube_pos) + shift)


def twin_scores(stored: np.ndarray, twin: np.ndarray, subset: np.ndarray) -> dict[str, float]:
    """Scores of a twin simulation against the stored one, both (T, P, 3) at the model's
    frame stride with the same particle order; ``subset (M,)`` the baseline's particles.

    Returns ``late`` (the twin subset's density-matched Chamfer against every stored
    particle, mean over the last third of steps 1 .. T - 1), ``copy_last_late`` (the same
    for the frame-0 subset unmoved), ``particle`` (the twin subset's mean distance to the
    stored subset over every step) and ``start`` (the largest particle distance at frame 0)."""
    if stored.shape != twin.shape:
        raise ValueError(f"stored {stored.shape} and twin {twin.shape} must have the same shape")
    steps = len(stored) - 1
    start = stored[0][subset].astype(np.float64)
    late, copy_last, particle = [], [], []
    for k in range(1, steps + 1):
        truth = stored[k].astype(np.float64)
        cloud = twin[k][subset].astype(np.float64)
        particle.append(float(np.linalg.norm(cloud - truth[subset], axis=1).mean()))
        if k - 1 >= late_start(steps):
            late.append(matched_chamfer(cloud, truth))
            copy_last.append(matched_chamfer(start, truth))
    return {"late": float(np.mean(late)), "copy_last_late": float(np.mean(copy_last)),
            "particle": float(np.mean(particle)), "start": float(np.abs(stored[0] - twin[0]).max())}


def simulate_twins(cfg, path, perturbations: list[str], offset: float, engines: dict) -> dict[str, np.ndarray]:
    """The episode at ``path`` simulated again once per perturbation: name -> (T, P, 3)
    free-matter positions at the stored frame rate (the scene offset taken back out).
    ``engines`` caches one engine per (setting, substeps) across calls."""
    from intphys.generate.episodes import episode_seed, make_engine
    from intphys.generate.scenes import make_scene
    from intphys.shared.config import settle_frames
    from intphys.shared.episode import read_attrs

    attrs = read_attrs(path)
    sc, scale, gen = cfg.scenario, cfg.scale, cfg.generate
    scene = make_scene(sc)
    setting = attrs["setting"]
    # A stored episode that needed retries was simulated at 2^(attempts-1) x the substeps.
    mult = 2.0 ** (int(attrs["sim"]["attempts"]) - 1)
    spec = scene.build_setting(scale, setting, substep_multiplier=gen.substep_multiplier * scale.substep_factor * mult)
    key = (setting, spec.substeps)
    if key not in engines:
        engines[key] = make_engine(cfg, spec)
    engine = engines[key]
    rng = np.random.default_rng(episode_seed(int(cfg.data_seed), list(sc.settings).index(setting),
                                             int(attrs["index"])))
    episode = scene.sample_episode(spec, rng, int(scale.frames), speed_factor=float(gen.speed_factor))
    joints = {s.name: s.joints for s in spec.shapes}
    out = {}
    for name in perturbations:
        sim = engine.run(perturbed_episode(episode, joints, name, offset), settle_frames=settle_frames(cfg))
        shift = np.array([offset, offset, 0.0], np.float32) if name == "scene" else 0.0
        out[name] = sim.particles - shift
    return out


def markdown(rows: list[dict]) -> str:
    """One line per (episode, perturbation): late Chamfer and its ratio to copy-last's."""
    head = ["episode", "twin", "frame-0 difference (mm)", "late Chamfer (x copy-last)", "per-particle error (m)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        lines.append(f"| {r['episode']} | {r['twin']} | {r['start'] * 1000:.3f} | {r['late']:.4f} "
                     f"({r['late'] / r['copy_last_late']:.2f} x of {r['copy_last_late']:.4f}) | {r['particle']:.4f} |")
    pooled = {}
    for r in rows:
        pooled.setdefault(r["twin"], []).append(r)
    for twin, rs in pooled.items():
        late, base = np.mean([r["late"] for r in rs]), np.mean([r["copy_last_late"] for r in rs])
        lines.append(f"| all ({len(rs)}) | {twin} | | {late:.4f} ({late / base:.2f} x of {base:.4f}) | "
                     f"{np.mean([r['particle'] for r in rs]):.4f} |")
    return "\n".join(lines)


def main(argv=None) -> str:
    from intphys.dynamics.data import particle_subset
    from intphys.dynamics.stage import frame_stride
    from intphys.shared.compose import compose_run_config
    from intphys.shared.dataset import DatasetIndex
    from intphys.shared.episode import read_episode

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("overrides", nargs="*", help="config overrides (scenario=..., seed=..., dataset keys)")
    ap.add_argument("--split", default="test")
    ap.add_argument("--episodes", type=int, default=4, help="at most this many episodes of the split")
    ap.add_argument("--offset", type=float, default=1e-4, help="metres")
    ap.add_argument("--perturb", default=",".join(PERTURBATIONS))
    args = ap.parse_args(argv)
    perturbations = args.perturb.split(",")
    for p in perturbations:
        if p not in PERTURBATIONS:
            raise SystemExit(f"--perturb: {p!r} is not one of {', '.join(PERTURBATIONS)}")
    cfg = compose_run_config(["baseline=gt_particles", *args.overrides])
    index, stride = DatasetIndex.from_config(cfg), frame_stride(cfg)
    materials = list(cfg.scenario.materials)
    engines, rows = {}, []
    for path in index.episode_paths(args.split)[:args.episodes]:
        t0 = time.perf_counter()
        full = read_episode(path, images=False)
        subset = particle_subset(full.class_id, full.classes, materials, cfg.dynamics.data.max_particles,
                                 int(cfg.seed), path.stem)
        twins = simulate_twins(cfg, path, perturbations, args.offset, engines)
        # The simulated matter comes first in a stored episode (cube points, if any, after it).
        n = next(iter(twins.values())).shape[1]
        stored = full.positions[:, :n][::stride]
        for name, particles in twins.items():
            rows.append({"episode": path.stem, "twin": name,
                         **twin_scores(stored, particles[::stride], subset[subset < n])})
        print(f"{path.stem}: {time.perf_counter() - t0:.0f} s", flush=True)
    table = markdown(rows)
    print(table)
    return table


if __name__ == "__main__":
    main()
