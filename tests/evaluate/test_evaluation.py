"""Evaluation pieces on hand-made cases: per-material scoring, rollouts, aggregation,
report, figures, the copy-last verdict and the run summary."""

import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from handmade import make_episode
from omegaconf import OmegaConf, open_dict

from intphys.run_summary import pipeline_summary
from intphys.dynamics import copy_last
from intphys.evaluate.figures import make_figures, video_input
from intphys.evaluate.methods import active_methods, bf16_rollouts_on
from intphys.evaluate.motion import (above_floor, particle_error, perception_floor, summarise_floor,
                                     summarise_particle_error)
from intphys.evaluate.quantities import resolve
from intphys.evaluate.report import write_csv, write_report
from intphys.evaluate.rollouts import free_classes, hold_last, run_rollout, score_step
from intphys.evaluate.stage import floor_clouds, start_cloud
from intphys.evaluate.summary import aggregate, score_episode, summarise_method, summary_numbers, versus_copy_last
from intphys.shared.dataset import DatasetIndex
from intphys.shared.episode import read_episode
from intphys.shared.pointsets import fps_indices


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


@pytest.mark.parametrize("setting, native, on", [("auto", True, True), ("auto", False, False),
                                                 (True, False, True), (False, True, False)])
def test_bf16_rollouts_auto_follows_the_cpu(setting, native, on):
    ev = OmegaConf.create({"bf16_rollouts": setting})
    assert bf16_rollouts_on(ev, native) is on
    assert ("learned_bf16" in active_methods(ev, native)) is on
    assert {"learned", "copy_last"} <= set(active_methods(ev, native))


@pytest.mark.parametrize("network, bf16", [({}, True), ({"global_context": True}, False), ({"layer_norm": True}, False),
                                           ({"coarse_steps": 1}, False)],
                         ids=["kernels", "global_context", "layer_norm", "cells"])
def test_no_bf16_row_for_a_model_whose_rollouts_run_float32_only(network, bf16):
    from intphys.dynamics.network import EncodePropagateDecode

    model = SimpleNamespace(network=EncodePropagateDecode(7, 5, 3, hidden=8, **network))
    ev = OmegaConf.create({"bf16_rollouts": True})
    assert ("learned_bf16" in active_methods(ev, True, model=model)) is bf16
    assert "learned" in active_methods(ev, True, model=model)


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


def test_empty_decodes_are_counted_per_split_and_reported(tmp_path):
    # A decoding predictor (NeRF-dy's signature) that lost a class in 2 (step, class) pairs
    # of each rollout: the count reaches the aggregate and the report; copy-last has none.
    bounds = np.array([[-1, -1, -1], [1, 1, 1]], float)
    truth = np.zeros((4, 5, 3), np.float32)
    cls = np.ones(5, np.uint8)
    decoding = lambda m, p, c, s, h: (torch.zeros((h, len(p), 3)), SimpleNamespace(n_clamped=0, empty_decodes=2))  # noqa: E731
    plain = lambda m, p, c, s, h: copy_last.rollout(None, p, c, s, h)  # noqa: E731
    r = run_rollout(decoding, None, truth[0], cls, {}, truth, cls, 3, {1: "fluid"}, 4, bounds)
    base = run_rollout(plain, None, truth[0], cls, {}, truth, cls, 3, {1: "fluid"}, 4, bounds)
    assert r.empty_decodes == 2 and base.empty_decodes is None
    assert aggregate([r, r, r])["empty_decodes"] == 6
    assert "empty_decodes" not in aggregate([base])
    from intphys.evaluate.report import _rollout_error

    metrics = {"methods": {"learned": {"test": aggregate([r, r])}, "copy_last": {"test": aggregate([base])}}}
    text = "\n".join(_rollout_error(metrics))
    assert "learned: decodes with no occupied voxel" in text and "test 4." in text
    assert "copy_last: decodes" not in text


def test_hold_last_extends_shapes():
    pts = {"pusher": np.arange(12, dtype=np.float32).reshape(2, 2, 3)}
    out = hold_last(pts, 5)["pusher"]
    assert out.shape == (5, 2, 3) and (out[4] == pts["pusher"][1]).all()


