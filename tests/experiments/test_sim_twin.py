"""experiments/sim_twin.py: the perturbations of a twin simulation and its scores, on
hand-made episodes whose answers are known."""

from __future__ import annotations

import numpy as np
import pytest

from experiments.sim_twin import markdown, perturbed_episode, twin_scores
from intphys.generate.scenes.base import EpisodeSpec
from intphys.shared.pointsets import matched_chamfer

JOINTS = {"pusher": ("x", "y", "z", "yaw")}


def push_spec(T: int = 5) -> EpisodeSpec:
    q = np.stack([np.linspace(0, 0.1, T), np.zeros(T), np.full(T, 0.02), np.full(T, 0.3)], axis=1)
    return EpisodeSpec({"pusher": q}, {"pusher": np.gradient(q, axis=0)}, np.array([0.0, 0.0, 0.05]),
                       np.zeros((0, 3)), np.zeros((T, 4)))


def test_rerun_is_the_episode_itself():
    spec = push_spec()
    assert perturbed_episode(spec, JOINTS, "rerun", 1e-3) is spec


def test_pusher_offset_moves_only_the_translation_joints():
    spec = push_spec()
    twin = perturbed_episode(spec, JOINTS, "pusher", 1e-3)
    delta = twin.q["pusher"] - spec.q["pusher"]
    np.testing.assert_allclose(delta[:, :2], 1e-3)
    np.testing.assert_array_equal(delta[:, 2:], 0.0)          # height and yaw unchanged
    np.testing.assert_array_equal(twin.particle_centre, spec.particle_centre)
    np.testing.assert_array_equal(twin.qdot["pusher"], spec.qdot["pusher"])   # same motion, shifted
    assert spec.q["pusher"][0, 0] == 0.0                        # the original is not changed


def test_scene_offset_moves_the_matter_with_the_shapes():
    spec = push_spec()
    twin = perturbed_episode(spec, JOINTS, "scene", 1e-3)
    np.testing.assert_allclose(twin.particle_centre - spec.particle_centre, [1e-3, 1e-3, 0.0])
    np.testing.assert_allclose((twin.q["pusher"] - spec.q["pusher"])[:, :2], 1e-3)


def test_an_unknown_perturbation_is_named():
    with pytest.raises(ValueError, match="perturb='wind'.*rerun, pusher, scene"):
        perturbed_episode(push_spec(), JOINTS, "wind", 1e-3)


def moving_sheet(T: int = 7, n: int = 80) -> np.ndarray:
    """(T, n, 3): a sheet sliding 2 cm a frame and spreading."""
    rng = np.random.default_rng(0)
    start = rng.uniform([-0.05, -0.05, 0.0], [0.05, 0.05, 0.01], size=(n, 3))
    return np.stack([start * (1 + 0.05 * t) + [0.02 * t, 0.0, 0.0] for t in range(T)])


def test_an_identical_twin_scores_the_subset_floor_and_a_frozen_one_copy_last():
    stored = moving_sheet()
    subset = np.arange(0, 80, 2)
    same = twin_scores(stored, stored.copy(), subset)
    # Steps 1..6; the last third is steps 5 and 6 (late_start(6) = 4, 0-based).
    floor = np.mean([matched_chamfer(stored[k][subset], stored[k]) for k in (5, 6)])
    assert same["late"] == pytest.approx(floor)
    assert same["particle"] == 0.0 and same["start"] == 0.0
    frozen = twin_scores(stored, np.repeat(stored[:1], len(stored), axis=0), subset)
    assert frozen["late"] == pytest.approx(frozen["copy_last_late"])
    assert frozen["late"] > 5 * same["late"]


def test_a_shifted_twin_scores_between_the_two():
    stored = moving_sheet()
    subset = np.arange(80)
    twin = stored + [0.0, 0.004, 0.0]
    s = twin_scores(stored, twin, subset)
    assert s["particle"] == pytest.approx(0.004)
    assert s["start"] == pytest.approx(0.004)
    assert 0 < s["late"] < s["copy_last_late"]


def test_twins_of_different_shapes_are_refused():
    with pytest.raises(ValueError, match="same shape"):
        twin_scores(moving_sheet(), moving_sheet(n=60), np.arange(10))


def test_markdown_pools_each_twin_over_episodes():
    rows = [{"episode": f"env1_000{i}", "twin": "pusher", "start": 1e-5, "late": 0.002, "copy_last_late": 0.02,
             "particle": 0.001} for i in range(2)]
    text = markdown(rows)
    assert "| all (2) | pusher |" in text and "0.10 x of 0.0200" in text
