"""The physics wrapper: symmetries, scene-sized features, rigid bodies, stability, extreme inputs."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from intphys.dynamics.inference import rollout
from intphys.dynamics.rigid import rigid_projection
from intphys.shared.training import NonFiniteError

from .conftest import small_simulator

WIDE = [[-10.0, -10.0, -10.0], [10.0, 10.0, 10.0]]


def scene(n=40, m=25, T=8, seed=0):
    """Free points in a 0.2 m blob above a plate that moves along x. Shapes (T, m, 3)."""
    g = torch.Generator().manual_seed(seed)
    pts = torch.rand(n, 3, generator=g) * 0.2 + torch.tensor([0.0, 0.0, 0.3])
    plate = torch.rand(m, 3, generator=g) * torch.tensor([0.3, 0.3, 0.0]) + torch.tensor([-0.05, -0.05, 0.28])
    move = torch.linspace(0, 0.04, T)[:, None, None] * torch.tensor([1.0, 0.0, 0.0])
    return pts, torch.ones(n, dtype=torch.long), plate[None] + move


@pytest.mark.parametrize("network", [{}, {"global_context": True}, {"coarse_steps": 2, "coarse_cell": 0.07}],
                         ids=["local", "global_context", "cells"])
def test_translation_equivariance(network):
    sim = small_simulator(bounds=WIDE, **network).eval()
    pts, cls, shapes = scene()
    pred = rollout(sim, pts, cls, [shapes], horizon=5)
    shift = torch.tensor([0.31, -0.27, 0.12])
    pred_shifted = rollout(sim, pts + shift, cls, [shapes + shift], horizon=5)
    torch.testing.assert_close(pred_shifted, pred + shift, rtol=0, atol=2e-5)
    assert (pred - pts).abs().max() > 1e-4   # the test is not vacuous: points do move


@pytest.mark.parametrize("network", [{}, {"global_context": True}, {"coarse_steps": 2, "coarse_cell": 0.07}],
                         ids=["local", "global_context", "cells"])
def test_permutation_invariance(network):
    sim = small_simulator(bounds=WIDE, **network).eval()
    pts, cls, shapes = scene()
    perm = torch.randperm(len(pts))
    pred = rollout(sim, pts, cls, [shapes], horizon=4)
    pred_p = rollout(sim, pts[perm], cls[perm], [shapes], horizon=4)
    torch.testing.assert_close(pred_p, pred[:, perm], rtol=0, atol=2e-5)


@pytest.mark.parametrize("materials,types,rigid", [(("fluid",), 2, False), (("fluid", "rigid"), 3, True),
                                                   (("granular",), 2, False)])
def test_features_sized_from_the_scene(materials, types, rigid):
    sim = small_simulator(materials=materials, n_history=4)
    assert sim.n_types == types
    assert sim.node_in == 3 * 4 + types and sim.edge_in == 4 + 2 * types
    assert (sim.rigid_type is not None) == rigid
    assert sim.network.node_encoder[0].in_features == sim.node_in


def test_global_context_couples_the_points_of_a_sample_and_never_two_samples():
    """Two samples packed in one batch: with the context, a point far from every other point
    and shape (no edges) still moves with its sample, and the other sample's points change
    nothing; without it, the isolated point only falls under its own velocity."""
    pts, _, shapes = scene(n=20)
    far = torch.tensor([[3.0, 3.0, 3.0]])                       # out of every radius
    steps = torch.cat([shapes[:1]] * 2 + [shapes[:4]])           # n_s = 3 past frames + 3 steps
    def run(sim, samples):
        pos = torch.cat([p for p in samples])
        batch = torch.cat([torch.full((len(p),), b) for b, p in enumerate(samples)])
        state = sim.init_state(pos, torch.zeros(len(pos), dtype=torch.long), batch)
        shape = torch.cat([steps] * len(samples), dim=1)
        shape_batch = torch.arange(len(samples)).repeat_interleave(steps.shape[1])
        with torch.no_grad():
            return sim.rollout(state, shape, shape_batch, len(samples), horizon=3)[-1]
    for context in (False, True):
        sim = small_simulator(bounds=WIDE, global_context=context).eval()
        alone = run(sim, [far, pts])[0]
        crowd = run(sim, [torch.cat([far, pts]), pts])[0]          # the same point, now in a sample with pts
        if context:
            assert (alone - crowd).abs().max() > 1e-5              # its sample reached it without an edge
        else:
            torch.testing.assert_close(alone, crowd, rtol=0, atol=1e-6)
        other = run(sim, [torch.cat([far, pts]), pts * 1.1])[0]    # change only the other sample
        torch.testing.assert_close(other, crowd, rtol=0, atol=1e-6)



def test_cell_level_reaches_matter_beyond_the_radius_through_linked_cells_only():
    """Two points 0.3 m apart (radius 0.1 m: no edge; cells 0.2 m, linked within 0.4 m):
    with the cell level the first point's step depends on the second's velocity, without it
    not; 1 m apart the cells are not linked and it never does."""
    def first_point_step(sim, gap, speed):
        pos = torch.tensor([[0.0, 0.0, 0.5], [gap, 0.0, 0.5]])
        hist = torch.zeros(2, 3, 3)
        hist[1, :, 0] = speed
        state = sim.init_state(pos, torch.zeros(2, dtype=torch.long), torch.zeros(2, dtype=torch.long), hist)
        no_shapes = torch.zeros(4, 0, 3)
        with torch.no_grad():
            return sim.step(state, no_shapes, torch.zeros(0, dtype=torch.long), 1).pos[0]
    for steps in (0, 2):
        sim = small_simulator(bounds=WIDE, coarse_steps=steps).eval()
        near = first_point_step(sim, 0.3, 0.0) - first_point_step(sim, 0.3, 0.02)
        far = first_point_step(sim, 1.0, 0.0) - first_point_step(sim, 1.0, 0.02)
        assert (near.abs().max() > 1e-6) == (steps > 0), steps
        assert far.abs().max() == 0, steps

@pytest.mark.parametrize("network", [{}, {"global_context": True}, {"coarse_steps": 2, "coarse_cell": 0.07}],
                         ids=["local", "global_context", "cells"])
def test_gradients_reach_every_parameter_through_a_rollout(network):
    sim = small_simulator(bounds=WIDE, **network)
    pts, _, shapes = scene(T=6)
    state = sim.init_state(pts, torch.zeros(len(pts), dtype=torch.long), torch.zeros(len(pts), dtype=torch.long))
    seq = shapes[:6]
    preds = sim.rollout(state, torch.cat([seq[:1]] * 2 + [seq[:5]]), torch.zeros(seq.shape[1], dtype=torch.long),
                        1, horizon=4)
    sum(p.square().sum() for p in preds).backward()
    for name, p in sim.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all() and p.grad.abs().sum() > 0, name


def test_rigid_projection_keeps_bodies_rigid():
    g = torch.Generator().manual_seed(0)
    pos = torch.rand(20, 3, generator=g)
    body = torch.tensor([0] * 8 + [1] * 12)
    disp = torch.randn(20, 3, generator=g) * 0.01
    new = pos + rigid_projection(pos, disp, body)
    for b in (0, 1):
        m = body == b
        torch.testing.assert_close(torch.cdist(new[m], new[m]), torch.cdist(pos[m], pos[m]), rtol=0, atol=1e-5)
    # A pure translation passes through unchanged.
    t = torch.tensor([0.01, -0.02, 0.005]).expand(20, 3)
    torch.testing.assert_close(rigid_projection(pos, t, body), t, rtol=0, atol=1e-6)
    # One point, and coincident points, stay finite.
    assert torch.isfinite(rigid_projection(torch.zeros(3, 3), disp[:3], torch.zeros(3, dtype=torch.long))).all()


def test_rigid_material_moves_as_bodies_in_a_rollout():
    sim = small_simulator(materials=("fluid", "rigid"), bounds=WIDE).eval()
    pts, _, shapes = scene(n=30)
    cube = torch.rand(8, 3) * 0.04 + torch.tensor([0.05, 0.05, 0.35])
    cls = torch.tensor([1] * 30 + [2] * 8)   # classes: background, fluid, cube, container
    pred = rollout(sim, torch.cat([pts, cube]), cls, [shapes], horizon=4)
    torch.testing.assert_close(torch.cdist(pred[-1, 30:], pred[-1, 30:]), torch.cdist(cube, cube), rtol=0, atol=1e-4)


def test_long_rollout_stays_finite_and_inside_bounds():
    bounds = [[-0.5, -0.5, 0.0], [0.5, 0.5, 0.8]]
    sim = small_simulator(bounds=bounds).eval()
    pts, cls, _ = scene(n=30)
    T = 300
    t = torch.arange(T + 1, dtype=torch.float32)[:, None, None]
    plate = torch.rand(20, 3) * 0.2 + torch.tensor([0.0, 0.0, 0.25])
    shapes = plate[None] + 0.3 * torch.sin(t / 7) * torch.tensor([1.0, 0.0, 0.0])   # fast back-and-forth
    pred, info = rollout(sim, pts, cls, [shapes], horizon=T, return_info=True)
    b = torch.tensor(bounds)
    assert pred.shape == (T, 30, 3) and torch.isfinite(pred).all()
    assert (pred >= b[0]).all() and (pred <= b[1]).all()
    assert info.n_clamped >= 0


def test_extreme_inputs_give_finite_results_or_clear_errors():
    sim = small_simulator().eval()
    pts, cls, shapes = scene(n=10)
    # A single point.
    assert torch.isfinite(rollout(sim, pts[:1], cls[:1], [shapes], horizon=3)).all()
    # An empty cloud.
    assert rollout(sim, torch.zeros(0, 3), torch.zeros(0, dtype=torch.long), [shapes], horizon=3).shape == (3, 0, 3)
    # All points at one spot.
    same = torch.full((10, 3), 0.3)
    assert torch.isfinite(rollout(sim, same, cls, [shapes], horizon=3)).all()
    # Far outside the training range: finite, clamped into the bounds and reported.
    far, info = rollout(sim, pts + 1000.0, cls, [shapes + 1000.0], horizon=3, return_info=True)
    assert torch.isfinite(far).all() and (far <= sim.bounds[1]).all() and info.n_clamped >= 10
    # A clamped point carries no velocity out of its jump: the next step moves it by one
    # acceleration at most, not back across the scene.
    assert (far[1] - far[0]).abs().max() <= sim.feature_clip * sim.acc_scale + 1e-6
    # Huge shape velocities: inputs are clipped, the result stays finite and bounded.
    wild = shapes.clone()
    wild[1::2] += 1e6
    out = rollout(sim, pts, cls, [wild], horizon=6)
    assert torch.isfinite(out).all() and (out.abs() <= 1.0 + 1e-6).all()
    # No shapes at all.
    assert torch.isfinite(rollout(sim, pts, cls, [], horizon=2)).all()
    # Clear errors.
    bad = pts.clone()
    bad[3, 1] = float("nan")
    with pytest.raises(NonFiniteError, match="initial points"):
        rollout(sim, bad, cls, [shapes], horizon=2)
    with pytest.raises(ValueError, match="not free materials"):
        rollout(sim, pts, torch.full((10,), 2), [shapes], horizon=2)   # class 2 is the container
    with pytest.raises(ValueError, match="frames"):
        rollout(sim, pts, cls, [shapes[:2]], horizon=5)


def test_bf16_inference_stays_close_to_float32():
    sim = small_simulator(bounds=WIDE).eval()
    pts, cls, shapes = scene()
    ref = rollout(sim, pts, cls, [shapes], horizon=4)
    fast = rollout(sim, pts, cls, [shapes], horizon=4, bf16=True)
    moved = (ref - pts).abs().max()
    assert torch.isfinite(fast).all() and (fast - ref).abs().max() < 0.05 * moved + 1e-5
    assert not sim.bf16   # the switch is restored


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_rollout_on_cuda_matches_cpu():
    sim = small_simulator(bounds=WIDE).eval()
    pts, cls, shapes = scene()
    ref = rollout(sim, pts, cls, [shapes], horizon=3)
    out = rollout(sim.cuda(), pts, cls, [shapes], horizon=3)
    torch.testing.assert_close(out, ref, rtol=0, atol=1e-4)


def test_inertia_is_built_in_and_the_network_adds_an_acceleration():
    """x_{t+1} = x_t + v_t + acc_scale * a: with the network's output zeroed a point keeps
    its velocity; with a constant output it accelerates by acc_scale * a each step."""
    sim = small_simulator().eval()
    decoder_out = sim.network.decoder[-1]
    pts, cls, shapes = scene(n=10)
    still = shapes[:1].expand_as(shapes).clone()      # shapes at rest: no momentum passed in
    v = torch.tensor([0.003, 0.0, -0.002])
    hist = v.expand(len(pts), sim.n_history, 3).clone()
    with torch.no_grad():
        decoder_out.weight.zero_()
        decoder_out.bias.zero_()
        pred = rollout(sim, pts, cls, [still], horizon=3, init_history=hist)
        np.testing.assert_allclose((pred[2] - pts).numpy(), (3 * v).expand(len(pts), 3).numpy(), atol=1e-6)
        decoder_out.bias.copy_(torch.tensor([0.0, 0.0, -1.0]))
        pred = rollout(sim, pts, cls, [still], horizon=2)   # from rest: falls 1, then 1 + 2 acc units
        drop = float(sim.acc_scale)
        np.testing.assert_allclose((pts[:, 2] - pred[1][:, 2]).numpy(), 3 * drop, rtol=1e-5)


def test_a_first_order_integrator_moves_a_point_by_the_output_alone():
    """x_{t+1} = x_t + vel_scale * a: a moving point with a zero output stops at once, and
    a constant output moves it the same distance every step, whatever its history."""
    sim = small_simulator(integrator="first_order").eval()
    decoder_out = sim.network.decoder[-1]
    pts, cls, shapes = scene(n=10)
    still = shapes[:1].expand_as(shapes).clone()
    hist = torch.tensor([0.003, 0.0, -0.002]).expand(len(pts), sim.n_history, 3).clone()
    with torch.no_grad():
        decoder_out.weight.zero_()
        decoder_out.bias.zero_()
        pred = rollout(sim, pts, cls, [still], horizon=3, init_history=hist)
        np.testing.assert_allclose(pred.numpy(), pts.expand(3, -1, -1).numpy(), atol=1e-7)
        decoder_out.bias.copy_(torch.tensor([0.5, 0.0, 0.0]))
        pred = rollout(sim, pts, cls, [still], horizon=3, init_history=hist)
        step = 0.5 * float(sim.vel_scale)
        np.testing.assert_allclose((pred[:, :, 0] - pts[:, 0]).numpy(),
                                   np.arange(1, 4)[:, None] * step * np.ones((1, len(pts))), rtol=1e-5)
        np.testing.assert_allclose(pred[:, :, 1:].numpy(), pts[:, 1:].expand(3, -1, -1).numpy(), atol=1e-7)
    assert sim.config["integrator"] == "first_order"            # rebuilt from a checkpoint as trained


def test_the_integrator_is_a_known_one_and_first_order_has_no_gravity_prior():
    with pytest.raises(ValueError, match="integrator='euler'; allowed: second_order, first_order"):
        small_simulator(integrator="euler")
    with pytest.raises(ValueError, match="gravity prior"):
        small_simulator(integrator="first_order", gravity=[0.0, 0.0, -1.0])


def test_random_walk_noise_keeps_positions_and_velocities_consistent():
    from intphys.dynamics.module import random_walk_noise

    torch.manual_seed(0)
    pos, hist = torch.zeros(20000, 3), torch.zeros(20000, 4, 3)
    p, h = random_walk_noise(pos, hist, std=0.01)
    assert float(h[:, -1].std()) == pytest.approx(0.01, rel=0.05)           # newest velocity: std
    assert float(h[:, 0].std()) == pytest.approx(0.01 / 2, rel=0.05)         # first increment: std / sqrt(n_s)
    torch.testing.assert_close(p, h.sum(1))                                  # positions follow the velocities


def test_without_shape_velocities_only_the_shapes_motion_is_hidden():
    """The no-momentum ablation zeroes the shapes' velocities, not their edges: a moving
    and a static plate at the same position then give the same prediction, while with
    momentum passing they differ."""
    pts, cls, moving = scene()
    moving = moving[:2]                                   # frames 0 and 1: one step from frame 0
    static = moving[:1].expand_as(moving).clone()        # the plate resting where the moving one starts
    on, off = small_simulator(bounds=WIDE).eval(), small_simulator(bounds=WIDE).eval()
    off.shape_velocities = False
    assert on.config["shape_velocities"] and not off.shape_velocities
    torch.testing.assert_close(rollout(off, pts, cls, [moving], horizon=1), rollout(off, pts, cls, [static], horizon=1))
    assert (rollout(on, pts, cls, [moving], horizon=1) - rollout(on, pts, cls, [static], horizon=1)).abs().max() > 1e-5


def test_shape_pose_next_gives_edges_from_where_the_shape_moves_to():
    """A plate far out of reach at frame 0 that moves next to the points by frame 1: with
    ``shape_pose=current`` the first step does not see it (the same prediction as a plate
    resting far away), with ``next`` it does; the pose is kept in the config."""
    pts, cls, _ = scene()
    plate = torch.rand(25, 3, generator=torch.Generator().manual_seed(1)) * torch.tensor([0.3, 0.3, 0.0])
    far = plate + torch.tensor([-2.0, 0.0, 0.28])                 # 2 m away: 20 radii
    near = plate + torch.tensor([-0.05, -0.05, 0.28])            # just below the points
    arriving, resting = torch.stack([far, near]), torch.stack([far, far])
    current = small_simulator(bounds=WIDE).eval()
    ahead = small_simulator(bounds=WIDE, shape_pose="next").eval()
    assert ahead.config["shape_pose"] == "next" and current.config["shape_pose"] == "current"
    torch.testing.assert_close(rollout(current, pts, cls, [arriving], horizon=1),
                               rollout(current, pts, cls, [resting], horizon=1))
    assert (rollout(ahead, pts, cls, [arriving], horizon=1)
            - rollout(ahead, pts, cls, [resting], horizon=1)).abs().max() > 1e-5
    with pytest.raises(ValueError, match="shape_pose='previous'; allowed: current, next"):
        small_simulator(shape_pose="previous")


def test_boundary_features_are_the_clipped_distances_to_the_walls():
    """GNS's boundary feature: per wall, distance / radius clipped at 1; the node input
    grows by 6, a checkpoint's config rebuilds it, and a rollout runs with it."""
    from intphys.dynamics.physics import ParticleSimulator

    plain = small_simulator()
    torch.manual_seed(0)
    sim = ParticleSimulator.from_config({**plain.config, "boundary_features": True})
    assert sim.node_in == plain.node_in + 6 and sim.network.node_encoder[0].in_features == sim.node_in
    lo, hi = sim.bounds
    pos = torch.stack([lo + torch.tensor([0.05, 0.5, 0.0]), (lo + hi) / 2])    # radius 0.1: half a radius off x-min
    x = sim.node_features(torch.zeros(2, 3, 3), torch.zeros(2, dtype=torch.long), pos)
    walls = x[:, -6:]
    torch.testing.assert_close(walls[0, :3], torch.tensor([0.5, 1.0, 0.0]))    # x-min 0.5 radius, z on the floor
    assert (walls[1] == 1.0).all()                                            # far from every wall
    assert ParticleSimulator.from_config(plain.config).node_in == plain.node_in   # old configs: no feature
    with pytest.raises(ValueError, match="positions"):
        sim.node_features(torch.zeros(2, 3, 3), torch.zeros(2, dtype=torch.long))
    pts, cls, shapes = scene()
    assert torch.isfinite(rollout(sim.eval(), pts, cls, [shapes], horizon=3)).all()


