"""FluidCubeShake: a container of liquid with floating cubes, shaken in the horizontal
plane (supplement Table 2; numbers in conf/scenario/fluid_cube_shake.yaml)."""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig

from intphys.generate import actions as act
from intphys.generate.geometry import open_container_boxes
from intphys.generate.scenes.base import (CubeSpec, EpisodeSpec, Scene, SettingSpec, ShapeSpec, liquid_in_container,
                                          particle_size, recommended_substeps, scaled_count, scaled_substeps,
                                          sph_solver)
from intphys.shared.config import paper_to_m


class FluidCubeShake(Scene):
    """One container (joints x, y) holding liquid and ``cubes`` rigid cubes on its surface."""

    def validate(self) -> None:
        for setting in self.config.settings:
            self._require_sizes(setting, "container", 2)
            self._require_count(setting, "water")
            self._require_count(setting, "cubes", minimum=0)

    def build_setting(self, scale: DictConfig, setting: str, substep_multiplier: float = 1.0) -> SettingSpec:
        sc, s = self.config, self.config.settings[setting]
        size = particle_size(scale, sc.fluid)
        wall = max(float(sc.wall_m), 3.0 * size)
        inner = np.array([paper_to_m(sc, s.container[0]), paper_to_m(sc, s.container[1]),
                          paper_to_m(sc, sc.container_height)])
        arm = sc.arm
        base = np.array([np.mean(arm.x_cm) * 0.01 + arm.offset_m[0], np.mean(arm.z_cm) * 0.01 + arm.offset_m[1],
                         arm.y_cm[0] * 0.01 + arm.offset_m[2] + wall + inner[2] / 2])
        shapes = [ShapeSpec("container", self.class_id("container"), open_container_boxes(inner, wall), base,
                            ("x", "y"), container=True)]
        particles = liquid_in_container(self.class_id("fluid"), scaled_count(s.water, scale), inner, base, size)
        cubes = CubeSpec(self.class_id("cube"), paper_to_m(sc, sc.cube.size), float(sc.cube.density_kg_m3),
                         int(s.cubes))
        sub = recommended_substeps("fluid", size, float(sc.frame_dt), fluid=sc.fluid)
        return self.setting_spec(setting, particles, shapes, cubes, scaled_substeps(sub, substep_multiplier),
                                 sph_solver(sc.fluid, size, wall, "SPH (WCSPH) + rigid (two-way)",
                                            container_inner_m=inner.tolist()))

    def sample_episode(self, spec: SettingSpec, rng: np.random.Generator, T: int,
                       speed_factor: float = 1.0) -> EpisodeSpec:
        start, q, qdot, xy = act.shake_actions(rng, self.config.arm, T, spec.dt, speed_factor)
        cont = spec.shapes[0]
        base = np.array([start[0], start[1], cont.base_pos[2]])
        q = q + (start - cont.base_pos[:2])
        centre = spec.particles.centre + (base - cont.base_pos)
        inner_half = cont.boxes[0, 1, :2] - 2 * (cont.boxes[1, 1, 0])  # floor half size minus walls
        cubes = place_cubes(rng, spec.cubes, base, inner_half, centre[2] + spec.particles.extent[2] / 2)
        return EpisodeSpec({"container": q}, {"container": qdot}, centre, cubes, xy)


def place_cubes(rng: np.random.Generator, cubes: CubeSpec | None, base: np.ndarray, inner_half: np.ndarray,
                z: float) -> np.ndarray:
    """Non-overlapping random cube centres ``(C, 3)`` on the liquid surface (height ``z``)
    inside the container whose floor centre is ``base``."""
    if cubes is None or cubes.count == 0:
        return np.zeros((0, 3))
    lim = np.maximum(inner_half - cubes.size * 0.6, 1e-3)
    out = []
    for _ in range(cubes.count):
        for _try in range(100):
            p = rng.uniform(-lim, lim)
            if all(np.abs(p - o).max() > cubes.size * 1.05 for o in out):
                break
        out.append(p)
    return np.array([[base[0] + p[0], base[1] + p[1], z + cubes.size / 2 + 0.005] for p in out])
