"""The scenes: one class per scene, named in its scenario config (``scene._target_``).

Adding a scene: a ``Scene`` subclass (here or in any importable module) and a
``conf/scenario/<name>.yaml``; docs/adding-a-scene.md walks through it.
"""

from intphys.generate.scenes.base import (JOINTS, CubeSpec, EpisodeSpec, ParticleSpec, Scene, SettingSpec, ShapeSpec,
                                          liquid_in_container, make_scene, particle_size, recommended_substeps,
                                          scaled_count, shape_poses, sph_solver)
from intphys.generate.scenes.fluid_cube_shake import FluidCubeShake
from intphys.generate.scenes.fluid_pour import FluidPour
from intphys.generate.scenes.granular_push import GranularPush

__all__ = ["JOINTS", "CubeSpec", "EpisodeSpec", "FluidCubeShake", "FluidPour", "GranularPush", "ParticleSpec",
           "Scene", "SettingSpec", "ShapeSpec", "liquid_in_container", "make_scene", "particle_size",
           "recommended_substeps", "scaled_count", "shape_poses", "sph_solver"]
