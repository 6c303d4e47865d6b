"""The training probe scores rollouts as the evaluation does, copy-last reference included."""

from __future__ import annotations

import numpy as np
import pytest

from intphys.dynamics.data import load_episode_clouds
from intphys.dynamics.probe import RolloutProbe
from intphys.evaluate.motion import score_motion, summarise_motion
from intphys.evaluate.rollouts import free_classes
from intphys.shared.dataset import DatasetIndex
from intphys.shared.episode import read_episode


def test_probe_copy_last_reference_is_the_evaluation_s_copy_last(pour):
    index = DatasetIndex.from_config(pour)
    paths = index.episode_paths("val") or index.episode_paths("test")
    episodes = [load_episode_clouds(p, None, index.classes, index.materials, index.shapes, 0.01, "particles", 40, 0)
                for p in paths]
    free = free_classes(index.classes, index.materials)
    probe = RolloutProbe(episodes, paths, list(free))
    scores = []
    for ep, path in zip(episodes, paths):
        sim = read_episode(path, images=False)
        start, kind = ep.frames[0]
        cls = np.full(len(start), next(iter(free)))
        pred = np.repeat(start[None], sim.n_frames - 1, axis=0)   # copy-last
        scores.append(score_motion(pred, cls, start, sim.positions, sim.class_id, free))
    late = summarise_motion(scores)["late_chamfer"]
    assert len(late) == 1 and probe.copy_last_late_chamfer > 0
    assert probe.copy_last_late_chamfer == pytest.approx(next(iter(late.values())), rel=1e-5)


def write_curve(path, late, motion=None, copy_last=0.1):
    import csv

    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["epoch", "step", "train_time_s", "motion_ratio", "late_chamfer", "val_loss", "copy_last_late_chamfer"])
        for e, x in enumerate(late):
            w.writerow([e, 10 * e, 1.0 * e, (motion or [0.5] * len(late))[e], x, 0.01, copy_last])


def test_the_validation_score_is_the_mean_of_the_curve_s_last_epochs(tmp_path):
    from intphys.dynamics.probe import CURVE_TAIL_EPOCHS, curve_tail

    late = [0.9] * 5 + [0.01 * (i + 1) for i in range(CURVE_TAIL_EPOCHS)]     # early epochs left out
    write_curve(tmp_path / "curve.csv", late, motion=[0.0] * 5 + [1.0] * CURVE_TAIL_EPOCHS)
    v = curve_tail(tmp_path / "curve.csv")
    assert v["epochs"] == CURVE_TAIL_EPOCHS and v["late_chamfer"] == pytest.approx(0.055)
    assert v["motion_ratio"] == pytest.approx(1.0) and v["copy_last_late_chamfer"] == pytest.approx(0.1)
    write_curve(tmp_path / "short.csv", [0.02, 0.04])                          # fewer epochs: all of them
    assert curve_tail(tmp_path / "short.csv")["epochs"] == 2
    write_curve(tmp_path / "nan.csv", [0.02, float("nan")])                      # a diverged epoch shows
    assert np.isnan(curve_tail(tmp_path / "nan.csv")["late_chamfer"])
    assert curve_tail(tmp_path / "missing.csv") is None
    (tmp_path / "empty.csv").write_text("epoch,late_chamfer\n")
    assert curve_tail(tmp_path / "empty.csv") is None