def pushed_grains(T: int = 7):
    """A hand-made GranularPush episode: 12 grains moving +0.01 m/frame along x, the push
    direction; a pusher (4 surface points) moving with them."""
    grains = np.random.default_rng(2).random((12, 3)).astype(np.float32) * 0.05
    truth = np.stack([grains + [0.01 * t, 0, 0] for t in range(T)]).astype(np.float32)
    pose = np.zeros((T, 7), np.float32)
    pose[:, 0], pose[:, 3] = -0.02 + 0.01 * np.arange(T), 1.0
    ep = make_episode(truth, np.ones(12), ["background", "granular", "pusher"], {"pusher": pose},
                      actions=np.tile([0.0, 0.0, 0.1, 0.0], (T, 1)))
    ep.shapes["pusher"]["points"] = pose[:, None, :3] + np.array([[0, y, z] for y in (-0.02, 0.02) for z in (0, 0.02)])
    return ep


def test_report_csv_and_figures(tmp_path):
    ep = pushed_grains()
    T, cls, free = ep.n_frames, ep.class_id, {1: "granular"}
    bounds = np.array([[-0.1, -0.1, 0.0], [0.2, 0.1, 0.1]])
    quantities = resolve(["push_displacement"])
    exact = lambda m, p, c, s, h: torch.from_numpy(ep.positions[1:h + 1].copy())  # noqa: E731
    still = lambda m, p, c, s, h: copy_last.rollout(None, p, c, s, h)  # noqa: E731
    scores = {name: [score_episode(run_rollout(fn, None, ep.positions[0], cls, {}, ep.positions, cls, T - 1, free,
                                               8, bounds), ep, ep.positions[0], free, quantities)]
              for name, fn in (("learned", exact), ("copy_last", still))}
    clouds = [(f[::2] + np.float32(0.002), cls[::2]) for f in ep.positions]   # half the grains, 2 mm off
    floor = summarise_floor([perception_floor(clouds, ep.positions, cls, free, T - 1)])
    methods = {m: {"test": summarise_method(sc, quantities)} for m, sc in scores.items()}
    for by in methods.values():
        by["test"]["above_floor"] = above_floor(by["test"]["late_chamfer"], floor["late_chamfer"])
    every = np.arange(ep.positions.shape[1])    # the rollouts start from every grain, in order
    for name in methods:
        r = scores[name][0].rollout
        methods[name]["test"]["particle_error"] = summarise_particle_error(
            [particle_error(r.pred, ep.positions, every, T - 1)])
    verdict = versus_copy_last(methods["learned"]["test"]["chamfer_mean"], methods["copy_last"]["test"]["chamfer_mean"],
                               0.01)
    m = {"scenario": "granular_push", "scale": "tiny", "materials": ["granular"], "methods": methods,
         "perception_chamfer": {"test": {"granular": 0.005}}, "perception_floor": {"test": floor},
         "quantities": list(quantities), "tie_tolerance": 0.01, "versus_copy_last": {"test": verdict},
         "beats_copy_last": {"test": verdict == "beats copy-last"}, "rollouts_dir": "rollouts",
         "timings": {"perception_train_s": 10.0, "points_per_frame_s": 0.1, "dynamics_train_s": 5.0,
                     "dynamics_per_step_s": 0.004, "dynamics_per_rollout_s": 0.008, "engine_per_frame_s": 0.3,
                     "engine": "genesis", "speedup_vs_engine": 75.0},
         "stability": [{"case": "long_horizon", "episodes": 1, "finite": True, "bounded": True, "chamfer": 0.02,
                        "note": "x"}]}
    json.dumps(m, allow_nan=False)  # JSON-serialisable, and no NaN anywhere
    learned = methods["learned"]["test"]
    assert verdict == "beats copy-last" and learned["chamfer_mean"] == pytest.approx(0.0, abs=1e-7)
    assert learned["motion_ratio"]["granular"] == pytest.approx(1.0, abs=1e-5)
    assert methods["copy_last"]["test"]["motion_ratio"]["granular"] == 0.0
    push = methods["copy_last"]["test"]["quantities"]["push_displacement"]
    assert push["sim_last"] == pytest.approx(0.06, abs=1e-6) and push["pred_last"] == 0.0   # 6 steps of 1 cm
    assert push["last_abs_error"] == pytest.approx(0.06, abs=1e-6)
    assert floor["late_chamfer"]["granular"] > 0 and learned["above_floor"]["granular"]["ratio"] == pytest.approx(0.0,
                                                                                                          abs=1e-4)
    cfg = OmegaConf.create({"scenario": {"name": "granular_push"}, "scale": {"name": "tiny"}, "eval": {"videos": True}})
    video = {"test": video_input(scores["learned"][0].rollout, ep, free, ["pusher"], "hand_made")}
    figs = make_figures(cfg, m, video, bounds, tmp_path)
    assert set(figs) == {"chamfer_per_step", "emd_per_step", "chamfer_matched_per_step", "push_displacement_per_step",
                         "error_vs_runtime", "rollout_test"}
    assert all(path.exists() for path, _ in figs.values())
    gif = figs["rollout_test"][1]
    assert gif.ndim == 4 and len(gif) == T - 1 and (gif[0] != gif[-1]).any()   # the matter moves between frames
    report = write_report(tmp_path / "report.md", m, figs).read_text()
    assert "| learned | test | 1 | 0.0000 |" in report and "75.0x" in report and "![rollout_test](rollout_test_hand_made.gif)" in report
    assert "test: beats copy-last" in report and "| copy_last | test | granular | 0.000 |" in report
    assert "| learned | test | granular | 1.000 | 0.0000 | 0.0000 | 0.0000 | 0.00 |" in report
    assert "| copy_last | test | push_displacement | m | 0.0000 | 0.0600 | 0.0600 | 1 | 0 |" in report
    assert f"| test | granular | {floor['chamfer_matched']['granular']:.4f} |" in report
    assert "## Per-particle error (with correspondence)" in report
    assert "| learned | test | 0.0000 | 0.0000 | 0.0000 | 0 |" in report
    assert "| copy_last | test | 0.0350 | 0.0550 | 0.0600 | 0 |" in report      # 1..6 cm; late third 5, 6 cm
    rows = (write_csv(tmp_path / "m.csv", m)).read_text().splitlines()
    assert rows[0].startswith("scenario,method") and any("perception,test,granular,chamfer" in r for r in rows)
    values = {tuple(r.split(",")[1:5]): r.split(",")[5] for r in rows[1:]}
    assert float(values["learned", "test", "granular", "motion_ratio"]) == pytest.approx(1.0, abs=1e-5)
    assert float(values["copy_last", "test", "all", "push_displacement_last_abs_error"]) == pytest.approx(0.06)
    assert float(values["copy_last", "test", "all", "particle_error_last"]) == pytest.approx(0.06)
    assert float(values["perception_floor", "test", "granular", "late_chamfer"]) == floor["late_chamfer"]["granular"]


