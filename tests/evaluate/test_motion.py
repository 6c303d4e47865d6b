"""Motion scores on hand-made rollouts: motion ratio, centroid error, density-matched and
late Chamfer, the perception floor, and how empty steps are skipped and counted."""

import json

import numpy as np
import pytest
import torch

from intphys.evaluate.motion import (above_floor, particle_error, perception_floor, score_motion, summarise_floor,
                                     summarise_motion, summarise_particle_error)
from intphys.shared.pointsets import chamfer_distance, fps_indices, late_start, matched_chamfer

FREE = {1: "fluid"}
# Points 1 m apart: a shift by less than 0.5 m is each point's nearest-neighbour distance.
BASE = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], np.float32)
CLS = np.ones(len(BASE), np.uint8)


def moving(step: np.ndarray, frames: int) -> np.ndarray:
    """(frames, 4, 3): BASE translated by ``step`` per frame."""
    return np.stack([BASE + t * step for t in range(frames)]).astype(np.float32)


def test_late_start_is_the_last_third():
    assert [late_start(h) for h in (1, 2, 3, 6, 7, 48)] == [0, 1, 2, 4, 4, 32]


def test_a_cloud_moved_like_the_simulator_has_ratio_one_and_no_centroid_error():
    truth = moving(np.array([0.01, 0.02, -0.005]), 7)
    m = score_motion(truth[1:], CLS, truth[0], truth, CLS, FREE)["fluid"]
    s = summarise_motion([{"fluid": m}])
    assert s["motion_ratio"]["fluid"] == pytest.approx(1.0, abs=1e-6)
    assert s["centroid_error"]["fluid"] == pytest.approx(0.0, abs=1e-7)
    assert s["chamfer_matched"]["fluid"] == pytest.approx(0.0, abs=1e-7)
    assert s["motion_skipped_steps"]["fluid"] == 0 and len(s["chamfer_matched_per_step"]) == 6


def test_copy_last_scores_exactly_zero_and_half_way_one_half():
    step = np.array([0.01, 0.0, 0.0])
    truth = moving(step, 7)
    still = np.repeat(truth[:1], 6, axis=0)
    copy = summarise_motion([score_motion(still, CLS, truth[0], truth, CLS, FREE)])
    assert copy["motion_ratio"]["fluid"] == 0.0
    # Copy-last errs by the simulator's displacement: 0.01 k at step k, mean over k = 1..6.
    assert copy["centroid_error"]["fluid"] == pytest.approx(0.01 * 3.5, abs=1e-6)
    half = moving(step / 2, 7)[1:]
    assert summarise_motion([score_motion(half, CLS, truth[0], truth, CLS, FREE)])["motion_ratio"]["fluid"] \
        == pytest.approx(0.5, abs=1e-6)


def test_motion_ratio_sums_over_episodes_not_a_mean_of_ratios():
    slow, fast = moving(np.array([0.01, 0, 0]), 4), moving(np.array([0.02, 0, 0]), 4)
    exact = score_motion(slow[1:], CLS, slow[0], slow, CLS, FREE)                  # ratio 1 alone
    still = score_motion(np.repeat(fast[:1], 3, 0), CLS, fast[0], fast, CLS, FREE)  # ratio 0 alone
    # sum d_pred.d_sim = sum (0.01 k)^2; sum |d_sim|^2 = that + sum (0.02 k)^2 = 5x it: 1/5, not 1/2.
    assert summarise_motion([exact, still])["motion_ratio"]["fluid"] == pytest.approx(0.2, abs=1e-6)


def test_late_chamfer_uses_only_the_last_third():
    truth = np.repeat(BASE[None], 7, axis=0)
    pred = truth[1:].copy()
    pred[4:] += [0.1, 0, 0]          # steps 4 and 5 of 6 are off by 0.1 m
    s = summarise_motion([score_motion(pred, CLS, truth[0], truth, CLS, FREE)])
    assert s["late_chamfer"]["fluid"] == pytest.approx(0.1, abs=1e-6)
    assert s["chamfer_matched"]["fluid"] == pytest.approx(0.1 * 2 / 6, abs=1e-6)
    assert s["chamfer_matched_per_step"] == pytest.approx([0, 0, 0, 0, 0.1, 0.1], abs=1e-6)
    assert s["late_chamfer_mean"] == s["late_chamfer"]["fluid"]


def test_matched_chamfer_thins_the_truth_to_the_prediction_size():
    pred = np.array([[0, 0, 0], [1, 0, 0]], np.float32)
    truth = np.array([[0, 0, 0], [1, 0, 0], [0.01, 0, 0], [0.99, 0, 0]], np.float32)
    # FPS from point 0 keeps the two ends: the prediction is exact at its own density.
    assert sorted(fps_indices(truth, 2).tolist()) == [0, 1]
    assert matched_chamfer(pred, truth) == pytest.approx(0.0, abs=1e-7)
    # The plain Chamfer charges the two extra particles: 0.5 * (0 + (0 + 0 + 0.01 + 0.01) / 4).
    assert float(chamfer_distance(torch.from_numpy(pred), torch.from_numpy(truth))) == pytest.approx(0.0025)
    with pytest.raises(ValueError, match="non-empty"):
        matched_chamfer(pred[:0], truth)


