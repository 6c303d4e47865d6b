"""The generic graph network: the reference forward against the docstring's equations,
the inference kernels against the reference, permutation symmetry, gradients, the weight
cache, bfloat16 products."""

from __future__ import annotations

import math

import pytest
import torch

from intphys.dynamics import kernels
from intphys.dynamics.graph import CoarseGraph
from intphys.dynamics.kernels import EdgeSegments, bucket_rows, pad_rows
from intphys.dynamics.network import EncodePropagateDecode


def random_graph(V=30, E=120, seed=0):
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(V, 7, generator=g), torch.randn(E, 5, generator=g),
            torch.randint(0, V, (E,), generator=g), torch.randint(0, V, (E,), generator=g))


def propagate(P, *parts):
    """P([parts]): the paper's layer over the concatenation, as written."""
    return torch.relu(P.linear(torch.cat(parts, dim=-1)))


def reference_forward(net: EncodePropagateDecode, x_v, x_e, recv, send):
    """The module docstring's equations, written out with plain modules and loops."""
    z_v, z_e = net.node_encoder(x_v), net.edge_encoder(x_e)
    h = z_v
    for _ in range(net.steps):
        m = propagate(net.edge_propagator, z_e, h[recv], h[send])
        agg = torch.zeros_like(h)
        for e in range(len(recv)):
            agg[recv[e]] += m[e]
        h = propagate(net.node_propagator, z_v, h, agg) + h
    return net.decoder(h)


@pytest.mark.parametrize("final_relu", [True, False], ids=["relu_end", "linear_end"])
@pytest.mark.parametrize("grad", [True, False], ids=["reference", "kernels"])
def test_forward_and_kernels_compute_the_docstring_function(grad, final_relu):
    torch.manual_seed(0)
    net = EncodePropagateDecode(7, 5, 3, hidden=24, steps=3, encoder_final_relu=final_relu)
    x_v, x_e, r, s = random_graph()
    with torch.no_grad():
        ref = reference_forward(net, x_v, x_e, r, s)
    with torch.set_grad_enabled(grad):
        out = net(x_v, x_e, r, s)
    torch.testing.assert_close(out, ref, rtol=1e-5, atol=1e-5)


def test_large_graphs_take_the_padded_onednn_path_and_agree():
    torch.manual_seed(7)
    net = EncodePropagateDecode(7, 5, 3, hidden=24, steps=2)
    x_v, x_e, r, s = random_graph(V=1500, E=3000)   # above ONEDNN_MIN_ROWS: padded, fused
    with torch.no_grad():
        ref = reference_forward(net, x_v, x_e, r, s)
        for n_out in (1500, 1100):
            torch.testing.assert_close(net(x_v, x_e, r, s, n_out=n_out), ref[:n_out], rtol=1e-4, atol=1e-5)


def test_bucket_rows_are_few_fixed_sizes():
    sizes = [bucket_rows(n) for n in range(1, 20000)]
    assert all(b >= n and b <= max(64, 1.125 * n) for n, b in zip(range(1, 20000), sizes))
    assert all(bucket_rows(b) == b for b in sizes)
    assert len(set(sizes)) <= 8 * math.log2(20000 / 64) + 2      # eight per doubling above 64
    x = torch.randn(5, 3)
    p = pad_rows(x, 8)
    assert p.shape == (8, 3) and torch.equal(p[:5], x) and (p[5:] == 0).all() and pad_rows(x, 5) is x


def test_inference_weight_cache_follows_parameter_updates():
    torch.manual_seed(3)
    net = EncodePropagateDecode(7, 5, 3, hidden=16, steps=2)
    x_v, x_e, r, s = random_graph()
    with torch.no_grad():
        before = net(x_v, x_e, r, s)            # fills the cache
    opt = torch.optim.SGD(net.parameters(), lr=0.1)
    net(x_v, x_e, r, s).square().sum().backward()
    opt.step()                                   # in-place update: the cache must not be reused
    with torch.no_grad():
        after = net(x_v, x_e, r, s)
        torch.testing.assert_close(after, reference_forward(net, x_v, x_e, r, s), rtol=1e-5, atol=1e-5)
        assert (after - before).abs().max() > 1e-4
        other = EncodePropagateDecode(7, 5, 3, hidden=16, steps=2)
        net.load_state_dict(other.state_dict())
        torch.testing.assert_close(net(x_v, x_e, r, s), other(x_v, x_e, r, s))


