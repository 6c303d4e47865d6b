"""experiments/pusher_response.py: one model step from observed motion and from rest,
binned by the distance to the shapes, against hand-computed displacements."""

from __future__ import annotations

import numpy as np
import pytest

from persistence import persistence_checkpoint, persistence_model

from experiments.pusher_response import bin_name, main, one_step_errors, one_step_table, response, step_response


def test_a_cloud_at_constant_speed_moves_with_observed_history_and_not_from_rest():
    model = persistence_model(["background", "granular", "pusher"], ["granular"])
    T, speed = 6, 0.01                                              # 1 cm per model step along x
    near = np.array([[0.0, 0.0, 0.0], [0.0, 0.01, 0.0]])           # 1 cm from the plate
    far = np.array([[0.0, 0.1, 0.0]])                               # 10 cm from it
    base = np.concatenate([near, far]).astype(np.float32)
    points = np.stack([base + [speed * t, 0, 0] for t in range(T)]).astype(np.float32)
    plate = np.stack([np.array([[-0.01, 0.0, 0.0], [-0.01, 0.01, 0.0]]) + [speed * t, 0, 0]
                      for t in range(T)]).astype(np.float32)
    out = step_response(model, points, np.ones(3, np.int64), [plate], k=3)
    assert set(out) == {bin_name(0.0, 0.02), bin_name(0.08, np.inf)}
    for rows in out.values():
        (observed, zero, simulator), = rows
        assert observed == pytest.approx(0.01, abs=1e-6)
        assert zero == pytest.approx(0.0, abs=1e-6)
        assert simulator == pytest.approx(0.01, abs=1e-6)


def test_the_table_from_a_checkpoint_and_its_dataset(pour, tmp_path, capsys):
    ckpt = persistence_checkpoint(pour, "persistence")
    table = response(ckpt, split="train", episodes=2, min_motion=0.0)
    assert table, "the analytic pour moves: some step must be measured"
    for observed, zero, simulator in table.values():
        assert zero == pytest.approx(0.0, abs=1e-6)                 # at rest and no change of motion: no motion
        assert np.isfinite([observed, simulator]).all()
    main([str(ckpt), "--episodes", "1", "--min-motion", "0"])
    assert "| distance to the shapes | history: observed (mm)" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="no step of the train split moves more than 100.0 m"):
        main([str(ckpt), "--episodes", "1", "--min-motion", "100"])


def test_persistence_is_constant_velocity_one_step_from_the_true_history():
    model = persistence_model(["background", "granular", "pusher"], ["granular"])
    T, speed = 6, 0.01
    base = np.array([[0.0, 0.0, 0.0], [0.0, 0.1, 0.0]], np.float32)
    points = np.stack([base + [speed * t, 0, 0] for t in range(T)]).astype(np.float32)
    plate = np.stack([np.array([[-0.01, 0.0, 0.0]]) + [speed * t, 0, 0] for t in range(T)]).astype(np.float32)
    errors = one_step_errors(model, points, np.ones(2, np.int64), [plate])
    assert errors.shape == (T - 1, 4)
    # Step 0 has no past: model and constant velocity stay, one step of motion off.
    np.testing.assert_allclose(errors[0, :3], speed, atol=1e-6)
    assert errors[0, 3] == pytest.approx(0.0, abs=1e-6)               # the model did not move
    np.testing.assert_allclose(errors[1:, 3], speed, atol=1e-6)       # then it moves as the cloud does
    np.testing.assert_allclose(errors[1:, :2], 0.0, atol=1e-6)      # model = constant velocity = truth
    np.testing.assert_allclose(errors[1:, 2], speed, atol=1e-6)     # rest is one step behind


def test_the_one_step_table_from_a_checkpoint(pour, capsys):
    ckpt = persistence_checkpoint(pour, "persistence1")
    table = one_step_table(ckpt, split="train", episodes=2)
    assert table.ndim == 2 and table.shape[1] == 4 and np.isfinite(table).all()
    np.testing.assert_allclose(table[1:, 0], table[1:, 1], atol=1e-5)   # persistence is constant velocity
    main([str(ckpt), "--split", "train", "--episodes", "1", "--one-step"])
    out = capsys.readouterr().out
    assert "| model step | model, from the true history (mm)" in out and "| mean |" in out
