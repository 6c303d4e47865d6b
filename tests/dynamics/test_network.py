"""The generic graph network: exact speed-up switches, permutation symmetry, gradients."""

from __future__ import annotations

import itertools

import pytest
import torch

from intphys.dynamics.network import EncodePropagateDecode


def random_graph(V=30, E=120, seed=0):
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(V, 7, generator=g), torch.randn(E, 5, generator=g),
            torch.randint(0, V, (E,), generator=g), torch.randint(0, V, (E,), generator=g))


@pytest.mark.parametrize("split,cache", list(itertools.product([True, False], repeat=2)))
def test_speedups_compute_the_same_function(split, cache):
    torch.manual_seed(0)
    ref = EncodePropagateDecode(7, 5, 3, hidden=24, steps=3)
    other = EncodePropagateDecode(7, 5, 3, hidden=24, steps=3, split_edge_linear=split, cache_edge_encoding=cache)
    other.load_state_dict(ref.state_dict())
    x_v, x_e, r, s = random_graph()
    torch.testing.assert_close(other(x_v, x_e, r, s), ref(x_v, x_e, r, s), rtol=1e-5, atol=1e-5)


def test_permuting_nodes_and_edges_permutes_the_output():
    torch.manual_seed(1)
    net = EncodePropagateDecode(7, 5, 3, hidden=24, steps=2)
    x_v, x_e, r, s = random_graph()
    out = net(x_v, x_e, r, s)
    p = torch.randperm(len(x_v))
    inv = torch.empty_like(p)
    inv[p] = torch.arange(len(p))
    q = torch.randperm(len(x_e))
    out_p = net(x_v[p], x_e[q], inv[r[q]], inv[s[q]])
    torch.testing.assert_close(out_p, out[p], rtol=1e-5, atol=1e-5)


def test_gradients_reach_every_parameter():
    torch.manual_seed(2)
    net = EncodePropagateDecode(7, 5, 3, hidden=16, steps=2)
    x_v, x_e, r, s = random_graph()
    net(x_v, x_e, r, s).square().sum().backward()
    for name, p in net.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_decodes_only_the_first_nodes_and_handles_no_edges():
    net = EncodePropagateDecode(7, 5, 3, hidden=16, steps=2)
    x_v, x_e, r, s = random_graph()
    assert net(x_v, x_e, r, s, n_out=4).shape == (4, 3)
    empty = torch.zeros(0, dtype=torch.long)
    out = net(x_v, torch.zeros(0, 5), empty, empty)
    assert out.shape == (30, 3) and torch.isfinite(out).all()
