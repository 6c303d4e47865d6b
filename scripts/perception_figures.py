"""Pictures for docs/perception.md: inferred points vs. the simulator's particles.

    python -m scripts.perception_figures scenario=fluid_pour scale=small [generate.engine=analytic] \
        [+figure.out=docs/figures/perception_fluid_pour.png] [+figure.frame=24] [+figure.split=test]

Needs the finished ``stage=points`` output of the same config. Draws, for one frame of
the first episode of the split, the true particles/shape points (left) and the inferred
cloud (right), coloured by class, from the same viewpoint, plus the first view's image.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from intphys.points.quality import true_points  # noqa: E402
from intphys.points.stage import points_dir, read_grid
from intphys.shared.compose import compose_run_config  # noqa: E402
from intphys.shared.config import fps_ratio  # noqa: E402
from intphys.shared.dataset import DatasetIndex, MissingStageOutput, make_command  # noqa: E402
from intphys.shared.episode import read_episode  # noqa: E402
from intphys.shared.points_io import read_point_clouds  # noqa: E402

COLOURS = ["#000000", "#1f77b4", "#d62728", "#7f7f7f", "#2ca02c", "#ff7f0e"]


def draw(cfg, out: Path, frame: int, split: str) -> Path:
    index = DatasetIndex.from_config(cfg)
    paths = index.episode_paths(split) or index.episode_paths("train")
    ep = read_episode(paths[0])
    pfile = points_dir(cfg) / paths[0].name
    if not pfile.exists():
        raise MissingStageOutput(f"no point clouds at {pfile}. Make them with: {make_command('points', cfg)}")
    clouds, attrs = read_point_clouds(pfile)
    t = min(frame, len(clouds) - 1)
    pts, cls = clouds[t]
    classes, grid = index.classes, read_grid(cfg)
    fig = plt.figure(figsize=(13, 4.4))
    ax0 = fig.add_subplot(1, 3, 1)
    ax0.imshow(ep.images[t, 0])
    ax0.set_title(f"{paths[0].stem} frame {t}, view 0")
    ax0.axis("off")
    lo, hi = grid.origin, grid.origin + grid.extent
    for k, title in enumerate(("simulator (cropped to the grid)", "inferred (NeRF read-out)")):
        ax = fig.add_subplot(1, 3, k + 2, projection="3d")
        for c in range(1, len(classes)):
            if k == 0:
                p = true_points(ep, classes, c, t)
                p = p[grid.contains(p)]
            else:
                p = pts[cls == c]
            if len(p):
                ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=2 if k == 0 else 5, c=COLOURS[c % len(COLOURS)],
                           label=f"{classes[c]} ({len(p)})", depthshade=False)
        ax.set_xlim(lo[0], hi[0]), ax.set_ylim(lo[1], hi[1]), ax.set_zlim(lo[2], hi[2])
        ax.view_init(elev=25, azim=-60)
        ax.set_title(title)
        ax.legend(loc="upper left", fontsize=7, markerscale=3)
    fig.suptitle(f"{cfg.scenario.name}, scale={cfg.scale.name}: grid {grid.resolution}^3 over "
                 f"{grid.extent * 100:.0f} cm, FPS {fps_ratio(cfg.scenario, cfg.scale):.0%}")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> None:
    args = list(sys.argv[1:] if argv is None else argv)
    opts = {"out": None, "frame": "24", "split": "test"}
    rest = []
    for a in args:
        key = a.lstrip("+").split("=", 1)[0]
        if key.startswith("figure."):
            opts[key.split(".", 1)[1]] = a.split("=", 1)[1]
        else:
            rest.append(a)
    cfg = compose_run_config(rest)
    out = Path(opts["out"] or f"docs/figures/perception_{cfg.scenario.name}.png")
    print(draw(cfg, out, int(opts["frame"]), opts["split"]))


if __name__ == "__main__":
    main()
