"""Scene quantities on hand-placed clouds (values worked out by hand), the registry and
the scenario configs that name them."""

from pathlib import Path

import numpy as np
import pytest
from handmade import make_episode, still_pose
from omegaconf import OmegaConf, open_dict

from intphys.evaluate.quantities import (
    QUANTITIES,
    cube_bodies,
    cube_position_error,
    fluid_in_container,
    inside_box,
    poured_fraction,
    push_directions,
    push_displacement,
    resolve,
    summarise_quantity,
)
from intphys.shared.dataset import generation_key
from intphys.shared.episode import Episode

POUR = ["background", "fluid", "source_container", "target_container"]
SHAKE = ["background", "fluid", "cube", "container"]
PUSH = ["background", "granular", "pusher"]
SCENARIOS = Path(__file__).resolve().parents[2] / "conf" / "scenario"


def pour_episode(frames: np.ndarray) -> Episode:
    """Target 1 x 1 x 0.5 paper units at 0.2 m/unit: inner box 0.2 x 0.2 x 0.1 m; wall
    0.02 m, so (scenes.py) the pose (inner centre) is at z = 0.02 + 0.05 and the inner
    floor and rim at z = 0.02 and 0.12."""
    T = len(frames)
    return make_episode(frames, np.ones(frames.shape[1]), POUR, {"target_container": still_pose([0, 0, 0.07], T)},
                        params={"target": [1.0, 1.0, 0.5]}, unit_m=0.2)


def test_poured_fraction_three_of_four_inside():
    inside = [[0, 0, 0.05], [0.05, 0.05, 0.11], [-0.09, 0, 0.03]]
    pred = np.array([inside + [[0, 0, 0.15]]])                     # the fourth is above the rim
    sim = np.array([inside[:2] + [[0.11, 0, 0.05], [0, 0, 0.01]]])  # in the +x wall; in the floor
    ep = pour_episode(np.concatenate([sim, sim]))
    s = poured_fraction(ep, pred[0], pred, np.ones(4, np.uint8))
    assert s.pred == pytest.approx([0.75]) and s.sim == pytest.approx([0.5]) and s.error == pytest.approx([0.25])
    assert s.valid.all() and s.skipped == 0


def test_inside_box_follows_the_pose_rotation():
    tilted = np.array([0, 0, 0, np.cos(np.pi / 4), 0, np.sin(np.pi / 4), 0])   # 90 deg about y
    pts = np.array([[0.25, 0, 0], [0, 0, 0.25], [0.05, 0.09, 0.09]])
    # Inner 0.2 x 0.2 x 0.6 tilted onto its side: 0.6 long along world x, 0.2 along z.
    assert inside_box(pts, tilted, np.array([0.2, 0.2, 0.6])).tolist() == [True, False, True]
    # At 45 deg the long axis points along (1, 0, 1): (0.2, 0, 0.2) lies on it, (0.2, 0, -0.2) across it.
    half_tilt = np.array([0, 0, 0, np.cos(np.pi / 8), 0, np.sin(np.pi / 8), 0])
    assert inside_box(np.array([[0.2, 0, 0.2], [0.2, 0, -0.2]]), half_tilt,
                      np.array([0.2, 0.2, 0.6])).tolist() == [True, False]


def test_fluid_in_the_moving_container():
    T = 3
    pose = still_pose([0, 0, 0.05], T)
    pose[:, 0] = [0, 0.2, 0.4]                       # the container leaves the liquid behind
    liquid = np.zeros((T, 2, 3))
    liquid[:, :, 2] = 0.05
    ep = make_episode(liquid, [1, 1], SHAKE, {"container": pose}, sim={"container_inner_m": [0.3, 0.3, 0.1]})
    pred = liquid[1:] + pose[1:, None, :3] * [1, 0, 0]   # the predicted liquid goes with it
    s = fluid_in_container(ep, liquid[0], pred, np.ones(2, np.uint8))
    assert s.pred.tolist() == [1.0, 1.0] and s.sim.tolist() == [0.0, 0.0]


def two_cubes(T: int, drift: float) -> np.ndarray:
    """(T, 16, 3): cube A (8 particles, x around 0) moving ``drift`` per frame along x,
    then cube B (x around 0.1) still: the generator's layout, cube after cube."""
    grid = np.stack(np.meshgrid(*[[-0.005, 0.005]] * 3, indexing="ij"), -1).reshape(-1, 3)
    return np.stack([np.concatenate([grid + [drift * t, 0, 0], grid + [0.1, 0, 0]]) for t in range(T)])


