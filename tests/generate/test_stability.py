"""The episode checks catch what Genesis does silently when a step is too large."""

import numpy as np
from omegaconf import OmegaConf

from intphys.generate.geometry import open_container_boxes
from intphys.generate.stability import check_episode

LIMITS = OmegaConf.create(dict(max_speed_m_s=8.0, wall_tolerance=0.02, escape_tolerance=0.02, leak_tolerance=0.03))
BOUNDS = np.array([[-0.5, -0.5, 0.0], [0.5, 0.5, 1.0]])


def resting(T=10, N=200):
    rng = np.random.default_rng(0)
    p = rng.uniform(-0.1, 0.1, (N, 3)) + [0, 0, 0.2]
    return np.repeat(p[None], T, 0).astype(np.float32)


def check(pos, walls=(), n=None):
    return check_episode(pos, 1 / 30, BOUNDS, 0.01, list(walls), LIMITS, n or pos.shape[1])


def test_resting_matter_passes():
    r = check(resting())
    assert r.ok and r.reason == "ok"


def test_nan_fails():
    p = resting()
    p[3, 5, 1] = np.nan
    r = check(p)
    assert not r.ok and "non-finite" in r.reason


def test_explosion_clamped_at_the_box_is_caught_by_speed_and_walls():
    p = resting()
    p[5:, :50] = [0.5, 0.5, 1.0]  # Genesis clamps runaway particles to the domain box
    r = check(p)
    assert not r.ok and "max speed" in r.reason and "simulation box" in r.reason


def test_escape_and_count():
    p = resting()
    p[-1, :10, 0] = 3.0
    r = check(p)
    assert not r.ok and "escaped" in r.reason
    assert "particle count" in check(resting(), n=201).reason


def test_grains_resting_a_little_below_the_table_have_not_escaped():
    # MPM grains on the floor sink a fraction of a particle (0.01 m here) below z = 0.
    p = resting()
    p[:, :20, 2] = -0.002
    assert check(p).ok
    p[-1, :20, 2] = -0.05                                  # 5 particle sizes down: gone
    r = check(p)
    assert not r.ok and "escaped" in r.reason


def test_particles_inside_container_walls_count_as_a_leak():
    boxes = open_container_boxes((0.2, 0.2, 0.2), 0.04)
    pose = np.tile([0, 0, 0.2, 1, 0, 0, 0], (10, 1)).astype(float)
    p = resting()
    p[:, :20] = [0.12, 0.0, 0.2]  # inside the +x wall (x in [0.1, 0.14])
    r = check(p, walls=[(boxes, pose)])
    assert not r.ok and "inside container walls" in r.reason
    assert check(resting(), walls=[(boxes, pose)]).ok


def test_liquid_sunk_less_than_a_particle_into_a_wall_is_no_leak():
    # Resting SPH liquid sinks about half a particle (here 0.01 m) into the wall it rests
    # against; only matter one particle size deep counts as inside.
    boxes = open_container_boxes((0.2, 0.2, 0.2), 0.04)
    pose = np.tile([0, 0, 0.2, 1, 0, 0, 0], (10, 1)).astype(float)
    p = resting()
    p[:, :20] = [0.105, 0.0, 0.2]  # half a particle into the +x wall (inner face x = 0.1)
    assert check(p, walls=[(boxes, pose)]).ok
    p[:, :20] = [0.115, 0.0, 0.2]  # one and a half particles into it
    assert not check(p, walls=[(boxes, pose)]).ok
