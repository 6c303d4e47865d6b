"""Genesis physics engine wrapper: build one setting once, run many episodes on it.

Liquids are SPH (``SPH.Liquid``), granular matter is MPM (``MPM.Sand``), cubes are free
rigid bodies two-way coupled to the liquid, and the containers/pusher are kinematic
MJCF bodies (slide/hinge joints, gravity compensated) driven every frame by
``set_dofs_position`` + ``set_dofs_velocity``. Only the solvers a setting needs are built.
Glossary: T frames, N particles, C cubes.
"""

from __future__ import annotations

import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from intphys.generate.scenes import JOINTS, EpisodeSpec, SettingSpec

_GS_READY = False


# Quadrants CPU threads unless QD_NUM_THREADS is set. One thread makes a run
# bit-reproducible: with more, the SPH solver's parallel sums change order from run to
# run, and a pour's splash turns that rounding into centimetres within 10-15 frames. Two
# threads were 4-8 % faster on the 2-core machine (docs/simulation.md,
# "Determinism"; python -m benchmarks.bench_sim_threads).
DEFAULT_SIM_THREADS = 1


def init_genesis(device: str = "cpu", seed: int = 0) -> None:
    """Initialise Genesis once per process (CPU backend unless a GPU is asked for)."""
    global _GS_READY
    if _GS_READY:
        return
    os.environ.setdefault("QD_NUM_THREADS", str(DEFAULT_SIM_THREADS))
    import genesis as gs

    backend = gs.gpu if device in ("cuda", "gpu") else gs.cpu
    gs.init(backend=backend, logging_level="warning", seed=seed, precision="32")
    _GS_READY = True


def shape_mjcf(name: str, boxes: np.ndarray, base_pos: np.ndarray, joints: tuple[str, ...],
               density: float = 1e5) -> str:
    """MJCF text of one kinematic body made of boxes, with the given joints."""
    lines = [f'<mujoco model="{name}"><worldbody>',
             f'<body name="{name}" pos="{base_pos[0]:.6f} {base_pos[1]:.6f} {base_pos[2]:.6f}">']
    for j in joints:
        kind, axis = JOINTS[j]
        lines.append(f'<joint name="{name}_{j}" type="{kind}" axis="{axis[0]} {axis[1]} {axis[2]}" '
                     f'limited="false" damping="0" armature="0.01"/>')
    for c, h in boxes:
        lines.append(f'<geom type="box" pos="{c[0]:.6f} {c[1]:.6f} {c[2]:.6f}" '
                     f'size="{h[0]:.6f} {h[1]:.6f} {h[2]:.6f}" density="{density:g}"/>')
    lines.append("</body></worldbody></mujoco>")
    return "\n".join(lines)


@dataclass
class SimResult:
    """Raw per-frame state of one episode."""

    particles: np.ndarray      # (T, N, 3)
    particle_vel: np.ndarray   # (T, N, 3)
    cube_pos: np.ndarray       # (T, C, 3)
    cube_quat: np.ndarray      # (T, C, 4) wxyz
    wall_time_s: float


