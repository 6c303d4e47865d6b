"""A generated dataset on disk: its folder, its metadata and its splits.

Layout under ``<cache_dir>/datasets/<scenario>/<scale>-<key>/``::

    episodes/<setting>_<index>.h5     one trajectory each (intphys.shared.episode)
    dataset.json                      splits, bounds, normalisation statistics, summary
    points/<perception key>/...       inferred point clouds (intphys.shared.points_io)
    perception/<key>/, dynamics/<key>/  trained stages (checkpoints)

Splits: ``train``, ``val`` (held out of train, for LR scheduling), ``test``
(interpolate, 20 %), ``extrapolate`` (test only, never served for training).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from intphys.shared.episode import GENERATOR_VERSION, CorruptEpisodeError
from intphys.shared.keys import config_key

SPLIT_NAMES = ("train", "val", "test", "extrapolate")
TRAINING_SPLITS = ("train", "val")


class MissingStageOutput(FileNotFoundError):
    """A stage's input is absent; the message says which command makes it."""


# Scenario entries read only by perception/dynamics/evaluation: changing them must not regenerate data.
# ``scene`` (the class path) is left out too: the scene's name (in the key) already says which
# class built the data, and the path moved once without changing a byte of it.
MODEL_ONLY_SCENARIO_KEYS = ("grid", "fps_ratio", "delta", "d_min", "quantities", "dynamics_epochs", "scene",
                            "gt_particles", "fps_ratio_factor", "see_through_glass", "shape_radius_scale",
                            "bounds_gradient", "gradient_clip_val", "carve_known_solids")
# Scenario entries that reach the data through ``scale`` (a scene's own value for a scale,
# read by the scale's yaml): they enter the key there, as the value the run uses.
SCALE_SCENARIO_KEYS = ("trajectories_per_setting",)
# ``generate`` entries that say how to run the generation, not what it makes.
GENERATE_RUN_ONLY_KEYS = ("workers",)


def generation_key(cfg: DictConfig) -> str:
    """Key of everything that determines the generated data (not model settings)."""
    s = cfg.scale
    scene = {k: v for k, v in cfg.scenario.items() if k not in MODEL_ONLY_SCENARIO_KEYS + SCALE_SCENARIO_KEYS}
    gen_scale = {k: s[k] for k in ("trajectories_per_setting", "frames", "views", "resolution",
                                    "particle_count_factor", "substep_factor", "shape_points")}
    generate = {k: v for k, v in OmegaConf.to_container(cfg.generate, resolve=True).items()
                if k not in GENERATE_RUN_ONLY_KEYS}
    return config_key(scene, gen_scale, generate, cfg.data_seed, GENERATOR_VERSION)


def dataset_root(cfg: DictConfig) -> Path:
    return Path(cfg.paths.cache_dir) / "datasets" / cfg.scenario.name / f"{cfg.scale.name}-{generation_key(cfg)}"


def write_json_atomic(path: Path, obj) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(obj, indent=2, sort_keys=True))
    os.replace(tmp, path)


def make_command(stage: str, cfg: DictConfig) -> str:
    """The command that makes stage ``stage``'s output for this run (quoted in errors): the
    scene and scale, then this run's other command-line overrides (the seed, a baseline, a
    cache folder: they pick which output the stage must make), its run folder left out."""
    extra = [o for o in command_line_overrides()
             if o.lstrip("+~").split("=", 1)[0] not in ("stage", "scenario", "scale")
             and not o.lstrip("+~").startswith("hydra.")]
    return " ".join(["python run.py", f"stage={stage}", f"scenario={cfg.scenario.name}", f"scale={cfg.scale.name}",
                     *extra])


def command_line_overrides() -> list[str]:
    """The running Hydra job's overrides (a multirun job's include its sweep values);
    none outside a Hydra run (a config composed in code)."""
    from hydra.core.hydra_config import HydraConfig

    return list(HydraConfig.get().overrides.task) if HydraConfig.initialized() else []


@dataclass
class DatasetIndex:
    """Read-only view of a finished dataset."""

    root: Path
    meta: dict

    @classmethod
    def load(cls, root: str | Path, make_cmd: str | None = None) -> DatasetIndex:
        root = Path(root)
        meta_path = root / "dataset.json"
        if not meta_path.exists():
            hint = f" Make it with: {make_cmd}" if make_cmd else ""
            raise MissingStageOutput(f"no finished dataset at {root} (dataset.json missing).{hint}")
        try:
            meta = json.loads(meta_path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            hint = f" Remove it and make it again with: {make_cmd}" if make_cmd else ""
            raise CorruptEpisodeError(f"dataset index {meta_path} is corrupt ({e}).{hint}") from e
        if not isinstance(meta, dict) or "classes" not in meta:
            raise CorruptEpisodeError(f"dataset index {meta_path} is corrupt (no 'classes' entry)")
        return cls(root=root, meta=meta)

    @classmethod
    def from_config(cls, cfg: DictConfig) -> DatasetIndex:
        return cls.load(dataset_root(cfg), make_cmd=make_command("generate", cfg))

    @property
    def classes(self) -> list[str]:
        """Mask/particle class names; index = class id, 0 = background."""
        return list(self.meta["classes"])

    @property
    def materials(self) -> list[str]:
        """Free materials present (what the dynamics model predicts)."""
        return list(self.meta["materials"])

    @property
    def shapes(self) -> list[str]:
        return list(self.meta["shapes"])

    def episode_names(self, split: str) -> list[str]:
        if split not in SPLIT_NAMES:
            raise ValueError(f"split={split!r}; allowed: {' | '.join(SPLIT_NAMES)}")
        return list(self.meta["splits"][split])

    def episode_paths(self, split: str) -> list[Path]:
        return [self.root / "episodes" / f"{n}.h5" for n in self.episode_names(split)]

    def stage_dir(self, stage: str, key: str) -> Path:
        return self.root / stage / key