@pytest.mark.parametrize("emulated", [False, True], ids=["this_cpu", "emulated"])
def test_bfloat16_products_stay_close_and_return_float32(monkeypatch, emulated):
    if emulated:   # as on an AVX2-only CPU: oneDNN has no bfloat16 inner product there
        monkeypatch.setattr(kernels, "NATIVE_BF16", False)
    torch.manual_seed(4)
    net = EncodePropagateDecode(7, 5, 3, hidden=32, steps=2)
    x_v, x_e, r, s = random_graph()
    with torch.no_grad():
        ref = net(x_v, x_e, r, s)
        net.matmul_dtype = torch.bfloat16
        out = net(x_v, x_e, r, s)
    assert out.dtype == torch.float32
    err = (out - ref).abs().max() / ref.abs().max()
    assert 0 < err < 0.05   # bfloat16 keeps 8 significant bits: close, not equal


@pytest.mark.parametrize("native", [True, False])
def test_bfloat16_goes_to_onednn_only_where_the_cpu_multiplies_it(monkeypatch, native):
    monkeypatch.setattr(kernels, "NATIVE_BF16", native)
    cpu = torch.device("cpu")
    with torch.no_grad():
        assert kernels.use_onednn(8, torch.bfloat16, cpu) == (native and kernels._FUSED_LINEAR is not None)
        assert not kernels.use_onednn(8, torch.float32, cpu)    # small float32 products: addmm
    assert not kernels.use_onednn(8, torch.bfloat16, cpu)       # autograd on: never oneDNN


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
    with torch.no_grad():
        torch.testing.assert_close(net(x_v, torch.zeros(0, 5), empty, empty), out)


def test_edge_segments_gather_and_sum_like_index_ops():
    g = torch.Generator().manual_seed(5)
    V, E, H = 9, 40, 6
    recv = torch.randint(0, 7, (E,), generator=g).sort().values   # nodes 7, 8 receive nothing
    send = torch.randint(0, V, (E,), generator=g)
    edge, nodes = torch.randn(E, H, generator=g), torch.randn(V, 2 * H, generator=g)
    with torch.no_grad():
        seg = EdgeSegments(recv, send, V)
        seg.set_edge_term(edge.bfloat16())                     # stored as float32
        m = seg.gather_sum(nodes)
        torch.testing.assert_close(m, edge.bfloat16().float() + nodes[recv, :H] + nodes[send, H:])
        agg = seg.sum_per_receiver(m)
        torch.testing.assert_close(agg, torch.zeros(V, H).index_add_(0, recv, m))
        assert (agg[7:] == 0).all()


@pytest.mark.parametrize("grad", [True, False], ids=["training", "inference"])
def test_layer_norm_variant_computes_its_equations_and_stays_bounded_over_many_steps(grad):
    """GNS-style LayerNorm (encodings, edge effects, node updates): with 10 residual steps
    the states grow by at most one normalised update per step, far less than without it."""
    torch.manual_seed(0)
    net = EncodePropagateDecode(7, 5, 3, hidden=24, steps=10, layer_norm=True)
    x_v, x_e, r, s = random_graph()
    n = net.norms
    with torch.no_grad():
        z_v, z_e = n["node"](net.node_encoder(x_v)), n["edge"](net.edge_encoder(x_e))
        h = z_v
        for _ in range(net.steps):
            m = n["effect"](propagate(net.edge_propagator, z_e, h[r], h[s]))
            agg = torch.zeros_like(h).index_add(0, r, m)
            h = n["node_update"](propagate(net.node_propagator, z_v, h, agg)) + h
        ref = net.decoder(h)
    with torch.set_grad_enabled(grad):
        out = net(x_v, x_e, r, s)
    torch.testing.assert_close(out, ref, rtol=1e-5, atol=1e-5)
    assert h.norm(dim=1).max() <= (1 + net.steps) * math.sqrt(24) * 1.01     # LayerNorm'd terms: norm sqrt(H) each


def two_graph_batch(seed=0):
    """Two graphs packed: nodes 0-9 decoded (0-4 graph 0, 5-9 graph 1), nodes 10-19
    context-only (10-14 graph 0, 15-19 graph 1); edges only within a graph."""
    g = torch.Generator().manual_seed(seed)
    x_v, x_e = torch.randn(20, 7, generator=g), torch.randn(60, 5, generator=g)
    batch = torch.tensor([0] * 5 + [1] * 5 + [0] * 5 + [1] * 5)
    nodes = [torch.tensor([0, 1, 2, 3, 4, 10, 11, 12, 13, 14]), torch.tensor([5, 6, 7, 8, 9, 15, 16, 17, 18, 19])]
    recv, send = [], []
    for b in range(2):
        recv.append(nodes[b][torch.randint(0, 5, (30,), generator=g)])        # decoded receivers
        send.append(nodes[b][torch.randint(0, 10, (30,), generator=g)])
    return x_v, x_e, torch.cat(recv), torch.cat(send), batch