def test_cube_position_error_two_cubes():
    T = 4
    sim = two_cubes(T, 0.01)
    ep = make_episode(sim, np.full(16, 2), SHAKE, params={"cubes": 2})
    order = np.random.default_rng(0).permutation(16)           # a rollout's own point order
    start = sim[0, order]
    still = np.repeat(start[None], T - 1, axis=0)
    s = cube_position_error(ep, start, still, np.full(16, 2, np.uint8))
    # Cube A is off by 0.01 k at step k (frame k), cube B by 0: mean 0.005 k.
    assert s.pred is None and s.error == pytest.approx([0.005, 0.010, 0.015]) and s.skipped == 0
    followed = sim[1:][:, order]
    assert cube_position_error(ep, start, followed, np.full(16, 2, np.uint8)).error == pytest.approx([0, 0, 0],
                                                                                                   abs=1e-7)
    only_a = order[order < 8]                                 # the prediction lost cube B
    s = cube_position_error(ep, sim[0, only_a], still[:, np.isin(order, only_a)], np.full(8, 2, np.uint8))
    assert s.error == pytest.approx([0.01, 0.02, 0.03]) and s.skipped == 3   # 3 steps without cube B
    with pytest.raises(ValueError, match="equal cubes"):
        cube_bodies(16, 3)


def test_push_displacement_along_the_push():
    T = 4
    step = np.array([0.01, 0.005, 0.0])
    grains = np.stack([np.eye(3) * 0.01 + t * step for t in range(T)])
    actions = np.tile([0.0, 0.0, 2.0, 0.0], (T, 1))               # pushes along +x (length 2: unit 1)
    ep = make_episode(grains, [1, 1, 1], PUSH, actions=actions)
    cls = np.ones(3, np.uint8)
    still = push_displacement(ep, grains[0], np.repeat(grains[:1], T - 1, 0), cls)
    assert still.sim == pytest.approx([0.01, 0.02, 0.03]) and still.pred == pytest.approx([0, 0, 0])
    assert push_displacement(ep, grains[0], grains[1:], cls).error == pytest.approx([0, 0, 0], abs=1e-8)
    actions[2] = [0.5, 0.5, 0.5, 0.5]                               # no push at frame 2: adds nothing
    assert push_directions(actions).tolist() == [[1, 0], [1, 0], [0, 0], [1, 0]]
    ep = make_episode(grains, [1, 1, 1], PUSH, actions=actions)
    assert push_displacement(ep, grains[0], grains[1:], cls).sim == pytest.approx([0.01, 0.01, 0.02])
    with pytest.raises(ValueError, match="start x"):
        push_directions(np.zeros((3, 2)))


def test_a_missing_attribute_or_class_is_a_clear_error():
    ep = make_episode(np.zeros((2, 1, 3)), [1], POUR)
    with pytest.raises(ValueError, match="params"):
        poured_fraction(ep, np.zeros((1, 3)), np.zeros((1, 1, 3)), np.ones(1, np.uint8))
    with pytest.raises(ValueError, match="class 'granular'"):
        push_displacement(ep, np.zeros((1, 3)), np.zeros((1, 1, 3)), np.ones(1, np.uint8))
    with pytest.raises(ValueError, match="frames"):
        push_displacement(ep, np.zeros((1, 3)), np.zeros((2, 1, 3)), np.ones(1, np.uint8))


def test_summary_last_frame_error_averaged_over_episodes():
    inside, out = [0, 0, 0.05], [0, 0, 0.5]
    a = pour_episode(np.array([[inside, out]] * 3))        # simulator: 1/2 inside at every frame
    b = pour_episode(np.array([[inside, inside]] * 2))     # shorter episode: all inside
    cls = np.ones(2, np.uint8)
    sa = poured_fraction(a, a.positions[0], np.array([[inside, inside]] * 2), cls)    # 1.0 vs 0.5
    sb = poured_fraction(b, b.positions[0], np.array([[inside, out]]), cls)            # 0.5 vs 1.0
    q = summarise_quantity([sa, sb], "fraction")
    assert q["episodes"] == 2 and q["last_abs_error"] == pytest.approx(0.5)
    assert q["pred_last"] == pytest.approx(0.75) and q["sim_last"] == pytest.approx(0.75)
    assert q["pred_per_step"] == pytest.approx([0.75, 1.0]) and q["abs_error_per_step"] == pytest.approx([0.5, 0.5])
    empty = summarise_quantity([], "m")
    assert empty["episodes"] == 0 and empty["last_abs_error"] is None


def test_registry_and_every_scenario_names_known_quantities():
    with pytest.raises(ValueError, match="allowed: poured_fraction"):
        resolve(["poured_fraction", "splash"])
    named = {}
    for path in sorted(SCENARIOS.glob("*.yaml")):
        sc = OmegaConf.load(path)
        named[sc.name] = list(resolve(list(sc.quantities)))
    assert named == {"fluid_cube_shake": ["cube_position_error", "fluid_in_container"],
                     "fluid_pour": ["poured_fraction"], "granular_push": ["push_displacement"]}
    assert set(QUANTITIES) == {q for qs in named.values() for q in qs}


def test_the_quantities_key_does_not_change_the_dataset(make_cfg):
    cfg = make_cfg(["scenario=granular_push"])
    key = generation_key(cfg)
    with open_dict(cfg):
        cfg.scenario.quantities = []
    assert generation_key(cfg) == key
