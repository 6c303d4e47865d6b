"""GranularPush: a flat pusher sweeps a granular pile across the table (supplement
Table 2; numbers in conf/scenario/granular_push.yaml)."""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig

from intphys.generate import actions as act
from intphys.generate.scenes.base import (EpisodeSpec, ParticleSpec, Scene, SettingSpec, ShapeSpec, particle_size,
                                          recommended_substeps, scaled_count, scaled_substeps)
from intphys.shared.config import ConfigError, paper_to_m

PUSHER_SINK_M = 0.003   # the pusher is sunk into the table so no floor layer slides under it
# The table's coupling friction when scenario.granular.floor_friction is unset: Genesis's
# own default (gs.materials.Rigid.coup_friction), so the default data stays as it was.
GENESIS_FLOOR_FRICTION = 0.1


class GranularPush(Scene):
    """A pile of ``grains`` (MPM sand) and one box pusher (joints x, y, z, yaw)."""

    def validate(self) -> None:
        for setting in self.config.settings:
            self._require_count(setting, "grains")
        friction = self._floor_friction()
        if not (isinstance(friction, (int, float)) and not isinstance(friction, bool) and friction >= 0):
            raise ConfigError(f"invalid config: scenario.granular.floor_friction={friction!r}; "
                              "allowed: a number >= 0 (the table's friction with the grains, e.g. 0.5)")

    def _floor_friction(self):
        """The table's friction with the grains: scenario.granular.floor_friction, if set."""
        return self.config.granular.get("floor_friction", GENESIS_FLOOR_FRICTION)

    def build_setting(self, scale: DictConfig, setting: str, substep_multiplier: float = 1.0) -> SettingSpec:
        sc, s = self.config, self.config.settings[setting]
        size = particle_size(scale, sc.granular)
        grid_density = float(sc.granular.grid_density) * float(sc.granular.particle_size_m) / size
        n = scaled_count(s.grains, scale)
        side = max(2, int(round(n ** (1 / 3))))
        counts = (side, side, max(1, int(round(n / side ** 2))))
        centre = np.array([0.0, 0.0, counts[2] * size / 2 + 0.5 * size])
        particles = ParticleSpec("granular", self.class_id("granular"), size, counts, centre)
        p = sc.pusher
        half = np.array([paper_to_m(sc, p.thickness), paper_to_m(sc, p.width), paper_to_m(sc, p.height)]) / 2
        shapes = [ShapeSpec("pusher", self.class_id("pusher"), np.array([[[0, 0, 0], half]]),
                            np.array([0.0, 0.0, half[2] - PUSHER_SINK_M]), ("x", "y", "z", "yaw"))]
        sub = recommended_substeps("granular", size, float(sc.frame_dt), grid_density=grid_density)
        solver = {"engine": "genesis", "solver": "MPM.Sand", "particle_size_m": size, "grid_density": grid_density,
                  "floor_friction": float(self._floor_friction())}
        return self.setting_spec(setting, particles, shapes, None, scaled_substeps(sub, substep_multiplier), solver)

    def sample_episode(self, spec: SettingSpec, rng: np.random.Generator, T: int,
                       speed_factor: float = 1.0) -> EpisodeSpec:
        sc = self.config
        off = sc.pile_offset_m
        pile = np.array([rng.uniform(-off, off), rng.uniform(-off, off), 0.0])
        radius = float(spec.particles.extent[:2].max() / 2 * 1.2)
        lift = float(spec.particles.extent[2] + 0.05)
        q, qdot, actions = act.push_actions(rng, pile, radius, sc.push_length_m, float(sc.pusher.speed_m_s),
                                            T, spec.dt, lift, speed_factor)
        return EpisodeSpec({"pusher": q}, {"pusher": qdot}, spec.particles.centre + pile, np.zeros((0, 3)), actions)
