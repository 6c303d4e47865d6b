"""A toy scene registered from outside the library (tests/toy_scene/conf/scenario/toy_tray.yaml):
a tray slides along x with a block of grains on it. It exists to prove that a new scene
is a ``Scene`` subclass plus a yaml, nothing else (docs/adding-a-scene.md)."""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig

from intphys.generate.geometry import open_container_boxes
from intphys.generate.scenes import (EpisodeSpec, ParticleSpec, Scene, SettingSpec, ShapeSpec, particle_size,
                                    scaled_count)


class Tray(Scene):
    """An open tray (joint x) of ``tray_m`` inner size holding ``grains`` grains."""

    def validate(self) -> None:
        for setting in self.config.settings:
            self._require_count(setting, "grains")

    def build_setting(self, scale: DictConfig, setting: str, substep_multiplier: float = 1.0) -> SettingSpec:
        sc, s = self.config, self.config.settings[setting]
        size = particle_size(scale, sc.granular)
        inner = np.array(sc.tray_m, dtype=np.float64)
        wall = 2.0 * size
        tray = ShapeSpec("tray", self.class_id("tray"), open_container_boxes(inner, wall),
                         np.array([0.0, 0.0, wall + inner[2] / 2]), ("x",), container=True)
        n = scaled_count(s.grains, scale)
        side = max(2, int(np.sqrt(n / 2)))
        counts = (side, side, max(1, n // side ** 2))
        centre = np.array([0.0, 0.0, wall + (counts[2] / 2 + 0.5) * size])
        particles = ParticleSpec("granular", self.class_id("granular"), size, counts, centre)
        return self.setting_spec(setting, particles, [tray], None, 1, {"engine": "analytic"})

    def sample_episode(self, spec: SettingSpec, rng: np.random.Generator, T: int,
                       speed_factor: float = 1.0) -> EpisodeSpec:
        speed = rng.uniform(*self.config.speed_m_s) * speed_factor
        t = np.arange(T) * spec.dt
        x = speed * np.minimum(t, t[-1] / 2)          # slide, then stop: the grains lag and settle
        q = x[:, None]
        qdot = np.gradient(x, spec.dt)[:, None]
        return EpisodeSpec({"tray": q}, {"tray": qdot}, spec.particles.centre.copy(), np.zeros((0, 3)), qdot.copy())