@pytest.mark.parametrize("ours,verdict", [(0.0098, "beats copy-last"), (0.00995, "ties copy-last"),
                                          (0.0100, "ties copy-last"), (0.01005, "ties copy-last"),
                                          (0.0102, "does not beat copy-last")])
def test_a_tie_with_copy_last_is_not_a_win(ours, verdict):
    assert versus_copy_last(ours, 0.0100, 0.01) == verdict


def test_the_cli_summary_says_tie_and_shows_the_motion_numbers():
    ev = {"chamfer": {"test": 0.0100, "extrapolate": 0.0090}, "copy_last_chamfer": {"test": 0.0100, "extrapolate": 0.0100},
          "versus_copy_last": {"test": "ties copy-last", "extrapolate": "beats copy-last"},
          "late_chamfer": {"test": 0.0120, "extrapolate": 0.0110}, "copy_last_late_chamfer": {"test": 0.0150},
          "floor_late_chamfer": {"test": 0.0080}, "motion_ratio": {"test": {"fluid": 0.62}, "extrapolate": {}},
          "quantity_last_error": {"test": {"poured_fraction": 0.031}}, "timings": {}, "stage_time_s": 1.0}
    cfg = OmegaConf.create({"scenario": {"name": "fluid_pour"}, "scale": {"name": "tiny"}})
    text = pipeline_summary(cfg, {"evaluate": ev})
    test_row = next(line for line in text.splitlines() if line.startswith("  test") and "copy-last" in line)
    assert test_row.endswith("ties copy-last") and "beats" not in test_row
    assert "beats copy-last" in next(line for line in text.splitlines() if line.startswith("  extrapolate"))
    assert "  test                  0.0120     0.0150            0.0080" in text
    assert "fluid 0.62" in text and "poured_fraction 0.0310" in text