@pytest.mark.parametrize("grad", [True, False], ids=["training", "inference"])
def test_global_context_computes_its_equations(grad):
    """g_b = P_g([mean of decoded h in b, mean of other h in b]); the node update gets g_{b(v)}."""
    torch.manual_seed(0)
    net = EncodePropagateDecode(7, 5, 3, hidden=16, steps=3, global_context=True)
    x_v, x_e, r, s, batch = two_graph_batch()
    with torch.no_grad():
        z_v, z_e = net.node_encoder(x_v), net.edge_encoder(x_e)
        h = z_v
        for _ in range(net.steps):
            m = propagate(net.edge_propagator, z_e, h[r], h[s])
            agg = torch.zeros_like(h).index_add(0, r, m)
            g = torch.stack([propagate(net.context_propagator, h[:10][batch[:10] == b].mean(0),
                                       h[10:][batch[10:] == b].mean(0)) for b in range(2)])
            h = propagate(net.node_propagator, z_v, h, agg, g[batch]) + h
        ref = net.decoder(h[:10])
    with torch.set_grad_enabled(grad):
        out = net(x_v, x_e, r, s, n_out=10, batch=batch, n_graphs=2)
    torch.testing.assert_close(out, ref, rtol=1e-5, atol=1e-5)


def test_global_context_reaches_every_node_of_its_graph_in_one_step_and_no_other_graph():
    """One propagation step, no edges at all: without the context a node's output depends on
    its own features only; with it, on every node of its graph, and never on another graph's."""
    torch.manual_seed(1)
    net = EncodePropagateDecode(7, 5, 3, hidden=16, steps=1, global_context=True)
    x_v, x_e, _, _, batch = two_graph_batch()
    empty = torch.zeros(0, dtype=torch.long)
    x_v.requires_grad_(True)
    out = net(x_v, x_e[:0], empty, empty, n_out=10, batch=batch, n_graphs=2)
    (grad,) = torch.autograd.grad(out[0].sum(), x_v)
    touched = grad.abs().sum(1) > 0
    assert touched[batch == 0].all()                 # node 0 felt all of graph 0 (decoded and context nodes)
    assert not touched[batch == 1].any()             # and nothing of graph 1
    with pytest.raises(ValueError, match="batch"):
        net(x_v, x_e[:0], empty, empty, n_out=10)


def test_global_context_off_keeps_the_parameters_of_older_checkpoints():
    names = set(EncodePropagateDecode(7, 5, 3, hidden=16).state_dict())
    assert not any("context" in n for n in names)
    on = EncodePropagateDecode(7, 5, 3, hidden=16, global_context=True)
    assert on.node_propagator.linear.in_features == 4 * 16



