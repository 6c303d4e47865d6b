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