class GenesisSetting:
    """One built Genesis scene for one ``SettingSpec``; ``run`` resets it per episode."""

    def __init__(self, spec: SettingSpec, device: str = "cpu", seed: int = 0):
        init_genesis(device, seed)
        import genesis as gs

        self.spec = spec
        p = spec.particles
        lo, hi = spec.bounds
        opts = dict(sim_options=gs.options.SimOptions(dt=spec.dt, substeps=spec.substeps, gravity=(0, 0, -9.81)),
                    rigid_options=gs.options.RigidOptions(enable_collision=spec.cubes is not None),
                    show_viewer=False)
        if p.material == "fluid":
            opts["sph_options"] = gs.options.SPHOptions(particle_size=p.size, lower_bound=tuple(lo),
                                                        upper_bound=tuple(hi))
        else:
            gd = spec.solver["grid_density"]
            # The usable MPM domain is ~3 cells smaller than its bounds: pad them.
            pad = 3.5 / gd
            opts["mpm_options"] = gs.options.MPMOptions(particle_size=p.size, grid_density=gd,
                                                        lower_bound=tuple(lo - pad), upper_bound=tuple(hi + pad))
        self.scene = gs.Scene(**opts)
        if p.material == "granular":
            # The table, with the scene's coupling friction with the grains (Genesis's 0.1
            # unless scenario.granular.floor_friction says otherwise: at 0.1 the pile slides
            # apart on its base into a sheet; docs/simulation.md, "The table's friction").
            self.scene.add_entity(gs.morphs.Plane(),
                                  material=gs.materials.Rigid(coup_friction=float(spec.solver["floor_friction"])))
        self._tmp = tempfile.TemporaryDirectory(prefix="intphys_mjcf_")
        self.shapes = {}
        for s in spec.shapes:
            path = Path(self._tmp.name) / f"{s.name}.xml"
            path.write_text(shape_mjcf(s.name, s.boxes, s.base_pos, s.joints))
            self.shapes[s.name] = self.scene.add_entity(
                gs.morphs.MJCF(file=str(path)),
                material=gs.materials.Rigid(gravity_compensation=1.0, friction=0.5))
        if p.material == "fluid":
            sv = spec.solver
            mat = gs.materials.SPH.Liquid(rho=sv["rho"], stiffness=sv["stiffness"], exponent=sv["exponent"],
                                          mu=sv["viscosity"], sampler="regular")
        else:
            mat = gs.materials.MPM.Sand(sampler="regular")
        # A block slightly smaller than counts x size so the regular sampler gives counts exactly.
        self.matter = self.scene.add_entity(gs.morphs.Box(pos=tuple(p.centre), size=tuple(p.extent - 0.01 * p.size)),
                                            material=mat)
        self.cubes = []
        if spec.cubes is not None:
            for k in range(spec.cubes.count):
                self.cubes.append(self.scene.add_entity(
                    gs.morphs.Box(pos=(0.0, 0.0, 0.5 + k * 0.1), size=(spec.cubes.size,) * 3),
                    material=gs.materials.Rigid(rho=spec.cubes.density, friction=0.3)))
        t0 = time.perf_counter()
        self.scene.build()
        self.build_time_s = time.perf_counter() - t0
        self.n_particles = int(self.matter.n_particles)

    def run(self, ep: EpisodeSpec, settle_frames: int = 5) -> SimResult:
        """Reset, place matter/cubes/shapes as ``ep`` says, let the matter settle for
        ``settle_frames`` with the shapes still (the paper assumes free matter starts at
        rest), then step through the episode's frames, recording after each step."""
        import torch

        T = next(iter(ep.q.values())).shape[0]
        self.scene.reset()
        self.matter.set_position(torch.as_tensor(ep.particle_centre, dtype=torch.float32))
        for cube, pos in zip(self.cubes, ep.cube_pos):
            cube.set_pos(torch.as_tensor(pos, dtype=torch.float32))
            cube.set_quat(torch.tensor([1.0, 0.0, 0.0, 0.0]))
        n, C = self.n_particles, len(self.cubes)
        parts = np.zeros((T, n, 3), np.float32)
        vel = np.zeros((T, n, 3), np.float32)
        cpos = np.zeros((T, C, 3), np.float32)
        cquat = np.zeros((T, C, 4), np.float32)
        for _ in range(settle_frames):
            self._drive(ep, 0, moving=False)
            self.scene.step()
        t0 = time.perf_counter()
        for t in range(T):
            self._drive(ep, t, moving=t > 0)
            if t > 0:
                self.scene.step()
            parts[t] = _np(self.matter.get_particles_pos())
            vel[t] = _np(self.matter.get_particles_vel())
            for k, cube in enumerate(self.cubes):
                cpos[t, k] = _np(cube.get_pos())
                cquat[t, k] = _np(cube.get_quat())
        return SimResult(parts, vel, cpos, cquat, time.perf_counter() - t0)

    def _drive(self, ep: EpisodeSpec, t: int, moving: bool) -> None:
        """Put every kinematic shape at its frame-``t`` joints (with its velocity when moving)."""
        import torch

        for name, q in ep.q.items():
            ent = self.shapes[name]
            ent.set_dofs_position(torch.as_tensor(q[t], dtype=torch.float32))
            qd = ep.qdot[name][t] if moving else np.zeros_like(q[t])
            ent.set_dofs_velocity(torch.as_tensor(qd, dtype=torch.float32))


def _np(x) -> np.ndarray:
    return x.detach().cpu().numpy() if hasattr(x, "detach") else np.asarray(x)