def chain_cells(n_out=10):
    """The decoded nodes 0..n_out-1 of ``two_graph_batch`` pooled in a chain of cells: graph
    0's nodes 0-4 in cells 0 (nodes 0, 1), 1 (2, 3), 2 (4), linked 0-1 and 1-2; graph 1's
    nodes 5-9 in cells 3 (5-7) and 4 (8, 9), linked both ways."""
    cluster = torch.tensor([0, 0, 1, 1, 2, 3, 3, 3, 4, 4])[:n_out]
    centre = torch.tensor([[0.0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [0.0, 0, 0], [0.0, 0.1, 0]])
    return CoarseGraph(cluster=cluster, centre=centre, batch=torch.tensor([0, 0, 0, 1, 1]),
                       recv=torch.tensor([0, 1, 1, 2, 3, 4]), send=torch.tensor([1, 0, 2, 1, 4, 3]), cell=0.1)


@pytest.mark.parametrize("grad", [True, False], ids=["training", "inference"])
@pytest.mark.parametrize("context", [False, True], ids=["cells", "cells_and_context"])
def test_cell_level_computes_its_equations(grad, context):
    """u_c = mean of the decoded h in c, K residual steps u_c = P_cv([u_c, sum m_ce]) + u_c
    with m_ce = P_ce([Q_ce(x_ce), u_recv, u_send]); decoded node v's update gets u_{c(v)}."""
    torch.manual_seed(0)
    net = EncodePropagateDecode(7, 5, 3, hidden=16, steps=3, global_context=context, coarse_steps=2)
    x_v, x_e, r, s, batch = two_graph_batch()
    cg = chain_cells()
    with torch.no_grad():
        z_v, z_e, z_ce = net.node_encoder(x_v), net.edge_encoder(x_e), net.coarse_edge_encoder(cg.edge_features())
        h = z_v
        for _ in range(net.steps):
            m = propagate(net.edge_propagator, z_e, h[r], h[s])
            agg = torch.zeros_like(h).index_add(0, r, m)
            u = torch.stack([h[:10][cg.cluster == c].mean(0) for c in range(5)])
            for _ in range(2):
                mc = propagate(net.coarse_edge_propagator, z_ce, u[cg.recv], u[cg.send])
                u = propagate(net.coarse_node_propagator, u, torch.zeros_like(u).index_add(0, cg.recv, mc)) + u
            cell_of_node = torch.cat([u[cg.cluster], torch.zeros(10, 16)])   # context-only nodes: no cell term
            parts = [z_v, h, agg]
            if context:
                g = torch.stack([propagate(net.context_propagator, h[:10][batch[:10] == b].mean(0),
                                           h[10:][batch[10:] == b].mean(0)) for b in range(2)])
                parts.append(g[batch])
            update = net.node_propagator.linear(torch.cat(parts + [cell_of_node], dim=1))
            h = torch.relu(update) + h
        ref = net.decoder(h[:10])
    with torch.set_grad_enabled(grad):
        out = net(x_v, x_e, r, s, n_out=10, batch=batch, n_graphs=2, coarse=cg)
    torch.testing.assert_close(out, ref, rtol=1e-5, atol=1e-5)
    assert not net.runs_inference_kernels


def test_cell_level_carries_a_message_along_linked_cells_only():
    """No fine edges, one step: node 0 (cell 0) feels the nodes of the cells within K cell
    hops of cell 0 and nothing beyond, nor the context-only nodes, nor the other graph."""
    x_v, x_e, _, _, batch = two_graph_batch()
    empty = torch.zeros(0, dtype=torch.long)
    for k, reached in ((1, [0, 1, 2, 3]), (2, [0, 1, 2, 3, 4])):
        torch.manual_seed(1)
        net = EncodePropagateDecode(7, 5, 3, hidden=16, steps=1, coarse_steps=k)
        x = x_v.clone().requires_grad_(True)
        out = net(x, x_e[:0], empty, empty, n_out=10, coarse=chain_cells())
        (grad,) = torch.autograd.grad(out[0].sum(), x)
        touched = (grad.abs().sum(1) > 0).nonzero().squeeze(1).tolist()
        assert touched == reached, k
    with pytest.raises(ValueError, match="coarse"):
        net(x_v, x_e[:0], empty, empty, n_out=10)
    with pytest.raises(ValueError, match="coarse_steps=-1"):
        EncodePropagateDecode(7, 5, 3, coarse_steps=-1)


def test_cell_level_off_keeps_the_parameters_of_older_checkpoints():
    names = set(EncodePropagateDecode(7, 5, 3, hidden=16).state_dict())
    assert not any("coarse" in n for n in names)
    on = EncodePropagateDecode(7, 5, 3, hidden=16, global_context=True, coarse_steps=1)
    assert on.node_propagator.linear.in_features == 5 * 16

def test_zero_init_output_starts_at_zero_and_still_learns():
    """``zero_init_output``: the untrained network outputs 0 for every node, whatever the
    depth, and its last layer still gets a gradient (it is not frozen at zero)."""
    x_v, x_e, recv, send = random_graph()
    net = EncodePropagateDecode(7, 5, 3, hidden=16, steps=10, layer_norm=True, zero_init_output=True)
    out = net(x_v, x_e, recv, send)
    assert out.shape == (30, 3) and torch.count_nonzero(out) == 0
    (out * torch.randn_like(out)).sum().backward()
    assert torch.count_nonzero(net.decoder[-1].weight.grad) > 0
    # Off (the default), the same seed gives the usual non-zero output; on, it changes only
    # the decoder's last layer (same parameter names, every other value the same).
    torch.manual_seed(0)
    off = EncodePropagateDecode(7, 5, 3, hidden=16)
    torch.manual_seed(0)
    on = EncodePropagateDecode(7, 5, 3, hidden=16, zero_init_output=True)
    assert torch.count_nonzero(off(x_v, x_e, recv, send)) > 0
    assert set(off.state_dict()) == set(on.state_dict())
    last = {f"decoder.{len(off.decoder) - 1}.weight", f"decoder.{len(off.decoder) - 1}.bias"}
    assert all(torch.equal(v, on.state_dict()[k]) for k, v in off.state_dict().items() if k not in last)