def test_a_longer_shape_reach_lets_a_point_feel_a_plate_it_could_not_before():
    """shape_radius: a point 0.25 m above the plate (radius 0.1) gets no message from it by
    default and moves differently once the plate's edges reach it; the checkpoint's
    config rebuilds the reach; free-free edges keep the radius."""
    from intphys.dynamics.physics import ParticleSimulator

    plain = small_simulator().eval()
    far = ParticleSimulator.from_config({**plain.config, "shape_radius": 0.3}).eval()
    far.load_state_dict(plain.state_dict())
    assert far.shape_radius == 0.3 and ParticleSimulator.from_config(far.config).shape_radius == 0.3
    assert ParticleSimulator.from_config(plain.config).shape_radius is None
    _, _, shapes = scene()
    pts, cls = torch.tensor([[0.1, 0.1, 0.53]]), torch.ones(1, dtype=torch.long)   # 0.25 m above the plate
    with torch.no_grad():
        alone = rollout(plain, pts, cls, [shapes], horizon=1)
        felt = rollout(far, pts, cls, [shapes], horizon=1)
        no_plate = rollout(plain, pts, cls, [shapes[:, :0]], horizon=1)
    torch.testing.assert_close(alone, no_plate)              # out of reach: as if there were no plate
    assert (felt - alone).abs().max() > 1e-6


