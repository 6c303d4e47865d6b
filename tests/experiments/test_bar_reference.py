"""experiments/bar_reference.py: the references a late-Chamfer bar is read against, on
hand-made motions whose answers are known."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from experiments.bar_reference import REFERENCES, best_affine, episode_references, markdown, split_table

FREE = {1: "granular"}


def sheet(n: int = 64, seed: int = 0) -> np.ndarray:
    """A flat sheet of n grains, 10 cm square, 1 cm thick (metres)."""
    rng = np.random.default_rng(seed)
    return rng.uniform([-0.05, -0.05, 0.0], [0.05, 0.05, 0.01], size=(n, 3))


def episode(frames: list[np.ndarray]) -> SimpleNamespace:
    """The two fields the references read: positions (T, P, 3) and class_id (P,)."""
    return SimpleNamespace(positions=np.stack(frames), class_id=np.ones(len(frames[0]), np.uint8))


def test_best_affine_recovers_an_affine_map_and_only_that():
    start = sheet()
    A = np.array([[1.3, 0.1, 0.0], [0.0, 0.8, 0.0], [0.0, 0.0, 1.0]])
    target = start @ A.T + [0.02, -0.01, 0.0]
    assert np.allclose(best_affine(start, target), target)
    bent = target.copy()
    bent[:, 2] += 10 * start[:, 0] ** 2                     # a bend is not affine
    assert np.abs(best_affine(start, bent) - bent).max() > 1e-3


def test_a_translated_sheet_is_matched_by_the_translated_reference():
    start = sheet()
    v = np.array([0.03, 0.0, 0.0])
    frames = [start + k * v for k in range(4)]              # 3 steps, the last third is step 2
    refs = episode_references(episode(frames), np.arange(len(start)), FREE)["granular"]
    assert refs["translated"]["particle"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)
    assert refs["translated"]["late"] == pytest.approx([0.0], abs=1e-12)
    assert refs["affine"]["late"] == pytest.approx([0.0], abs=1e-9)
    assert refs["copy_last"]["particle"] == pytest.approx([0.03, 0.06, 0.09])
    assert len(refs["copy_last"]["late"]) == 1 and refs["copy_last"]["late"][0] > 0.01


def test_a_spreading_sheet_needs_the_affine_reference():
    """The sheet spreads to twice its width about a fixed centre: its centroid does not
    move, so translating is copy-last, while the affine map is exact."""
    start = sheet()
    centre = start.mean(0)
    frames = [centre + (start - centre) * [1 + 0.5 * k, 1 + 0.5 * k, 1.0] for k in range(4)]
    refs = episode_references(episode(frames), np.arange(len(start)), FREE)["granular"]
    assert refs["translated"]["particle"] == pytest.approx(refs["copy_last"]["particle"])
    assert refs["affine"]["particle"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)
    assert refs["copy_last"]["late"][0] > 0.005


def test_the_subset_is_scored_against_all_particles_of_its_material():
    """The subset reference is the subset's true positions; against every particle of
    the material, thinned to the subset's size, it is not zero when the subset is sparse."""
    full = sheet(256)
    frames = [full, full + [0.01, 0, 0], full + [0.02, 0, 0]]
    refs = episode_references(episode(frames), np.arange(0, 256, 8), FREE)["granular"]
    assert refs["subset"]["particle"] == pytest.approx([0.0, 0.0])
    assert refs["subset"]["late"][0] > 0.0


def test_split_table_pools_steps_and_markdown_gives_ratios_to_copy_last():
    a = {"granular": {r: {"late": [0.02], "particle": [0.05]} for r in REFERENCES}}
    b = {"granular": {r: {"late": [0.04, 0.06], "particle": [0.07]} for r in REFERENCES}}
    a["granular"]["translated"]["late"] = [0.01]
    table = split_table([a, b])
    assert table["granular"]["copy_last"] == pytest.approx((0.04, 0.06))
    assert table["granular"]["translated"][0] == pytest.approx((0.01 + 0.04 + 0.06) / 3)
    text = markdown({"test": table})
    assert "| test | granular | 0.0400 (1.00 x) / 0.0600 m | 0.0367 (0.92 x) / 0.0600 m |" in text
