"""Scene descriptions built from the scenario config: what a setting contains
(fixed for every episode of it) and what one episode randomises.

Only what a scenario lists is described: GranularPush has no liquid and no cubes,
FluidPour has no cubes. The physics engine (``intphys.generate.engine``) builds exactly this.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from omegaconf import DictConfig, OmegaConf

from intphys.generate import actions as act
from intphys.generate.geometry import block_counts, open_container_boxes, quat_y, quat_z
from intphys.shared.config import paper_to_m

JOINTS = {"x": ("slide", (1, 0, 0)), "y": ("slide", (0, 1, 0)), "z": ("slide", (0, 0, 1)),
          "tilt": ("hinge", (0, 1, 0)), "yaw": ("hinge", (0, 0, 1))}


@dataclass
class ShapeSpec:
    """A known (kinematic) shape: boxes ``(B, 2, 3)`` (centre, half size) in its local
    frame, placed at ``base_pos`` when all joints are 0. Static when ``joints`` is empty."""

    name: str
    class_id: int
    boxes: np.ndarray
    base_pos: np.ndarray
    joints: tuple[str, ...] = ()


@dataclass
class ParticleSpec:
    """The free matter: a regular block of ``counts`` particles of ``size`` metres
    centred at ``centre`` when the scene is built."""

    material: str            # "fluid" | "granular"
    class_id: int
    size: float
    counts: tuple[int, int, int]
    centre: np.ndarray

    @property
    def n(self) -> int:
        return int(np.prod(self.counts))

    @property
    def extent(self) -> np.ndarray:
        return np.array(self.counts) * self.size


@dataclass
class CubeSpec:
    class_id: int
    size: float
    density: float
    count: int


@dataclass
class SettingSpec:
    """Everything fixed within one environment setting (one engine build)."""

    scenario: str
    setting: str
    particles: ParticleSpec
    shapes: list[ShapeSpec]
    cubes: CubeSpec | None
    bounds: np.ndarray                  # (2, 3) simulation domain, metres
    dt: float
    substeps: int
    solver: dict = field(default_factory=dict)   # engine-specific settings, for the record
    params: dict = field(default_factory=dict)   # Table 2 values of this setting


@dataclass
class EpisodeSpec:
    """What one episode randomises: shape start poses and joint trajectories, where the
    free matter and the cubes start."""

    q: dict[str, np.ndarray]            # shape -> (T, D) joints, relative to the build pose
    qdot: dict[str, np.ndarray]         # shape -> (T, D)
    particle_centre: np.ndarray         # (3,)
    cube_pos: np.ndarray                # (C, 3)
    actions: np.ndarray                 # (T, A)


def particle_size(sc: DictConfig, scale: DictConfig, material_cfg: DictConfig) -> float:
    """Coarser particles at smaller scales keep the volume: size x factor^(-1/3)."""
    return float(material_cfg.particle_size_m) * float(scale.particle_count_factor) ** (-1 / 3)


def recommended_substeps(kind: str, size: float, dt: float, fluid: DictConfig | None = None,
                         grid_density: float = 0.0) -> int:
    """Substeps per frame.

    MPM: Genesis's bound ceil(dt / (0.02 / grid_density)). SPH: the larger of Genesis's
    viscous bound ceil(dt / (0.01 (2 r)^2 / mu)) and the weakly-compressible CFL bound
    dt_sub <= cfl * h / c with h = 2 r and sound speed c = sqrt(stiffness * exponent / rho):
    Genesis checks only the first, and coarse (small-scale) particles exploded at it.
    """
    if kind == "fluid":
        viscous = dt / (0.01 * (2 * size) ** 2 / fluid.viscosity)
        c = float(np.sqrt(fluid.stiffness * fluid.exponent / fluid.rho))
        cfl = dt / (fluid.cfl * 2 * size / c)
        return int(np.ceil(max(viscous, cfl)))
    return int(np.ceil(dt / (0.02 / grid_density)))


def class_id(sc: DictConfig, name: str) -> int:
    return list(sc.classes).index(name)


def build_setting(sc: DictConfig, scale: DictConfig, setting: str, substep_multiplier: float = 1.0) -> SettingSpec:
    """The ``SettingSpec`` of ``setting`` (a key of ``sc.settings``) at this scale."""
    s = sc.settings[setting]
    count_factor = float(scale.particle_count_factor)
    dt = float(sc.frame_dt)
    bounds = np.array(sc.bounds_m, dtype=np.float64)
    if sc.name == "fluid_pour":
        size = particle_size(sc, scale, sc.fluid)
        wall = max(float(sc.wall_m), 3.0 * size)
        src_in = np.array([paper_to_m(sc, v) for v in s.source])
        tgt_in = np.array([paper_to_m(sc, v) for v in s.target])
        # The source is built upright at the arm range's centre; episodes move it by joints.
        arm = sc.arm
        src_base = np.array([np.mean(arm.x_cm), np.mean(arm.z_cm), np.mean(arm.y_cm)]) * 0.01 + np.asarray(arm.offset_m)
        shapes = [
            ShapeSpec("source_container", class_id(sc, "source_container"), open_container_boxes(src_in, wall),
                      src_base, ("x", "y", "z", "tilt")),
            ShapeSpec("target_container", class_id(sc, "target_container"), open_container_boxes(tgt_in, wall),
                      np.array([0.0, 0.0, wall + tgt_in[2] / 2])),
        ]
        n = max(8, int(round(s.water * count_factor)))
        counts = block_counts(n, src_in[0] - 0.6 * size, src_in[1] - 0.6 * size, size)
        centre = src_base + np.array([0, 0, -src_in[2] / 2 + counts[2] * size / 2 + 0.5 * size])
        particles = ParticleSpec("fluid", class_id(sc, "fluid"), size, counts, centre)
        sub = recommended_substeps("fluid", size, dt, fluid=sc.fluid)
        solver = {"engine": "genesis", "solver": "SPH (WCSPH)", "particle_size_m": size, "wall_m": wall,
                  **{k: float(v) for k, v in sc.fluid.items() if k != "particle_size_m"}}
        return SettingSpec(sc.name, setting, particles, shapes, None, bounds, dt,
                           max(1, int(np.ceil(sub * substep_multiplier))), solver, OmegaConf.to_container(s))
    if sc.name == "fluid_cube_shake":
        size = particle_size(sc, scale, sc.fluid)
        wall = max(float(sc.wall_m), 3.0 * size)
        inner = np.array([paper_to_m(sc, s.container[0]), paper_to_m(sc, s.container[1]),
                          paper_to_m(sc, sc.container_height)])
        arm = sc.arm
        base = np.array([np.mean(arm.x_cm) * 0.01 + arm.offset_m[0], np.mean(arm.z_cm) * 0.01 + arm.offset_m[1],
                         arm.y_cm[0] * 0.01 + arm.offset_m[2] + wall + inner[2] / 2])
        shapes = [ShapeSpec("container", class_id(sc, "container"), open_container_boxes(inner, wall), base, ("x", "y"))]
        n = max(8, int(round(s.water * count_factor)))
        counts = block_counts(n, inner[0] - 0.6 * size, inner[1] - 0.6 * size, size)
        centre = base + np.array([0, 0, -inner[2] / 2 + counts[2] * size / 2 + 0.5 * size])
        particles = ParticleSpec("fluid", class_id(sc, "fluid"), size, counts, centre)
        cubes = CubeSpec(class_id(sc, "cube"), paper_to_m(sc, sc.cube.size), float(sc.cube.density_kg_m3), int(s.cubes))
        sub = recommended_substeps("fluid", size, dt, fluid=sc.fluid)
        solver = {"engine": "genesis", "solver": "SPH (WCSPH) + rigid (two-way)", "particle_size_m": size,
                  "wall_m": wall, "container_inner_m": inner.tolist(),
                  **{k: float(v) for k, v in sc.fluid.items() if k != "particle_size_m"}}
        return SettingSpec(sc.name, setting, particles, shapes, cubes, bounds, dt,
                           max(1, int(np.ceil(sub * substep_multiplier))), solver, OmegaConf.to_container(s))
    if sc.name == "granular_push":
        size = particle_size(sc, scale, sc.granular)
        grid_density = float(sc.granular.grid_density) * float(sc.granular.particle_size_m) / size
        n = max(8, int(round(s.grains * count_factor)))
        side = max(2, int(round(n ** (1 / 3))))
        counts = (side, side, max(1, int(round(n / side ** 2))))
        centre = np.array([0.0, 0.0, counts[2] * size / 2 + 0.5 * size])
        particles = ParticleSpec("granular", class_id(sc, "granular"), size, counts, centre)
        p = sc.pusher
        half = np.array([paper_to_m(sc, p.thickness), paper_to_m(sc, p.width), paper_to_m(sc, p.height)]) / 2
        sink = 0.003   # sunk into the table so no floor layer slides under it
        shapes = [ShapeSpec("pusher", class_id(sc, "pusher"), np.array([[[0, 0, 0], half]]),
                            np.array([0.0, 0.0, half[2] - sink]), ("x", "y", "z", "yaw"))]
        sub = recommended_substeps("granular", size, dt, grid_density=grid_density)
        solver = {"engine": "genesis", "solver": "MPM.Sand", "particle_size_m": size, "grid_density": grid_density}
        return SettingSpec(sc.name, setting, particles, shapes, None, bounds, dt,
                           max(1, int(np.ceil(sub * substep_multiplier))), solver, OmegaConf.to_container(s))
    raise ValueError(f"unknown scenario {sc.name!r}")


def sample_episode(sc: DictConfig, spec: SettingSpec, rng: np.random.Generator, T: int,
                   speed_factor: float = 1.0) -> EpisodeSpec:
    """Randomise one episode of ``spec``: start poses, trajectories, where matter starts."""
    dt = spec.dt
    if sc.name == "fluid_pour":
        pos, q, qdot, actions = act.pour_actions(rng, sc.arm, T, dt, speed_factor)
        offset = pos - spec.shapes[0].base_pos
        q[:, :3] += offset
        return EpisodeSpec({"source_container": q}, {"source_container": qdot},
                           spec.particles.centre + offset, np.zeros((0, 3)), actions)
    if sc.name == "fluid_cube_shake":
        start, q, qdot, xy = act.shake_actions(rng, sc.arm, T, dt, speed_factor)
        cont = spec.shapes[0]
        base = np.array([start[0], start[1], cont.base_pos[2]])
        q = q + (start - cont.base_pos[:2])
        centre = spec.particles.centre + (base - cont.base_pos)
        inner_half = cont.boxes[0, 1, :2] - 2 * (cont.boxes[1, 1, 0])  # floor half size minus walls
        cubes = _place_cubes(rng, spec.cubes, base, inner_half, centre[2] + spec.particles.extent[2] / 2)
        return EpisodeSpec({"container": q}, {"container": qdot}, centre, cubes, xy)
    if sc.name == "granular_push":
        off = sc.pile_offset_m
        pile = np.array([rng.uniform(-off, off), rng.uniform(-off, off), 0.0])
        radius = float(spec.particles.extent[:2].max() / 2 * 1.2)
        lift = float(spec.particles.extent[2] + 0.05)
        q, qdot, actions = act.push_actions(rng, pile, radius, sc.push_length_m, float(sc.pusher.speed_m_s),
                                            T, dt, lift, speed_factor)
        return EpisodeSpec({"pusher": q}, {"pusher": qdot}, spec.particles.centre + pile, np.zeros((0, 3)), actions)
    raise ValueError(f"unknown scenario {sc.name!r}")


def shape_poses(shape: ShapeSpec, q: np.ndarray | None, T: int) -> np.ndarray:
    """World poses ``(T, 7)`` of ``shape`` under joint trajectory ``q (T, D)`` (None: static)."""
    pose = np.zeros((T, 7))
    pose[:, :3] = shape.base_pos
    pose[:, 3] = 1.0
    if q is None:
        return pose
    for j, name in enumerate(shape.joints):
        if name in ("x", "y", "z"):
            pose[:, "xyz".index(name)] += q[:, j]
        elif name == "tilt":
            pose[:, 3:] = quat_y(q[:, j])
        elif name == "yaw":
            pose[:, 3:] = quat_z(q[:, j])
    return pose


def _place_cubes(rng, cubes: CubeSpec, base: np.ndarray, inner_half: np.ndarray, z: float) -> np.ndarray:
    """Non-overlapping random cube centres on the liquid surface inside the container."""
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
