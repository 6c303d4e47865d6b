"""The dynamics network written with PyTorch Geometric's ``MessagePassing``: the peer
``bench_dynamics`` times ours against (``pip install -e .[pyg]``; an optional extra).

It holds the same modules as an ``EncodePropagateDecode`` (same weights) and computes the
same function the way a PyG user would write it: P_e applied to the concatenation
[z_e, h_recv, h_send] per edge in ``message``, summed at the receiver by ``propagate``,
P_v applied to [z_v, h, agg]. ``check_equal`` asserts that both give the same output on a
graph.
"""

from __future__ import annotations

import torch
from torch import nn
from torch_geometric.nn import MessagePassing

from intphys.dynamics.network import EncodePropagateDecode


class PygEncodePropagateDecode(MessagePassing):
    """``EncodePropagateDecode``'s function on ``net``'s weights; same call signature."""

    def __init__(self, net: EncodePropagateDecode):
        if net.global_context:
            raise ValueError("the PyG peer writes the DPI-Net layers only: global_context=True has no peer")
        super().__init__(aggr="add", flow="source_to_target")
        self.net = net
        self.matmul_dtype = torch.float32          # read by ParticleSimulator.bf16 (float32 only here)

    def message(self, h_i: torch.Tensor, h_j: torch.Tensor, z_e: torch.Tensor) -> torch.Tensor:
        # h_i: the receiver's state, h_j: the sender's (PyG's edge_index = [senders, receivers]).
        return torch.relu(self.net.edge_propagator.linear(torch.cat([z_e, h_i, h_j], dim=-1)))

    def forward(self, x_v: torch.Tensor, x_e: torch.Tensor, recv: torch.Tensor, send: torch.Tensor,
                n_out: int | None = None, batch: torch.Tensor | None = None,
                n_graphs: int | None = None) -> torch.Tensor:
        """x_v (V, F_v), x_e (E, F_e), recv/send (E,) -> (n_out, O), as ``EncodePropagateDecode.forward``
        (``batch`` and ``n_graphs`` are accepted for the same signature and unused: no global context)."""
        net = self.net
        n_out = len(x_v) if n_out is None else n_out
        z_v, z_e = net.node_encoder(x_v), net.edge_encoder(x_e)
        edge_index = torch.stack([send, recv])
        h = z_v
        for _ in range(net.steps):
            agg = self.propagate(edge_index, h=h, z_e=z_e, size=(len(h), len(h)))
            h = torch.relu(net.node_propagator.linear(torch.cat([z_v, h, agg], dim=-1))) + h
        return net.decoder(h[:n_out])


def check_equal(ours: nn.Module, peer: nn.Module, n_nodes: int = 300, n_edges: int = 6000, seed: int = 0,
                atol: float = 1e-4) -> float:
    """Max |ours - peer| on a random graph with ``ours``'s input sizes; AssertionError above ``atol``."""
    g = torch.Generator().manual_seed(seed)
    node_in = ours.node_encoder[0].in_features
    edge_in = ours.edge_encoder[0].in_features
    x_v, x_e = torch.randn(n_nodes, node_in, generator=g), torch.randn(n_edges, edge_in, generator=g)
    recv, send = torch.randint(0, n_nodes, (n_edges,), generator=g), torch.randint(0, n_nodes, (n_edges,), generator=g)
    with torch.no_grad():
        diff = (ours(x_v, x_e, recv, send, n_nodes) - peer(x_v, x_e, recv, send, n_nodes)).abs().max().item()
    assert diff <= atol, f"the PyG peer differs from the network by {diff:.2e} (> {atol:.0e})"
    return diff
