"""What a late-Chamfer bar asks: scores of references that know the simulator's motion.

    python -m experiments.bar_reference scenario=granular_push [overrides ...]
        [--splits val,test,extrapolate]

For the ground-truth-particle baseline's particle subset of every episode (the same
subset its training and evaluation draw: ``dynamics.data.max_particles``, ``seed``),
at the model's frame stride, each free material is scored four ways against the
simulator, with the evaluation's density-matched Chamfer over the last third of the
rollout and the per-particle error over every step:

- ``copy_last``: the frame-0 subset, unmoved (the bar's denominator);
- ``translated``: the frame-0 subset moved by the simulator's exact centroid displacement
  of that material at every frame (a model that knew where the matter goes as a whole);
- ``affine``: the best affine map of the frame-0 subset onto the subset's true positions,
  fitted by least squares at every frame with correspondence (it knows the bulk
  translation, rotation, spreading and shear: 12 numbers per frame);
- ``subset``: the subset's own true positions (the subset floor: what sampling costs).

A bar below ``affine``'s ratio can only be met by predicting how individual particles
rearrange, not how the matter moves and deforms as a whole (docs/dynamics.md, "What the
oracle's bar asks").
"""

from __future__ import annotations

import argparse

import numpy as np

from intphys.dynamics.data import particle_subset
from intphys.dynamics.stage import frame_stride
from intphys.evaluate.rollouts import free_classes, material_ids
from intphys.shared.compose import compose_run_config
from intphys.shared.dataset import DatasetIndex
from intphys.shared.episode import Episode, read_episode
from intphys.shared.pointsets import late_start, matched_chamfer

REFERENCES = ("copy_last", "translated", "affine", "subset")


def best_affine(start: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The affine image of ``start (N, 3)`` closest to ``target (N, 3)`` in least squares
    (the same point order: correspondence), (N, 3)."""
    design = np.c_[start, np.ones(len(start))]
    coef, *_ = np.linalg.lstsq(design, target, rcond=None)
    return design @ coef


def reference_clouds(start: np.ndarray, true_subset: np.ndarray, centroid_shift: np.ndarray) -> dict[str, np.ndarray]:
    """The four references at one frame: ``start (N, 3)`` the subset at frame 0,
    ``true_subset (N, 3)`` the same particles at this frame, ``centroid_shift (3,)`` the
    material's centroid displacement from frame 0 (all its particles, not the subset)."""
    return {"copy_last": start, "translated": start + centroid_shift,
            "affine": best_affine(start, true_subset), "subset": true_subset}


def episode_references(ep: Episode, subset: np.ndarray, free: dict[int, str]) -> dict[str, dict[str, dict]]:
    """Per material and reference: ``late`` (list of density-matched Chamfers, one per
    step of the rollout's last third) and ``particle`` (list of mean per-particle errors,
    one per step). ``subset (M,)`` indices into the episode's particles; steps predict
    frames 1 .. T - 1 from frame 0, as the evaluation's rollouts do."""
    steps = len(ep.positions) - 1
    out = {}
    for material, ids in material_ids(free).items():
        every = np.isin(ep.class_id, ids)
        mine = subset[every[subset]]
        if not len(mine):
            continue
        start = ep.positions[0][mine].astype(np.float64)
        c0 = ep.positions[0][every].astype(np.float64).mean(0)
        scores = {r: {"late": [], "particle": []} for r in REFERENCES}
        for k in range(steps):
            truth = ep.positions[k + 1][every].astype(np.float64)
            true_subset = ep.positions[k + 1][mine].astype(np.float64)
            for name, cloud in reference_clouds(start, true_subset, truth.mean(0) - c0).items():
                scores[name]["particle"].append(float(np.linalg.norm(cloud - true_subset, axis=1).mean()))
                if k >= late_start(steps):
                    scores[name]["late"].append(matched_chamfer(cloud, truth))
        out[material] = scores
    return out


def split_table(per_episode: list[dict[str, dict[str, dict]]]) -> dict[str, dict[str, tuple[float, float]]]:
    """Material -> reference -> (late Chamfer, per-particle error), pooled over the steps
    of all episodes of a split."""
    pooled: dict[str, dict[str, dict[str, list]]] = {}
    for ep in per_episode:
        for material, refs in ep.items():
            for name, s in refs.items():
                slot = pooled.setdefault(material, {}).setdefault(name, {"late": [], "particle": []})
                slot["late"] += s["late"]
                slot["particle"] += s["particle"]
    return {m: {n: (float(np.mean(s["late"])), float(np.mean(s["particle"]))) for n, s in refs.items()}
            for m, refs in pooled.items()}


def markdown(rows: dict[str, dict[str, dict[str, tuple[float, float]]]]) -> str:
    """Split -> material -> reference -> (late, particle) as a table, ratios to copy-last."""
    head = ["split", "material"] + [f"{r}: late Chamfer (x copy-last) / per-particle" for r in REFERENCES]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for split, materials in rows.items():
        for material, refs in materials.items():
            base = refs["copy_last"][0]
            cells = [f"{late:.4f} ({late / base:.2f} x) / {part:.4f} m" for late, part in (refs[r] for r in REFERENCES)]
            lines.append("| " + " | ".join([split, material, *cells]) + " |")
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("overrides", nargs="*", help="config overrides (scenario=..., seed=..., dataset keys)")
    ap.add_argument("--splits", default="val,test,extrapolate")
    args = ap.parse_args(argv)
    cfg = compose_run_config(["baseline=gt_particles", *args.overrides])
    index, stride = DatasetIndex.from_config(cfg), frame_stride(cfg)
    materials = list(cfg.scenario.materials)
    rows = {}
    for split in args.splits.split(","):
        per_episode = []
        for path in index.episode_paths(split):
            ep = read_episode(path, images=False, frame_stride=stride)
            subset = particle_subset(ep.class_id, ep.classes, materials, cfg.dynamics.data.max_particles,
                                     int(cfg.seed), path.stem)
            per_episode.append(episode_references(ep, subset, free_classes(list(ep.classes), materials)))
        rows[split] = split_table(per_episode)
    print(markdown(rows))


if __name__ == "__main__":
    main()