def test_empty_and_non_finite_steps_are_skipped_and_counted():
    truth = moving(np.array([0.01, 0, 0]), 4)
    free = {1: "fluid", 2: "rigid"}
    pred = truth[1:].copy()
    pred[1, 0] = np.nan                               # step 1 diverged
    s = summarise_motion([score_motion(pred, CLS, truth[0], truth, CLS, free)])
    assert s["motion_skipped_steps"] == {"fluid": 1, "rigid": 3}   # no rigid points anywhere
    assert s["motion_ratio"]["rigid"] is None and s["late_chamfer"]["rigid"] is None
    assert s["motion_ratio"]["fluid"] == pytest.approx(1.0, abs=1e-6)
    assert s["chamfer_matched_per_step"][1] is None
    json.dumps(s, allow_nan=False)                    # no NaN reaches the metrics


def test_perception_floor_and_how_far_above_it():
    truth = moving(np.array([0.01, 0, 0]), 5)
    clouds = [(f + [0.05, 0, 0], CLS) for f in truth]          # every frame 0.05 m off
    clouds[2] = (np.zeros((0, 3), np.float32), np.zeros(0, np.uint8))   # nothing read out at frame 2
    f = summarise_floor([perception_floor(clouds, truth, CLS, FREE, 4)])
    assert f["chamfer_matched"]["fluid"] == pytest.approx(0.05, abs=1e-6)
    assert f["late_chamfer"]["fluid"] == pytest.approx(0.05, abs=1e-6)   # step 3 (frame 4) only
    assert f["skipped_steps"]["fluid"] == 1 and f["per_step"][1] is None
    a = above_floor({"fluid": 0.15}, f["late_chamfer"])["fluid"]
    assert a["ratio"] == pytest.approx(3.0) and a["difference_m"] == pytest.approx(0.1)
    assert above_floor({"fluid": None}, f["late_chamfer"])["fluid"] == {"ratio": None, "difference_m": None}
    with pytest.raises(ValueError, match="frames"):
        perception_floor(clouds, truth, CLS, FREE, 5)


def test_particle_error_follows_each_particle():
    """A subset predicted 3 mm off its particles (a 3-4-0 mm offset is 5 mm) scores 5 mm at
    every step; copy-last scores the particles' own displacement; a shuffled prediction
    with the same positions (the Chamfer's zero) is charged for the swap."""
    rng = np.random.default_rng(0)
    T, P = 7, 40
    start = rng.random((P, 3))
    drift = np.arange(T)[:, None, None] * np.array([0.01, 0.0, 0.0])      # 1 cm a frame along x
    truth = start[None] + drift
    subset = np.array([3, 5, 8, 13, 21, 34])
    pred = truth[1:, subset] + np.array([0.003, 0.004, 0.0])
    np.testing.assert_allclose(particle_error(pred, truth, subset, 6), 0.005, rtol=1e-9)
    copy = np.repeat(truth[:1, subset], 6, axis=0)
    np.testing.assert_allclose(particle_error(copy, truth, subset, 6), 0.01 * np.arange(1, 7), rtol=1e-9)
    swapped = truth[1:, subset][:, ::-1]
    assert (particle_error(swapped, truth, subset, 6) > 0.1).all()
    with pytest.raises(ValueError, match="6 points for a subset of 5"):
        particle_error(pred, truth, subset[:5], 6)
    with pytest.raises(ValueError, match="7 steps"):
        particle_error(pred, truth, subset, 7)


def test_particle_error_summary_means_steps_late_third_and_last_step():
    a = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])          # late third: steps 4, 5 (0-based)
    b = np.array([2.0, np.nan, 2.0])                      # a non-finite step is skipped and counted
    s = summarise_particle_error([a, b])
    assert s["mean"] == pytest.approx((21 + 4) / 8) and s["late"] == pytest.approx((5 + 6 + 2) / 3)
    assert s["last"] == pytest.approx((6 + 2) / 2) and s["skipped_steps"] == 1
    assert s["per_step"][:3] == [1.5, 2.0, 2.5] and s["per_step"][3:] == [4.0, 5.0, 6.0]


def test_a_diverged_particle_rollout_is_skipped_not_averaged():
    truth = np.zeros((3, 2, 3))
    pred = np.array([[[0.0, 0.0, 0.01], [0.0, 0.0, 0.01]], [[np.inf, 0.0, 0.0], [0.0, 0.0, 0.0]]])
    s = summarise_particle_error([particle_error(pred, truth, np.array([0, 1]), 2)])
    assert s["mean"] == pytest.approx(0.01) and s["skipped_steps"] == 1 and s["last"] is None
