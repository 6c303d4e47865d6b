"""A physics-free stand-in engine for fast tests and demos (``generate.engine=analytic``).

It moves the free matter with the first moving shape (dragged along, lagging and
settling under a simple spring-damper), so episodes have the real format, real
renders and non-trivial motion, in milliseconds. Not physics: never used for results.
"""

from __future__ import annotations

import time

import numpy as np

from intphys.generate.engine import SimResult
from intphys.generate.geometry import quat_to_matrix
from intphys.generate.scenes import EpisodeSpec, SettingSpec, shape_poses


class AnalyticSetting:
    """Same interface as ``GenesisSetting``: ``run(ep) -> SimResult``."""

    build_time_s = 0.0

    def __init__(self, spec: SettingSpec, device: str = "cpu", seed: int = 0):
        self.spec = spec
        p = spec.particles
        g = [(np.arange(n) + 0.5) * p.size - n * p.size / 2 for n in p.counts]
        self.local = np.stack(np.meshgrid(*g, indexing="ij"), -1).reshape(-1, 3)
        self.n_particles = len(self.local)

    def run(self, ep: EpisodeSpec, settle_frames: int = 5) -> SimResult:
        t0 = time.perf_counter()
        shape = next(s for s in self.spec.shapes if s.name in ep.q)
        q = ep.q[shape.name]
        T = q.shape[0]
        pose = shape_poses(shape, q, T)
        lead = pose[:, :3] - pose[:1, :3]
        # Spring-damper follower: the matter lags the shape's translation and catches up.
        follow = np.zeros((T, 3))
        v = np.zeros(3)
        for t in range(1, T):
            a = 400.0 * (lead[t] - follow[t - 1]) - 40.0 * v  # critically damped
            v = v + a * self.spec.dt
            follow[t] = follow[t - 1] + v * self.spec.dt
        start = ep.particle_centre + self.local
        if "tilt" in shape.joints:  # turn with a tilting container, about its pivot
            R = quat_to_matrix(pose[:, 3:])                      # (T, 3, 3)
            rel = start - pose[0, :3]
            pos = np.einsum("tij,nj->tni", R, rel) + pose[0, :3] + follow[:, None, :]
        else:
            pos = start[None] + follow[:, None, :]
        pos = np.clip(pos, self.spec.bounds[0] + self.spec.particles.size, self.spec.bounds[1] - self.spec.particles.size)
        vel = np.gradient(pos, self.spec.dt, axis=0) if T > 1 else np.zeros_like(pos)
        C = len(ep.cube_pos)
        cpos = np.repeat(ep.cube_pos[None], T, 0) + follow[:, None, :]
        cquat = np.zeros((T, C, 4))
        cquat[..., 0] = 1.0
        return SimResult(pos.astype(np.float32), vel.astype(np.float32), cpos.astype(np.float32),
                         cquat.astype(np.float32), time.perf_counter() - t0)
