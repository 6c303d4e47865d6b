"""Seeded action generators: joint trajectories of the actuated shapes.

Each returns ``q (T, D)`` joint positions per frame, ``qdot (T, D)`` their velocities
(for the kinematic drive), and ``actions (T, A)`` as stored in the episode.
``speed_factor`` scales every speed (the stiff 'actions twice as fast' cases).
"""

from __future__ import annotations

import numpy as np


def _smoothstep_path(waypoints: np.ndarray, durations: np.ndarray, T: int, dt: float) -> np.ndarray:
    """Cosine-eased interpolation through ``waypoints (K, D)`` spending ``durations (K-1,)``
    seconds per leg; holds the last waypoint. Returns ``(T, D)``."""
    t = np.arange(T) * dt
    ends = np.cumsum(durations)
    out = np.empty((T, waypoints.shape[1]))
    for i, ti in enumerate(t):
        k = int(np.searchsorted(ends, ti, side="right"))
        if k >= len(durations):
            out[i] = waypoints[-1]
            continue
        start = ends[k] - durations[k]
        s = (ti - start) / durations[k]
        s = 0.5 - 0.5 * np.cos(np.pi * s)
        out[i] = (1 - s) * waypoints[k] + s * waypoints[k + 1]
    return out


def _velocity(q: np.ndarray, dt: float) -> np.ndarray:
    return np.gradient(q, dt, axis=0) if len(q) > 1 else np.zeros_like(q)


def pour_actions(rng: np.random.Generator, arm, T: int, dt: float, speed_factor: float = 1.0):
    """FluidPour: fixed random position in the arm range, a pour and random back-and-forth tilts.

    The first leg tilts the upright container past the pouring angle (``arm.pour_deg``);
    later legs rock it back (``arm.rock_deg``) and forth without standing it up again, so
    once the liquid starts to leave it keeps pouring: an episode contains the pour, not
    only its start (docs/simulation.md).

    Joints (x, y, z, tilt) relative to the container's build pose; the stored action is
    the absolute (x, y, z, tilt) of the source container centre (metres, radians).
    """
    pos = np.array([rng.uniform(*arm.x_cm), rng.uniform(*arm.z_cm), rng.uniform(*arm.y_cm)]) * 0.01
    pos = pos + np.asarray(arm.offset_m)
    pour, rock = np.deg2rad(arm.pour_deg), np.deg2rad(arm.rock_deg)
    angles, legs, a = [0.0], [], 0.0
    total = 0.0
    forward = True
    while total < T * dt:
        target = rng.uniform(*pour) if forward else rng.uniform(*rock)
        speed = np.deg2rad(rng.uniform(*arm.tilt_speed_deg_s)) * speed_factor
        dur = max(abs(target - a) / speed, 2 * dt)
        angles.append(target)
        legs.append(dur)
        total += dur
        a, forward = target, not forward
    tilt = _smoothstep_path(np.array(angles)[:, None], np.array(legs), T, dt)[:, 0]
    q = np.concatenate([np.zeros((T, 3)), tilt[:, None]], axis=1)
    actions = np.concatenate([np.repeat(pos[None], T, 0), tilt[:, None]], axis=1)
    return pos, q, _velocity(q, dt), actions


def shake_actions(rng: np.random.Generator, arm, T: int, dt: float, speed_factor: float = 1.0):
    """FluidCubeShake: a smooth random x-y path inside the arm range.

    Joints (x, y) relative to the start position; the action is the absolute (x, y)."""
    lo = np.array([arm.x_cm[0], arm.z_cm[0]]) * 0.01 + np.asarray(arm.offset_m[:2])
    hi = np.array([arm.x_cm[1], arm.z_cm[1]]) * 0.01 + np.asarray(arm.offset_m[:2])
    start = rng.uniform(lo, hi)
    points, legs, total = [start], [], 0.0
    while total < T * dt:
        step = rng.uniform(0.04, 0.12) * np.array([np.cos(th := rng.uniform(0, 2 * np.pi)), np.sin(th)])
        nxt = np.clip(points[-1] + step, lo, hi)
        speed = rng.uniform(*arm.speed_m_s) * speed_factor
        dur = max(np.linalg.norm(nxt - points[-1]) / speed, 2 * dt)
        points.append(nxt)
        legs.append(dur)
        total += dur
    xy = _smoothstep_path(np.array(points), np.array(legs), T, dt)
    q = xy - start
    return start, q, _velocity(q, dt), xy


def push_actions(rng: np.random.Generator, pile_centre: np.ndarray, pile_radius: float, push_length,
                 speed: float, T: int, dt: float, lift: float, speed_factor: float = 1.0):
    """GranularPush: straight pushes from a random start to a random end, the pusher
    perpendicular to the push. Between pushes it rises by ``lift``, moves over, lowers.

    Joints (x, y, z, yaw) absolute; the action per frame is the current push's
    (start x, start y, end x, end y)."""
    q = np.zeros((T, 4))
    actions = np.zeros((T, 4))
    speed = speed * speed_factor
    t = 0
    prev = None
    while t < T:
        theta = rng.uniform(0, 2 * np.pi)
        d = np.array([np.cos(theta), np.sin(theta)])
        side = rng.uniform(-0.5, 0.5) * pile_radius * np.array([-d[1], d[0]])
        start = pile_centre[:2] + side - d * (pile_radius + 0.03)
        end = start + d * rng.uniform(*push_length)
        n_push = max(2, int(np.ceil(np.linalg.norm(end - start) / speed / dt)))
        if prev is not None:  # lift, move above the pile, lower: 3 legs
            n_move = 8
            way = np.array([[*prev[:2], 0, prev[3]], [*prev[:2], lift, prev[3]],
                            [*start, lift, theta], [*start, 0, theta]])
            path = _smoothstep_path(way, np.full(3, n_move * dt / 3), n_move, dt)
            m = min(n_move, T - t)
            q[t:t + m] = path[:m]
            actions[t:t + m] = [*start, *end]
            t += m
            if t >= T:
                break
        s = 0.5 - 0.5 * np.cos(np.pi * np.linspace(0, 1, n_push))
        seg = np.concatenate([start[None] + s[:, None] * (end - start)[None], np.zeros((n_push, 1)),
                              np.full((n_push, 1), theta)], axis=1)
        m = min(n_push, T - t)
        q[t:t + m] = seg[:m]
        actions[t:t + m] = [*start, *end]
        t += m
        prev = q[t - 1].copy()
    return q, _velocity(q, dt), actions
