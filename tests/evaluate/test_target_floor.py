"""scripts/target_floor.py: where a rollout's liquid ends against FluidPour's target, on
hand-placed points (target inner box 0.2 x 0.2 x 0.1 m centred at z = 0.07: floor at 0.02)."""

import numpy as np
import pytest
from handmade import make_episode, still_pose

from scripts.target_floor import episode_shares, floor_shares

POUR = ["background", "fluid", "source_container", "target_container"]
POSE = still_pose([0, 0, 0.07], 1)[0]
INNER = np.array([0.2, 0.2, 0.1])


def test_points_through_the_floor_beside_and_inside_the_target():
    pts = np.array([[0.0, 0.0, 0.05],      # inside
                    [0.05, 0.0, 0.00],     # over the footprint, below the inner floor
                    [0.0, 0.09, 0.10],     # over the footprint, inside
                    [0.3, 0.0, 0.05]])     # beside the target
    s = floor_shares(pts, POSE, INNER)
    assert s.footprint == pytest.approx(0.75) and s.below_floor == pytest.approx(1 / 3)
    assert s.inside == pytest.approx(0.5)
    assert np.isnan(floor_shares(np.zeros((0, 3)), POSE, INNER).footprint)
    assert np.isnan(floor_shares(np.array([[0.3, 0.0, 0.05]]), POSE, INNER).below_floor)   # none over it


def test_last_step_of_a_rollout_against_the_simulators_frame():
    """Three frames; the rollout's two steps predict frames 1 and 2; only fluid counts."""
    sim = np.zeros((3, 2, 3))
    sim[2] = [[0.0, 0.0, 0.05], [0.0, 0.0, 0.06]]          # both in the target at frame 2
    ep = make_episode(sim, np.ones(2), POUR, {"target_container": still_pose([0, 0, 0.07], 3)},
                      params={"target": [1.0, 1.0, 0.5]}, unit_m=0.2)
    pred = np.zeros((2, 3, 3))
    pred[-1] = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.05], [0.5, 0.5, 0.5]]    # the last point is not fluid
    p, s = episode_shares(ep, pred, np.array([1, 1, 3]))
    assert (p.footprint, p.below_floor, p.inside) == pytest.approx((1.0, 0.5, 0.5))
    assert (s.footprint, s.below_floor, s.inside) == pytest.approx((1.0, 0.0, 1.0))


def test_the_inferred_cloud_of_the_last_frame_is_scored_beside_them():
    """With the read-out of the rollout's last frame: its fluid points' shares too (a
    point below the floor, one inside, a container point that does not count)."""
    sim = np.zeros((3, 1, 3))
    ep = make_episode(sim, np.ones(1), POUR, {"target_container": still_pose([0, 0, 0.07], 3)},
                      params={"target": [1.0, 1.0, 0.5]}, unit_m=0.2)
    cloud = (np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.05], [0.0, 0.0, 0.05]]), np.array([1, 1, 3]))
    p, s, c = episode_shares(ep, np.zeros((2, 1, 3)), np.array([1]), cloud=cloud)
    assert (c.footprint, c.below_floor, c.inside) == pytest.approx((1.0, 0.5, 0.5))
    assert len(episode_shares(ep, np.zeros((2, 1, 3)), np.array([1]))) == 2
