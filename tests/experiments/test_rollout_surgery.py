"""experiments/rollout_surgery.py: rollouts cut at one step, against hand-computed
trajectories of a model that keeps every point's velocity."""

from __future__ import annotations

import numpy as np
import pytest
from persistence import persistence_checkpoint, persistence_model

from experiments.rollout_surgery import (PHASES, VARIANTS, late_scores, main, moving_shares, one_step_by_distance,
                                        run, surgery, switch_step)


def moving_episode(T=7, speed=0.01):
    """Three points at constant speed along x from frame 0 on; a plate that lifts in step 3."""
    base = np.array([[0.0, 0.0, 0.0], [0.0, 0.03, 0.0], [0.02, 0.0, 0.0]], np.float32)
    points = np.stack([base + [speed * t, 0, 0] for t in range(T)]).astype(np.float32)
    heights = np.array([0, 0, 0, 0, 0.1, 0.1, 0.1][:T], np.float32)
    plate = np.stack([np.array([[-0.2, 0.0, 0.0], [-0.2, 0.02, 0.0]]) + [0, 0, h] for h in heights]).astype(np.float32)
    return points, plate


def test_the_switch_is_the_shapes_largest_rise():
    _, plate = moving_episode()
    assert switch_step([plate]) == 3
    with pytest.raises(ValueError, match="no shape rises"):
        switch_step([plate[:3]])


def test_cut_rollouts_of_a_model_that_keeps_each_velocity():
    model = persistence_model(["background", "granular", "pusher"], ["granular"])
    points, plate = moving_episode()
    v = points[1] - points[0]
    k, steps = 3, len(points) - 1
    out = surgery(model, points, np.ones(3, np.int64), [plate], k)
    assert set(out) == set(VARIANTS) and all(t.shape == (steps, 3, 3) for t in out.values())
    # From rest the model never moves: the free rollout is copy-last, and so is holding it.
    np.testing.assert_allclose(out["free"], out["copy-last"], atol=1e-6)
    np.testing.assert_allclose(out["hold"], out["copy-last"], atol=1e-6)
    # The simulator's step gives each point its velocity, which it then keeps.
    expect = np.stack([points[0] + v * max(0, j - k) for j in range(1, steps + 1)])
    np.testing.assert_allclose(out["simulator step"], expect, atol=1e-6)
    # From the truth with its history the model continues the constant motion exactly.
    np.testing.assert_allclose(out["truth"], points[1:], atol=1e-6)
    np.testing.assert_allclose(out["truth held"][k:], np.repeat(points[k + 1:k + 2], steps - k, 0), atol=1e-7)
    scores = late_scores(out, points)
    assert scores["truth"] == pytest.approx(0.0, abs=1e-7)
    assert scores["copy-last"] == pytest.approx(scores["free"]) and scores["truth held"] > 0
    shares = moving_shares(out["truth"], points, k, threshold=0.005)
    np.testing.assert_array_equal(shares, np.ones((steps - k - 1, 2)))     # both move 1 cm a step
    np.testing.assert_array_equal(moving_shares(out["truth held"], points, k, 0.005)[:, 1], 0.0)
    # One step from the truth keeps each point's true velocity: 1 cm, as the simulator's,
    # except from frame 0, where the history is at rest. The points sit 20-22 cm from the
    # plate (the last bin); steps 0-2, 3, 4-5 by phase.
    by_distance = one_step_by_distance(model, points, np.ones(3, np.int64), [plate], k)
    assert sorted(by_distance) == sorted((phase, 3) for phase in PHASES)
    assert [len(by_distance[(phase, 3)]) for phase in PHASES] == [3, 1, 2]
    np.testing.assert_allclose(by_distance[(PHASES[0], 3)], [(0.0, 0.01, 1.0)] + [(0.01, 0.01, 1.0)] * 2, atol=1e-6)
    for phase in PHASES[1:]:
        rows = by_distance[(phase, 3)]
        np.testing.assert_allclose(rows, [(0.01, 0.01, 1.0)] * len(rows), atol=1e-6)
    with pytest.raises(ValueError, match="switch step 6; allowed: 0 .. 5"):
        surgery(model, points, np.ones(3, np.int64), [plate], 6)


def test_the_tables_from_a_checkpoint_and_its_dataset(pour, capsys):
    ckpt = persistence_checkpoint(pour, "persistence")
    scores, shares, by_distance = run(ckpt, split="train", episodes=2, at=2)
    assert set(scores) == set(VARIANTS) and all(np.isfinite(list(scores.values())))
    assert scores["free"] == pytest.approx(scores["copy-last"], rel=1e-6)   # at rest, no change of motion
    assert scores["truth held"] < scores["copy-last"]                        # the poured liquid has moved
    assert list(shares) == list(range(1, len(shares) + 1)) and shares
    assert {phase for phase, _ in by_distance} == set(PHASES)
    assert all(abs(sum(share for (p, _), (_, _, share) in by_distance.items() if p == phase) - 1) < 1e-6
               for phase in PHASES)                                          # the bins hold every particle
    main([str(ckpt), "--split", "train", "--episodes", "1", "--at", "2"])
    out = capsys.readouterr().out
    assert "| truth held |" in out and "| step after the switch |" in out and "| the switch | " in out
