"""Evaluation pieces on hand-made cases: per-material scoring, rollouts, aggregation,
report and figures."""

import json

import numpy as np
import pytest
import torch

from intphys.baselines import copy_last
from intphys.eval import plots
from intphys.eval.report import write_csv, write_report
from intphys.eval.rollouts import fps_indices, free_classes, hold_last, run_rollout, score_step
from intphys.eval.stage import aggregate


def test_free_classes_only_the_scene_materials():
    assert free_classes(["background", "fluid", "cube", "container"], ["fluid", "rigid"]) == {1: "fluid", 2: "rigid"}
    assert free_classes(["background", "granular", "pusher"], ["granular"]) == {1: "granular"}


def test_score_step_known_values_per_material():
    # fluid: prediction shifted by 0.1 along x from the truth -> Chamfer 0.1, EMD 0.1
    truth = np.array([[0, 0, 0], [1, 0, 0], [5, 5, 5]], np.float32)
    truth_cls = np.array([1, 1, 2], np.uint8)
    pred = np.array([[0.1, 0, 0], [1.1, 0, 0], [5, 5, 5]], np.float32)
    out = score_step(pred, truth_cls, truth, truth_cls, {1: "fluid", 2: "rigid"}, emd_points=8)
    assert out["fluid"] == pytest.approx((0.1, 0.1), abs=1e-6)
    assert out["rigid"] == pytest.approx((0.0, 0.0), abs=1e-6)
    # a material missing from the prediction is nan, not a crash
    assert np.isnan(score_step(pred[:2], truth_cls[:2], truth, truth_cls, {1: "fluid", 2: "rigid"}, 8)["rigid"][0])


def test_fps_indices_edge_cases():
    p = np.random.default_rng(0).random((50, 3)).astype(np.float32)
    assert len(fps_indices(p, 10)) == 10 and len(set(fps_indices(p, 10).tolist())) == 10
    assert len(fps_indices(p, 80)) == 50 and len(fps_indices(p[:3], 2)) == 2
    assert len(fps_indices(p, 1)) == 1 and len(fps_indices(p, 0)) == 0


def test_copy_last_rollout_scores_the_true_motion():
    # Truth moves +0.01 m per frame; copy-last errs by 0.01 k at step k.
    T, N = 6, 20
    base = np.random.default_rng(1).random((N, 3)).astype(np.float32) * 0.01
    truth = np.stack([base + [0.01 * t, 0, 0] for t in range(T)]).astype(np.float32)
    cls = np.ones(N, np.uint8)
    bounds = np.array([[-1, -1, -1], [1, 1, 1]], float)
    fn = lambda m, p, c, s, h: copy_last.rollout(None, p, c, s, h)  # noqa: E731
    r = run_rollout(fn, None, truth[0], cls, {}, truth, cls, T - 1, {1: "fluid"}, 32, bounds)
    assert r.finite and r.clamped == 0 and len(r.chamfer["fluid"]) == T - 1
    assert r.chamfer["fluid"][-1] > r.chamfer["fluid"][0] > 0
    agg = aggregate([r, r])
    assert agg["episodes"] == 2 and agg["chamfer_mean"] == pytest.approx(r.chamfer["fluid"].mean())
    assert len(agg["chamfer_per_step"]) == T - 1


def test_non_finite_or_escaping_prediction_is_flagged():
    bounds = np.array([[-1, -1, -1], [1, 1, 1]], float)
    truth = np.zeros((3, 4, 3), np.float32)
    cls = np.ones(4, np.uint8)
    nan = lambda m, p, c, s, h: torch.full((h, len(p), 3), float("nan"))  # noqa: E731
    far = lambda m, p, c, s, h: torch.full((h, len(p), 3), 5.0)  # noqa: E731
    assert not run_rollout(nan, None, truth[0], cls, {}, truth, cls, 2, {1: "fluid"}, 4, bounds).finite
    r = run_rollout(far, None, truth[0], cls, {}, truth, cls, 2, {1: "fluid"}, 4, bounds)
    assert r.finite and r.clamped > 0


def test_hold_last_extends_shapes():
    pts = {"pusher": np.arange(12, dtype=np.float32).reshape(2, 2, 3)}
    out = hold_last(pts, 5)["pusher"]
    assert out.shape == (5, 2, 3) and (out[4] == pts["pusher"][1]).all()


def test_report_csv_and_figures(tmp_path):
    m = {"scenario": "granular_push", "scale": "tiny", "materials": ["granular"],
         "methods": {"learned": {"test": {"episodes": 1, "chamfer_mean": 0.01, "emd_mean": 0.02,
                                          "chamfer": {"granular": 0.01}, "emd": {"granular": 0.02},
                                          "chamfer_per_step": [0.01, 0.012], "emd_per_step": [0.02, 0.03],
                                          "time_per_step_s": 0.004, "time_per_rollout_s": 0.008}},
                     "copy_last": {"test": {"episodes": 1, "chamfer_mean": 0.02, "emd_mean": 0.03,
                                            "chamfer": {"granular": 0.02}, "emd": {"granular": 0.03},
                                            "chamfer_per_step": [0.02, 0.02], "emd_per_step": [0.03, 0.03],
                                            "time_per_step_s": 1e-5, "time_per_rollout_s": 2e-5}}},
         "perception_chamfer": {"test": {"granular": 0.005}},
         "timings": {"perception_train_s": 10.0, "points_per_frame_s": 0.1, "dynamics_train_s": 5.0,
                     "dynamics_per_step_s": 0.004, "dynamics_per_rollout_s": 0.008, "engine_per_frame_s": 0.3,
                     "engine": "genesis", "speedup_vs_engine": 75.0},
         "stability": [{"case": "long_horizon", "episodes": 1, "finite": True, "bounded": True, "chamfer": 0.02,
                        "note": "x"}],
         "beats_copy_last": {"test": True}}
    curve = plots.error_curves({"learned": np.array([0.01, 0.012])}, "chamfer", "t", tmp_path / "c.png")
    rt = plots.error_vs_runtime([{"label": "learned", "time_s": 0.004, "error": 0.01}], "t", tmp_path / "r.png", 0.3)
    K = np.array([[50, 0, 32], [0, 50, 32], [0, 0, 1]], float)
    E = np.eye(4)
    E[2, 3] = 2.0
    gif = plots.rollout_gif(np.zeros((3, 5, 3)), np.zeros((3, 5, 3)), K, E, tmp_path / "g.gif", size=64)
    assert curve.ndim == 3 and rt.ndim == 3 and gif.shape == (3, 64, 128, 3)
    assert (gif[0, :, :64] != 255).any() and (gif[0, :, 64:] != 255).any()  # points drawn on both sides
    figs = {"c": (tmp_path / "c.png", curve)}
    report = write_report(tmp_path / "report.md", m, figs).read_text()
    assert "| learned | test | 1 | 0.0100 |" in report and "75.0x" in report and "![c](c.png)" in report
    rows = (write_csv(tmp_path / "m.csv", m)).read_text().splitlines()
    assert rows[0].startswith("scenario,method") and any("perception,test,granular,chamfer" in r for r in rows)
    json.dumps(m)  # the metrics stay JSON-serialisable
