"""Checks every episode passes before it is stored.

Genesis raises nothing when a step is too large: particles are clamped to the
simulation box at 100+ m/s. So besides NaN/Inf and particle conservation we look at the
maximum speed, the share of particles pressed against the box walls, the share that
left the scene bounds, and the share inside a container's walls (a leak).
Glossary: T frames, N particles.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from intphys.generate.geometry import inside_boxes


@dataclass
class StabilityReport:
    finite: bool
    count_conserved: bool
    max_speed_m_s: float
    at_box_walls: float        # max over frames of the share of particles against the box, off the floor
    escaped: float             # share of particles > half a particle outside the scene bounds, last frame
    in_walls: float            # max over frames of the share of particles inside container walls
    ok: bool
    reason: str

    def as_dict(self) -> dict:
        return asdict(self)


def check_episode(positions: np.ndarray, dt: float, bounds: np.ndarray, particle_size: float,
                  walls: list[tuple[np.ndarray, np.ndarray]], limits, expected_count: int) -> StabilityReport:
    """Check ``positions (T, N, 3)``.

    ``walls``: per container, ``(boxes (B, 2, 3) local, poses (T, 7))``. ``limits`` has
    max_speed_m_s, wall_tolerance, escape_tolerance, leak_tolerance.
    """
    T, N = positions.shape[:2]
    finite = bool(np.isfinite(positions).all())
    conserved = N == expected_count
    if not finite or N == 0:
        return StabilityReport(finite, conserved, float("inf"), 1.0, 1.0, 1.0, False,
                               "non-finite particle positions" if not finite else "no particles")
    speed = np.linalg.norm(np.diff(positions, axis=0), axis=-1) / dt if T > 1 else np.zeros((1, N))
    max_speed = float(speed.max())
    lo, hi = bounds
    near = ((positions < lo + particle_size) | (positions > hi - particle_size)).any(-1)
    # Spilled matter flows along the floor to the box: that is no explosion. Runaway
    # particles are clamped to the box at every height.
    near &= positions[..., 2] > lo[2] + 2 * particle_size
    at_walls = float(near.mean(-1).max())
    # Half a particle of slack on every face: MPM grains resting on the table sink a
    # fraction of a particle below z = 0, and matter touching a bound face is contact,
    # not an escape.
    slack = 0.5 * particle_size
    outside = ((positions[-1] < lo - slack) | (positions[-1] > hi + slack)).any(-1).mean()
    in_walls = 0.0
    for boxes, poses in walls:
        for t in range(0, T, max(1, T // 10)):
            inside = inside_boxes(positions[t], boxes, poses[t], depth=particle_size)
            in_walls = max(in_walls, float(inside.mean()))
    reasons = []
    if not conserved:
        reasons.append(f"particle count {N} != {expected_count}")
    if max_speed > limits.max_speed_m_s:
        reasons.append(f"max speed {max_speed:.1f} m/s > {limits.max_speed_m_s}")
    if at_walls > limits.wall_tolerance:
        reasons.append(f"{at_walls:.1%} of particles at the simulation box walls > {limits.wall_tolerance:.1%}")
    if outside > limits.escape_tolerance:
        reasons.append(f"{outside:.1%} escaped the scene bounds > {limits.escape_tolerance:.1%}")
    if in_walls > limits.leak_tolerance:
        reasons.append(f"{in_walls:.1%} inside container walls > {limits.leak_tolerance:.1%}")
    return StabilityReport(finite, conserved, max_speed, at_walls, float(outside), in_walls,
                           not reasons, "; ".join(reasons) or "ok")