def test_straight_through_bounds_let_a_loss_reach_a_point_that_fell_through_the_table():
    """A point falling 3 cm a step from 1 cm above the table: the clamp stops it at z = 0
    either way; only the straight-through clamp lets a loss on its height (its target
    rests 2 cm up) reach the network, and in the direction that makes it fall less."""
    bounds = [[-1.0, -1.0, 0.0], [1.0, 1.0, 1.0]]
    pts = torch.tensor([[0.0, 0.0, 0.01]])
    far_plate = torch.tensor([[[0.9, 0.9, 0.5]]]).expand(4, 1, 3)     # out of reach: no edges
    falling = torch.tensor([0.0, 0.0, -3.0]).expand(1, 3, 3)          # vel_scale 0.01: 3 cm a step down
    preds, grads = {}, {}
    for mode in ("none", "straight_through"):
        sim = small_simulator(bounds=bounds, bounds_gradient=mode)
        state = sim.init_state(pts, torch.zeros(1, dtype=torch.long), torch.zeros(1, dtype=torch.long), falling)
        (pred,) = sim.rollout(state, far_plate, torch.zeros(1, dtype=torch.long), 1, horizon=1)
        (pred[0, 2] - 0.02).square().backward()
        preds[mode], grads[mode] = pred.detach(), sim.network.decoder[-1].bias.grad[2].item()
    torch.testing.assert_close(preds["none"], preds["straight_through"], rtol=0, atol=0)
    assert preds["none"][0, 2].item() == 0.0
    assert grads["none"] == 0.0
    assert grads["straight_through"] < 0.0         # raising the output (less fall) lowers the loss


def test_bounds_gradient_must_be_a_known_mode():
    with pytest.raises(ValueError, match="bounds_gradient='soft'; allowed: none, straight_through"):
        small_simulator(bounds_gradient="soft")
