"""Radius graphs against brute force; caps, batches, empty inputs; components; thinning."""

from __future__ import annotations

import numpy as np
import torch

from intphys.dynamics.graph import build_coarse_graph, build_graph, connected_components, radius_neighbours, squared_distances
from intphys.shared.pointsets import voxel_subsample


def brute_pairs(a, b, r, exclude_self):
    out = set()
    for i in range(len(a)):
        for j in range(len(b)):
            if exclude_self and i == j:
                continue
            if torch.dist(a[i], b[j]) <= r:
                out.add((i, j))
    return out


def test_radius_neighbours_matches_brute_force():
    g = torch.Generator().manual_seed(0)
    a, b = torch.rand(40, 3, generator=g), torch.rand(30, 3, generator=g)
    r, s = radius_neighbours(a, b, 0.3, max_neighbours=100)
    assert set(zip(r.tolist(), s.tolist())) == brute_pairs(a, b, 0.3, False)
    r, s = radius_neighbours(a, a, 0.3, max_neighbours=100, exclude_self=True)
    assert set(zip(r.tolist(), s.tolist())) == brute_pairs(a, a, 0.3, True)


def test_cap_keeps_the_nearest_neighbours():
    a = torch.rand(50, 3) * 0.1   # everyone within the radius of everyone
    r, s = radius_neighbours(a, a, 1.0, max_neighbours=5, exclude_self=True)
    counts = torch.bincount(r, minlength=50)
    assert (counts == 5).all()
    assert not (r == s).any()
    d = torch.cdist(a, a)
    d.fill_diagonal_(float("inf"))
    kth = d.topk(5, dim=1, largest=False).values[:, -1]
    assert (d[r, s] <= kth[r] + 1e-7).all()


def test_two_sender_kinds_are_capped_separately():
    g = torch.Generator().manual_seed(1)
    a = torch.rand(30, 3, generator=g) * 0.1
    shape = torch.rand(20, 3, generator=g) * 0.1
    r, s = radius_neighbours(a, torch.cat([a, shape]), 1.0, max_neighbours=4, exclude_self=True, split_at=30)
    free_counts = torch.bincount(r[s < 30], minlength=30)
    shape_counts = torch.bincount(r[s >= 30], minlength=30)
    assert (free_counts == 4).all() and (shape_counts == 4).all()
    assert not (r == s).any()
    d = torch.cdist(a, shape)
    kth = d.topk(4, dim=1, largest=False).values[:, -1]
    sh = s >= 30
    assert (d[r[sh], s[sh] - 30] <= kth[r[sh]] + 1e-7).all()


def test_shape_senders_reach_as_far_as_their_own_radius():
    """split_radius sets the second kind's reach alone: brute force for each kind, and a
    liquid point 30 cm above a floor sees it with a 0.4 m shape reach, not with 0.08 m."""
    g = torch.Generator().manual_seed(2)
    a, shape = torch.rand(25, 3, generator=g), torch.rand(15, 3, generator=g)
    r, s = radius_neighbours(a, torch.cat([a, shape]), 0.2, max_neighbours=100, exclude_self=True, split_at=25,
                             split_radius=0.5)
    pairs = set(zip(r.tolist(), s.tolist()))
    assert {(i, j) for i, j in pairs if j < 25} == brute_pairs(a, a, 0.2, True)
    assert {(i, j - 25) for i, j in pairs if j >= 25} == brute_pairs(a, shape, 0.5, False)
    liquid = torch.tensor([[0.0, 0.0, 0.34]])
    floor = torch.stack(torch.meshgrid(torch.linspace(-0.1, 0.1, 5), torch.linspace(-0.1, 0.1, 5),
                                       torch.tensor([0.04]), indexing="ij"), -1).reshape(-1, 3)
    one = torch.zeros(1, dtype=torch.long)
    near = build_graph(liquid, one, floor, torch.zeros(25, dtype=torch.long), 0.08, 32, 1)
    far = build_graph(liquid, one, floor, torch.zeros(25, dtype=torch.long), 0.08, 32, 1, shape_radius=0.4)
    assert near.n_edges == 0 and far.n_edges == 25 and (far.send >= 1).all()


def test_squared_distances_match_cdist_far_from_the_origin():
    g = torch.Generator().manual_seed(2)
    a, b = torch.rand(50, 3, generator=g), torch.rand(40, 3, generator=g)
    for shift in (0.0, 1000.0):
        a_s, b_s = a + shift, b + shift          # float32 inputs, as a scene far away has them
        ref = torch.cdist(a_s.double(), b_s.double()).square()
        d2 = squared_distances(a_s, b_s)
        assert (d2 >= 0).all()
        torch.testing.assert_close(d2.double(), ref, atol=1e-6, rtol=1e-4)


def test_edges_are_sorted_by_receiver():
    g = torch.Generator().manual_seed(3)
    free, shape = torch.rand(60, 3, generator=g) * 0.3, torch.rand(15, 3, generator=g) * 0.3
    fb = torch.tensor([0] * 35 + [1] * 25)
    sb = torch.tensor([0] * 5 + [1] * 10)
    graph = build_graph(free, fb, shape, sb, 0.15, 8, 2)
    assert graph.n_edges > 0 and (graph.recv[1:] >= graph.recv[:-1]).all()


