"""scripts/inferred_pour.py: the inferred clouds' share of the liquid in FluidPour's target
against the simulator's, on a hand-placed episode (values worked out by hand)."""

import numpy as np
import pytest
from handmade import make_episode, still_pose

from intphys.shared.episode import Episode
from scripts.inferred_pour import PourSeries, pour_series, region_counts, summarise

POUR = ["background", "fluid", "source_container", "target_container"]
IN, OUT = [0.0, 0.0, 0.05], [0.0, 0.0, 0.30]      # inside the target's inner box / above it


def episode() -> Episode:
    """Target inner box 0.2 x 0.2 x 0.1 m centred at z = 0.07 (as test_quantities'); four
    fluid particles: none inside at frame 0, two at frame 1, all four at frame 2."""
    sim = np.array([[OUT] * 4, [IN, IN, OUT, OUT], [IN] * 4])
    return make_episode(sim, np.ones(4), POUR, {"target_container": still_pose([0, 0, 0.07], 3)},
                        params={"target": [1.0, 1.0, 0.5]}, unit_m=0.2)


def test_pour_series_counts_only_fluid_points_and_marks_empty_clouds():
    clouds = [(np.array([IN, OUT, IN]), np.array([1, 1, 3])),   # the target's own point (class 3) is not liquid
              (np.zeros((0, 3)), np.zeros(0, int)),              # no fluid read out
              (np.array([IN, IN, IN, OUT]), np.array([1, 1, 1, 1]))]
    s = pour_series(episode(), clouds, stride=1)
    assert s.frames.tolist() == [0, 1, 2] and s.counts.tolist() == [2, 0, 4]
    assert s.inferred[0] == pytest.approx(0.5) and np.isnan(s.inferred[1]) and s.inferred[2] == pytest.approx(0.75)
    assert s.simulated.tolist() == pytest.approx([0.0, 0.5, 1.0])
    assert pour_series(episode(), clouds, stride=2).frames.tolist() == [0, 2]


def test_summary_of_the_last_frames_and_the_share_before_the_pour():
    a = PourSeries(np.array([0, 4]), np.array([0.1, 0.6]), np.array([0.0, 0.8]), np.array([5, 9]))
    b = PourSeries(np.array([0, 4]), np.array([0.3, 0.5]), np.array([0.0, 0.4]), np.array([5, 9]))
    s = summarise({"a": a, "b": b})
    assert (s["last_inferred_min"], s["last_inferred_max"]) == (0.5, 0.6)
    assert (s["last_simulated_min"], s["last_simulated_max"]) == (0.4, 0.8)
    assert s["last_mean_abs_difference"] == pytest.approx(0.5 * (0.2 + 0.1))
    assert s["inferred_share_before_pour"] == pytest.approx(0.2)     # frame 0 of both: (0.1 + 0.3) / 2
    assert np.isnan(s["last_correlation"])                           # two episodes are too few


def test_region_counts_split_right_and_wrong_points_by_container():
    """Source inner box 0.1 x 0.1 x 0.2 m at (0.5, 0, 0.5), target as above. Frame 0: two
    particles in the source, 5 cm apart; inferred one point on the first, one 2 cm beside
    it (right, within 3.5 cm) and one false point inside the empty target. The second
    particle has no inferred point within 3.5 cm (5 and 5.4 cm)."""
    src = [0.5, 0.0, 0.5]
    sim = np.array([[src, [0.5, 0.0, 0.45]]])
    ep = make_episode(sim, np.ones(2), POUR, {"target_container": still_pose([0, 0, 0.07], 1),
                                              "source_container": still_pose(src, 1)},
                      params={"target": [1.0, 1.0, 0.5], "source": [0.5, 0.5, 1.0]}, unit_m=0.2)
    clouds = [(np.array([src, [0.52, 0.0, 0.5], IN]), np.array([1, 1, 1]))]
    c = region_counts(ep, clouds, stride=1, radius=0.035)
    assert c["source"].tolist() == [2, 2, 2, 1]
    assert c["target"].tolist() == [1, 0, 0, 0]
    assert c["elsewhere"].tolist() == [0, 0, 0, 0]
    assert region_counts(ep, clouds, stride=1, radius=0.01)["source"].tolist() == [2, 1, 2, 1]
