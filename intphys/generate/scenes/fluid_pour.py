"""FluidPour: a kinematic arm tilts a source container above a target container and
pours liquid into it (supplement Table 2; numbers in conf/scenario/fluid_pour.yaml)."""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig

from intphys.generate import actions as act
from intphys.generate.geometry import open_container_boxes
from intphys.generate.scenes.base import (EpisodeSpec, Scene, SettingSpec, ShapeSpec, liquid_in_container, particle_size,
                                          recommended_substeps, scaled_count, scaled_substeps, sph_solver)
from intphys.shared.config import paper_to_m


class FluidPour(Scene):
    """Source container (joints x, y, z, tilt) holding the liquid; a static target container."""

    def validate(self) -> None:
        for setting in self.config.settings:
            self._require_sizes(setting, "source", 3)
            self._require_sizes(setting, "target", 3)
            self._require_count(setting, "water")

    def build_setting(self, scale: DictConfig, setting: str, substep_multiplier: float = 1.0) -> SettingSpec:
        sc, s = self.config, self.config.settings[setting]
        size = particle_size(scale, sc.fluid)
        wall = max(float(sc.wall_m), 3.0 * size)
        src_in = np.array([paper_to_m(sc, v) for v in s.source])
        tgt_in = np.array([paper_to_m(sc, v) for v in s.target])
        # The source is built upright at the arm range's centre; episodes move it by joints.
        arm = sc.arm
        src_base = np.array([np.mean(arm.x_cm), np.mean(arm.z_cm), np.mean(arm.y_cm)]) * 0.01 + np.asarray(arm.offset_m)
        shapes = [
            ShapeSpec("source_container", self.class_id("source_container"), open_container_boxes(src_in, wall),
                      src_base, ("x", "y", "z", "tilt"), container=True),
            ShapeSpec("target_container", self.class_id("target_container"), open_container_boxes(tgt_in, wall),
                      np.array([0.0, 0.0, wall + tgt_in[2] / 2]), container=True),
        ]
        particles = liquid_in_container(self.class_id("fluid"), scaled_count(s.water, scale), src_in, src_base, size)
        sub = recommended_substeps("fluid", size, float(sc.frame_dt), fluid=sc.fluid)
        return self.setting_spec(setting, particles, shapes, None, scaled_substeps(sub, substep_multiplier),
                                 sph_solver(sc.fluid, size, wall, "SPH (WCSPH)"))

    def sample_episode(self, spec: SettingSpec, rng: np.random.Generator, T: int,
                       speed_factor: float = 1.0) -> EpisodeSpec:
        pos, q, qdot, actions = act.pour_actions(rng, self.config.arm, T, spec.dt, speed_factor)
        offset = pos - spec.shapes[0].base_pos
        q[:, :3] += offset
        return EpisodeSpec({"source_container": q}, {"source_container": qdot},
                           spec.particles.centre + offset, np.zeros((0, 3)), actions)