def test_summary_numbers_carry_the_verdict_and_the_motion_numbers():
    split = {"episodes": 1, "chamfer_mean": 0.01, "emd_mean": 0.02, "late_chamfer_mean": 0.012,
             "motion_ratio": {"fluid": 0.5}, "quantities": {"poured_fraction": {"last_abs_error": 0.03}}}
    m = {"methods": {"learned": {"test": split}, "copy_last": {"test": {**split, "late_chamfer_mean": 0.02}}},
         "versus_copy_last": {"test": "ties copy-last"}, "beats_copy_last": {"test": False},
         "perception_floor": {"test": {"late_chamfer": {"fluid": 0.008}}}, "perception_chamfer": {},
         "timings": {}, "stability": []}
    s = summary_numbers(m)
    assert s["versus_copy_last"] == {"test": "ties copy-last"} and s["beats_copy_last"] == {"test": False}
    assert (s["late_chamfer"], s["copy_last_late_chamfer"], s["floor_late_chamfer"]) == \
        ({"test": 0.012}, {"test": 0.02}, {"test": 0.008})
    assert s["motion_ratio"] == {"test": {"fluid": 0.5}} and s["quantity_last_error"] == {"test": {"poured_fraction": 0.03}}


def test_particle_baseline_starts_from_the_training_subset(monkeypatch):
    import intphys.dynamics.data as pc

    calls = []

    def subset(class_id, classes, materials, max_particles, seed, episode):
        calls.append((class_id.tolist(), list(classes), list(materials), max_particles, seed, episode))
        return np.array([0, 2])

    # A stand-in records the call: the selection itself is the data module's (tests/dynamics/test_data.py).
    monkeypatch.setattr(pc, "particle_subset", subset, raising=False)
    ep = pushed_grains(3)
    cfg = OmegaConf.create({"seed": 7, "dynamics": {"data": {"source": "particles", "max_particles": 2}},
                            "scenario": {"materials": ["granular"]}})
    p, c = start_cloud(cfg, None, ep, {1: "granular"}, "env1_0003")
    np.testing.assert_array_equal(p, ep.positions[0][[0, 2]])
    assert c.tolist() == [1, 1]
    assert calls == [([1] * 12, ["background", "granular", "pusher"], ["granular"], 2, 7, "env1_0003")]


def test_particle_baseline_subset_matches_training(pour):
    """The evaluation's start cloud is the first frame the dynamics data module serves
    for source=particles (needs ``intphys.dynamics.data.particle_subset``)."""
    import intphys.dynamics.data as pc

    cfg = pour
    with open_dict(cfg):
        cfg.dynamics.data.source, cfg.dynamics.data.max_particles = "particles", 20
    index = DatasetIndex.from_config(cfg)
    path = index.episode_paths("test")[0]
    served = pc.load_episode_clouds(path, None, index.classes, index.materials, index.shapes, 0.01, "particles",
                                    20, int(cfg.seed))
    p, _ = start_cloud(cfg, None, read_episode(path, images=False), free_classes(index.classes, index.materials),
                       path.stem)
    assert len(p) == 20 and (p == served.frames[0][0]).all()


def test_subset_floor_is_the_baseline_subset_moved_exactly():
    """For the ground-truth-particle baseline the floor is its own particle subset at every
    frame: the sampling error alone, below copy-last's score on moving grains."""
    ep = pushed_grains(6)
    cfg = OmegaConf.create({"seed": 3, "dynamics": {"data": {"source": "particles", "max_particles": 6}},
                            "scenario": {"materials": ["granular"]}})
    clouds = floor_clouds(cfg, None, ep, "env1_0001")
    p0, _ = start_cloud(cfg, None, ep, {1: "granular"}, "env1_0001")
    assert len(clouds) == len(ep.positions) and (clouds[0][0] == p0).all()
    floor = perception_floor(clouds, ep.positions, ep.class_id, {1: "granular"}, 5)["granular"]
    still = perception_floor([(p0, clouds[0][1])] * 6, ep.positions, ep.class_id, {1: "granular"}, 5)["granular"]
    assert floor[1].all() and floor[0].mean() < still[0].mean() and floor[0][-1] < still[0][-1]
    inferred = [(np.zeros((1, 3)), np.ones(1, np.int64))] * 6
    cfg.dynamics.data.source = "inferred"
    assert floor_clouds(cfg, inferred, ep, "env1_0001") is inferred