def test_empty_and_single_point():
    e = torch.zeros(0, 3)
    one = torch.zeros(1, 3)
    assert radius_neighbours(e, one, 1.0, 4)[0].numel() == 0
    assert radius_neighbours(one, e, 1.0, 4)[0].numel() == 0
    assert radius_neighbours(one, one, 1.0, 4, exclude_self=True)[0].numel() == 0
    g = build_graph(e, torch.zeros(0, dtype=torch.long), one, torch.zeros(1, dtype=torch.long), 1.0, 4, 1)
    assert g.n_edges == 0 and g.avg_neighbours() == 0.0


def test_all_points_at_one_spot():
    a = torch.zeros(10, 3)
    r, s = radius_neighbours(a, a, 0.1, max_neighbours=4, exclude_self=True)
    assert len(r) == 40 and not (r == s).any()


def test_build_graph_never_links_samples_and_orders_nodes():
    free = torch.rand(20, 3) * 0.1
    fb = torch.tensor([0] * 12 + [1] * 8)
    shape = torch.rand(6, 3) * 0.1
    sb = torch.tensor([0] * 2 + [1] * 4)
    g = build_graph(free, fb, shape, sb, 1.0, 50, 2)
    node_batch = torch.cat([fb, sb])
    assert (node_batch[g.recv] == node_batch[g.send]).all()
    assert (g.recv < 20).all()                                    # only free points receive
    assert ((g.send >= 20) & (g.send < 26)).sum() == 12 * 2 + 8 * 4   # every shape point reaches its sample
    assert g.n_edges == 12 * 11 + 8 * 7 + 12 * 2 + 8 * 4


def test_connected_components_split_bodies_and_samples():
    a = torch.tensor([[0.0, 0, 0], [0.05, 0, 0], [1.0, 0, 0], [1.05, 0, 0], [0.0, 0, 0]])
    batch = torch.tensor([0, 0, 0, 0, 1])
    labels = connected_components(a, batch, 0.1)
    assert labels[0] == labels[1] and labels[2] == labels[3]
    assert len({labels[0].item(), labels[2].item(), labels[4].item()}) == 3


def test_voxel_subsample_is_deterministic_and_shift_invariant():
    pts = np.random.default_rng(0).uniform(0, 1, (500, 3))
    idx = voxel_subsample(pts, 0.25)
    assert len(idx) <= 64 and (np.diff(idx) > 0).all()
    np.testing.assert_array_equal(voxel_subsample(pts + np.array([0.3, -7.1, 2.0]), 0.25), idx)
    cells = np.floor((pts[idx] - pts.min(0)) / 0.25)
    assert len(np.unique(cells, axis=0)) == len(idx)


def test_coarse_graph_pools_points_into_cells_at_their_centroids_and_links_neighbouring_cells():
    """Hand-placed, cell 0.1 m, reach 0.2 m: sample 0 has cells (0,0,0) (two points),
    (1,0,0) and (4,0,0) (one each), sample 1 one cell 0.04 m from sample 0's second. Only
    sample 0's first two cells (centroids 0.131 m apart) are linked: the third is 0.27 m
    from the second, and cells of different samples never are."""
    pos = torch.tensor([[0.01, 0.01, 0.01], [0.03, 0.01, 0.01], [0.15, 0.02, 0.0], [0.42, 0.0, 0.0],
                        [0.11, 0.01, 0.01]])
    batch = torch.tensor([0, 0, 0, 0, 1])
    cg = build_coarse_graph(pos, batch, 2, cell=0.1, reach=0.2)
    assert cg.n_clusters == 4 and cg.batch.tolist() == [0, 0, 0, 1]
    assert cg.cluster.tolist() == [0, 0, 1, 2, 3]
    torch.testing.assert_close(cg.centre[0], (pos[0] + pos[1]) / 2)
    torch.testing.assert_close(cg.centre[1:], pos[[2, 3, 4]])
    assert list(zip(cg.recv.tolist(), cg.send.tolist())) == [(0, 1), (1, 0)]
    rel = (cg.centre[0] - cg.centre[1]) / 0.1
    torch.testing.assert_close(cg.edge_features()[0], torch.cat([rel, rel.norm()[None]]))


def test_coarse_graph_cells_follow_a_shifted_scene_and_handle_no_points():
    g = torch.Generator().manual_seed(3)
    pos = torch.rand(60, 3, generator=g) * 0.3
    batch = (torch.arange(60) >= 35).long()
    cg = build_coarse_graph(pos, batch, 2, cell=0.07, reach=0.14)
    moved = build_coarse_graph(pos + torch.tensor([0.513, -1.27, 0.031]), batch, 2, cell=0.07, reach=0.14)
    assert torch.equal(cg.cluster, moved.cluster) and torch.equal(cg.recv, moved.recv)
    assert torch.equal(cg.send, moved.send) and 1 < cg.n_clusters < 60
    assert (cg.batch[cg.recv] == cg.batch[cg.send]).all() and bool((cg.recv != cg.send).all())
    empty = build_coarse_graph(pos[:0], batch[:0], 2, cell=0.07, reach=0.14)
    assert empty.n_clusters == 0 and empty.edge_features().shape == (0, 4)
