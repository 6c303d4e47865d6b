"""The rollout loss against hand-computed values: materials and samples never mix, one-sided
terms are skipped and counted, weights scale their terms, the position term needs correspondence."""

from __future__ import annotations

import re

import pytest
import torch

from intphys.dynamics.losses import LossWeights, rollout_loss, thin_target


def target(pos, kind, batch):
    return {"pos": torch.tensor(pos, dtype=torch.float32), "kind": torch.tensor(kind), "batch": torch.tensor(batch)}


# Two samples; sample 0 has a fluid point (kind 0) and a rigid point (kind 1), sample 1 one fluid point.
PRED = torch.tensor([[0.0, 0, 0], [1.0, 0, 0], [5.0, 0, 0]])
KIND = torch.tensor([0, 1, 0])
BATCH = torch.tensor([0, 0, 1])


def test_chamfer_is_per_material_and_per_sample():
    # Targets: sample 0 fluid at x=0.3 (so its rigid target at x=1 is 0 away); sample 1 fluid at 5.5.
    tgt = target([[0.3, 0, 0], [1.0, 0, 0], [5.5, 0, 0]], [0, 1, 0], [0, 0, 1])
    w = LossWeights(chamfer_weight=1.0, spacing_weight=0.0)
    t = rollout_loss([PRED], KIND, BATCH, [tgt], 2, ["fluid", "rigid"], w, d_min=0.0)
    # Fluid: mean over the two samples of 0.3 and 0.5 (mixing samples would pair 0.3 with 5.0).
    assert t["chamfer_fluid"].item() == pytest.approx(0.4)
    assert t["chamfer_rigid"].item() == pytest.approx(0.0)     # sample 0 only; sample 1 has none on either side
    assert t["chamfer"].item() == pytest.approx(0.4) and t["loss"].item() == pytest.approx(0.4)
    assert t["skipped"].item() == 0


def test_one_sided_terms_are_skipped_and_counted():
    tgt = target([[0.3, 0, 0], [5.5, 0, 0]], [0, 0], [0, 1])    # no rigid target: the perception missed the cube
    t = rollout_loss([PRED], KIND, BATCH, [tgt], 2, ["fluid", "rigid"], LossWeights(spacing_weight=0.0), d_min=0.0)
    assert t["skipped"].item() == 1 and t["chamfer_rigid"].item() == 0.0
    assert t["chamfer_fluid"].item() == pytest.approx(0.4)


def test_weights_scale_their_terms_and_steps_average():
    tgt = target([[0.3, 0, 0], [1.0, 0, 0], [5.5, 0, 0]], [0, 1, 0], [0, 0, 1])
    close = PRED.clone()
    close[1] = torch.tensor([0.05, 0, 0])        # sample 0's two points 5 cm apart: spacing with d_min 0.1
    w = LossWeights(chamfer_weight=2.0, spacing_weight=3.0, emd_weight=0.5)
    t = rollout_loss([PRED, close], KIND, BATCH, [tgt, tgt], 2, ["fluid", "rigid"], w, d_min=0.1)
    # spacing per cloud = mean over points of sum relu(d_min - d): sample 0 step 2: (0.05 + 0.05) / 2.
    assert t["spacing"].item() == pytest.approx(0.05 / 4)     # mean over 2 steps x 2 samples
    # One point a side: EMD and Chamfer are that distance. Fluid 0.3 and 0.5 at both steps;
    # rigid 0 at step 1, |0.05 - 1| at step 2: 0.4 + 0.475.
    assert t["emd"].item() == pytest.approx(0.875) and t["chamfer"].item() == pytest.approx(0.875)
    expected = 2.0 * t["chamfer"] + 3.0 * t["spacing"] + 0.5 * t["emd"]
    assert t["loss"].item() == pytest.approx(expected.item())


def test_position_term_needs_correspondence_and_uses_the_acceleration_unit():
    tgt = target([[0.0, 0, 0.2], [1.0, 0, 0], [5.0, 0, 0]], [0, 1, 0], [0, 0, 1])
    w = LossWeights(chamfer_weight=0.0, spacing_weight=0.0, position_weight=1.0)
    t = rollout_loss([PRED], KIND, BATCH, [tgt], 2, ["fluid", "rigid"], w, d_min=0.0, correspondence=True,
                     position_scale=0.1)
    assert t["position"].item() == pytest.approx((0.2 ** 2 / 3) / 0.1 ** 2)   # mean squared error / scale^2
    none = rollout_loss([PRED], KIND, BATCH, [tgt], 2, ["fluid", "rigid"], w, d_min=0.0, correspondence=False)
    assert "position" not in none and none["loss"].item() == 0.0


def test_thinned_targets_leave_no_partial_matching_in_the_dense_part():
    """Two predicted points sit on the dense cluster of a target with 6 points there and
    2 far away. Against every target point the EMD matches the prediction inside the
    cluster (0); thinned to 2 by farthest point sampling the target keeps both regions and
    the uncovered one is charged."""
    pred = torch.tensor([[0.0, 0, 0], [0.1, 0, 0]])
    dense = [[0.0, 0, 0], [0.1, 0, 0], [0.0, 0.1, 0], [0.1, 0.1, 0], [0.05, 0.05, 0], [0.0, 0.05, 0]]
    tgt = target(dense + [[4.0, 0, 0], [4.1, 0, 0]], [0] * 8, [0] * 8)
    kind, batch = torch.zeros(2, dtype=torch.long), torch.zeros(2, dtype=torch.long)
    w = LossWeights(chamfer_weight=0.0, spacing_weight=0.0, emd_weight=1.0)
    every = rollout_loss([pred], kind, batch, [tgt], 1, ["fluid"], w, d_min=0.0)
    fps = rollout_loss([pred], kind, batch, [tgt], 1, ["fluid"], w, d_min=0.0, thin="fps")
    assert every["emd"].item() == pytest.approx(0.0)
    # FPS from point 0 takes (0, 0, 0) then the farthest, (4.1, 0, 0): matched to (0, 0, 0) and (0.1, 0, 0).
    assert fps["emd"].item() == pytest.approx(0.5 * (0.0 + 4.0), abs=1e-6)


def test_random_thinning_draws_from_the_generator_and_keeps_small_targets():
    q = torch.arange(30, dtype=torch.float32).reshape(10, 3)
    a = thin_target(q, 4, "random", torch.Generator().manual_seed(3))
    b = thin_target(q, 4, "random", torch.Generator().manual_seed(3))
    assert a.shape == (4, 3) and torch.equal(a, b)                     # the same seed, the same subset
    assert len({tuple(r.tolist()) for r in a}) == 4                    # without replacement
    assert all(any(torch.equal(r, s) for s in q) for r in a)           # points of the target, unchanged
    assert thin_target(q, 12, "random") is q and thin_target(q, 4, None) is q
    with pytest.raises(ValueError, match=re.escape("thin_targets='nearest'; allowed: None | random | fps")):
        thin_target(q, 4, "nearest")
