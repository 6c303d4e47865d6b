"""The pictures in docs/simulation.md: the views of one frame per scene.

    python -m scripts.scene_figures [--scale small] [--frame 30] [--out docs/figures] [--setting env4]

Generates the scene's dataset when it is not cached yet (same cache as ``run.py``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import imageio.v3 as iio

from intphys.generate.episodes import generate_dataset
from scripts.episode_views import views_image
from intphys.shared.compose import compose_config, scenario_names
from intphys.shared.dataset import DatasetIndex

SCENES = scenario_names()   # every conf/scenario/*.yaml


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scale", default="small")
    ap.add_argument("--frame", type=int, default=30)
    ap.add_argument("--episode", default="env4_0000")
    ap.add_argument("--out", default="docs/figures")
    ap.add_argument("--cache", default=".cache/intphys", help="cache root (as paths.cache_dir)")
    ap.add_argument("--setting", default=None,
                    help="simulate only this setting, one trajectory (a quick picture without the whole dataset)")
    args = ap.parse_args(argv)
    for scene in SCENES:
        extra = ["scale.trajectories_per_setting=1"] if args.setting else []
        cfg = compose_config([f"scenario={scene}", f"scale={args.scale}", *extra])
        cfg.paths.cache_dir = args.cache
        if args.setting:
            cfg.scenario.settings = {args.setting: cfg.scenario.settings[args.setting]}
        generate_dataset(cfg)
        ds = DatasetIndex.from_config(cfg)
        path = ds.root / "episodes" / (f"{args.setting}_0000.h5" if args.setting else f"{args.episode}.h5")
        frame = min(args.frame, int(cfg.scale.frames) - 1)
        out = Path(args.out) / f"{scene}_{args.scale}_views.png"
        out.parent.mkdir(parents=True, exist_ok=True)
        iio.imwrite(out, views_image(path, frame))
        print(f"wrote {out} ({path.name}, frame {frame})")


if __name__ == "__main__":
    main()
