"""What a scene is: the specs a scene class builds from its scenario config, and the
base class every scene derives from.

A scene class (named by ``scenario.scene._target_`` in ``conf/scenario/<scene>.yaml``)
turns the scenario's numbers into what one environment setting contains
(``build_setting``: fixed for every episode of it) and what one episode randomises
(``sample_episode``). Only what a scenario lists is described: GranularPush has no liquid
and no cubes, FluidPour has no cubes. The physics engines (``intphys.generate.engine``,
``intphys.generate.analytic``) build exactly these specs and know no scene by name.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from hydra.utils import get_class
from omegaconf import DictConfig, OmegaConf

from intphys.generate.geometry import block_counts, quat_y, quat_z
from intphys.shared.config import ConfigError

JOINTS = {"x": ("slide", (1, 0, 0)), "y": ("slide", (0, 1, 0)), "z": ("slide", (0, 0, 1)),
          "tilt": ("hinge", (0, 1, 0)), "yaw": ("hinge", (0, 0, 1))}


@dataclass
class ShapeSpec:
    """A known (kinematic) shape: boxes ``(B, 2, 3)`` (centre, half size) in its local
    frame, placed at ``base_pos`` when all joints are 0. Static when ``joints`` is empty.
    ``container``: an open box that holds matter (the leak check looks inside its walls)."""

    name: str
    class_id: int
    boxes: np.ndarray
    base_pos: np.ndarray
    joints: tuple[str, ...] = ()
    container: bool = False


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


class Scene:
    """Base class of the scenes. ``config`` is the scenario config
    (``conf/scenario/<scene>.yaml``); a subclass implements ``build_setting`` and
    ``sample_episode`` and may check its own setting keys in ``validate``."""

    def __init__(self, config: DictConfig):
        self.config = config

    @property
    def name(self) -> str:
        return str(self.config.name)

    def class_id(self, name: str) -> int:
        """Mask id of class ``name`` (its index in ``scenario.classes``)."""
        return list(self.config.classes).index(name)

    def validate(self) -> None:
        """Raise ``ConfigError`` naming the key when a setting of this scene is invalid."""

    def setting_spec(self, setting: str, particles: ParticleSpec, shapes: list[ShapeSpec], cubes: CubeSpec | None,
                     substeps: int, solver: dict) -> SettingSpec:
        """The ``SettingSpec`` of ``setting`` with what the scenario gives every setting
        (name, bounds, frame dt, the setting's own Table 2 values)."""
        sc = self.config
        return SettingSpec(sc.name, setting, particles, shapes, cubes, np.array(sc.bounds_m, dtype=np.float64),
                           float(sc.frame_dt), substeps, solver, OmegaConf.to_container(sc.settings[setting]))

    def build_setting(self, scale: DictConfig, setting: str, substep_multiplier: float = 1.0) -> SettingSpec:
        """The ``SettingSpec`` of ``setting`` (a key of ``scenario.settings``) at ``scale``."""
        raise NotImplementedError

    def sample_episode(self, spec: SettingSpec, rng: np.random.Generator, T: int,
                       speed_factor: float = 1.0) -> EpisodeSpec:
        """Randomise one ``T``-frame episode of ``spec``: start poses, trajectories, where
        the matter starts; ``speed_factor`` multiplies every action speed."""
        raise NotImplementedError

    def _require_count(self, setting: str, key: str, minimum: int = 1) -> None:
        value = self.config.settings[setting].get(key)
        if not (isinstance(value, int) and not isinstance(value, bool) and value >= minimum):
            raise ConfigError(f"invalid config: scenario.settings.{setting}.{key}={value!r}; "
                              f"allowed: an integer >= {minimum}")

    def _require_sizes(self, setting: str, key: str, n: int) -> None:
        value = self.config.settings[setting].get(key)
        ok = value is not None and len(value) == n and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 for v in value)
        if not ok:
            raise ConfigError(f"invalid config: scenario.settings.{setting}.{key}={value!r}; "
                              f"allowed: a list of {n} positive numbers (paper units)")


def make_scene(sc: DictConfig) -> Scene:
    """The scene object ``scenario.scene._target_`` names, built on the scenario config.
    Raises ``ConfigError`` naming the key when the class is missing or not a ``Scene``."""
    target = (sc.get("scene") or {}).get("_target_")
    try:
        cls = get_class(str(target)) if target else None
    except (ImportError, ValueError, AttributeError) as e:
        raise ConfigError(f"invalid config: scenario.scene._target_={target!r}; allowed: the import path of "
                          f"a Scene subclass (e.g. intphys.generate.scenes.FluidPour): {e}") from e
    if cls is None or not (isinstance(cls, type) and issubclass(cls, Scene)):
        raise ConfigError(f"invalid config: scenario.scene._target_={target!r}; allowed: the import path of a "
                          "subclass of intphys.generate.scenes.Scene (e.g. intphys.generate.scenes.FluidPour)")
    return cls(sc)


def scaled_count(count: int, scale: DictConfig) -> int:
    """Particles at ``scale``: the paper's ``count`` x ``scale.particle_count_factor``, at least 8."""
    return max(8, int(round(count * float(scale.particle_count_factor))))


def liquid_in_container(class_id: int, n: int, inner: np.ndarray, centre: np.ndarray, size: float) -> ParticleSpec:
    """``n`` liquid particles of ``size`` in a block resting on the floor of an open
    container of inner size ``inner`` (3,) whose inner centre is ``centre`` (3,)."""
    counts = block_counts(n, inner[0] - 0.6 * size, inner[1] - 0.6 * size, size)
    block_centre = centre + np.array([0, 0, -inner[2] / 2 + counts[2] * size / 2 + 0.5 * size])
    return ParticleSpec("fluid", class_id, size, counts, block_centre)


def sph_solver(fluid: DictConfig, size: float, wall: float, solver: str, **extra) -> dict:
    """The record of an SPH liquid's solver settings (``SettingSpec.solver``)."""
    return {"engine": "genesis", "solver": solver, "particle_size_m": size, "wall_m": wall, **extra,
            **{k: float(v) for k, v in fluid.items() if k != "particle_size_m"}}


def particle_size(scale: DictConfig, material_cfg: DictConfig) -> float:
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


def scaled_substeps(base: int, substep_multiplier: float) -> int:
    """Substeps per frame after the run's multiplier (stiff cases, retries), at least 1."""
    return max(1, int(np.ceil(base * substep_multiplier)))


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
