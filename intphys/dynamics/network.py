"""A generic encode-propagate-decode graph network (DPI-Net style). Knows nothing of physics.

Glossary: V nodes, E edges (sender -> receiver), F_v / F_e input feature sizes,
H hidden width (paper: 150), L propagation steps, O output size per decoded node.

    node encoding   z_v = Q_v(x_v)                       3-layer MLP, ReLU
    edge encoding   z_e = Q_e(x_e)                       3-layer MLP, ReLU
    h^0 = z_v
    for l = 1..L:
      edge effect   m_e = P_e([z_e, h_recv, h_send])     1 linear layer + ReLU
      node update   h   = P_v([z_v, h, sum_{e->v} m_e]) + h   1 linear layer + ReLU, residual
    output          y_v = decoder(h_v)                    Linear, ReLU, Linear

Two exact speed-ups, each switchable so the benchmark can measure what it buys:

- ``split_edge_linear``: P_e's weight is [W_e | W_r | W_s]; W_r h and W_s h are computed
  once per *node* and gathered per edge instead of multiplying a (E, 3H) concatenation.
- ``cache_edge_encoding``: z_e and W_e z_e do not change between propagation steps, so
  they are computed once per forward pass instead of once per propagation step.

Both settings compute the same function with the same parameters (tested).

``encoder_final_relu=False`` ends Q_v and Q_e with a linear layer (ReLU only between
layers). Then W_e z_e is linear in the last hidden layer of Q_e, and with the split the
two matrices are folded into one (W_e W_3, computed once per forward): one H x H product
per edge less. It is a different architecture (DPI-Net's encoders end with a ReLU), so
it is a switch of its own.
"""

from __future__ import annotations

import torch
from torch import nn


def mlp(n_in: int, hidden: int, n_out: int, layers: int, final_relu: bool) -> nn.Sequential:
    """``layers`` linear layers with ReLU between them (and after the last if ``final_relu``)."""
    sizes = [n_in] + [hidden] * (layers - 1) + [n_out]
    mods: list[nn.Module] = []
    for i in range(layers):
        mods.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < layers - 1 or final_relu:
            mods.append(nn.ReLU(inplace=True))   # saves one (rows, H) buffer per layer
    return nn.Sequential(*mods)


class Propagator(nn.Module):
    """One linear layer + ReLU over the concatenation of ``n_parts`` (.., H) inputs.

    The weight is kept as one ``nn.Linear`` (the paper's layer) but can be applied
    part by part: ``part(i, x)`` is the i-th block's product without bias.
    """

    def __init__(self, n_parts: int, hidden: int):
        super().__init__()
        self.hidden = hidden
        self.linear = nn.Linear(n_parts * hidden, hidden)

    def weight_part(self, i: int) -> torch.Tensor:
        """The (H, H) block of the weight that multiplies the i-th input."""
        return self.linear.weight[:, i * self.hidden:(i + 1) * self.hidden]

    def part(self, i: int, x: torch.Tensor, bias: bool = False) -> torch.Tensor:
        """The i-th block's product x W_i^T (plus the layer's bias if ``bias``)."""
        w = self.weight_part(i)
        return torch.addmm(self.linear.bias, x, w.T) if bias else x @ w.T

    def forward(self, *parts: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.linear(torch.cat(parts, dim=-1)))


class EncodePropagateDecode(nn.Module):
    """Graph network mapping node features (V, F_v) and edge features (E, F_e) to (n_out, O).

    Args:
        node_in, edge_in: input feature sizes F_v, F_e.
        out: output size O per decoded node.
        hidden: width H of encoders, propagators and decoder (paper: 150).
        steps: propagation steps L.
        encoder_layers: linear layers in Q_v and Q_e (paper: 3).
        split_edge_linear, cache_edge_encoding: exact speed-ups (module docstring).
    """

    def __init__(self, node_in: int, edge_in: int, out: int, hidden: int = 150, steps: int = 2,
                 encoder_layers: int = 3, split_edge_linear: bool = True, cache_edge_encoding: bool = True,
                 encoder_final_relu: bool = True):
        super().__init__()
        if steps < 1:
            raise ValueError(f"steps={steps}; allowed: an integer >= 1")
        self.steps = steps
        self.split_edge_linear = split_edge_linear
        self.cache_edge_encoding = cache_edge_encoding
        self.fold = split_edge_linear and not encoder_final_relu
        self.node_encoder = mlp(node_in, hidden, hidden, encoder_layers, final_relu=encoder_final_relu)  # Q_v
        self.edge_encoder = mlp(edge_in, hidden, hidden, encoder_layers, final_relu=encoder_final_relu)  # Q_e
        self.edge_propagator = Propagator(3, hidden)                                        # P_e
        self.node_propagator = Propagator(3, hidden)                                        # P_v
        self.decoder = mlp(hidden, hidden, out, 2, final_relu=False)

    def _edge_const(self, x_e: torch.Tensor, z_e: torch.Tensor | None) -> torch.Tensor:
        """W_e z_e + b of P_e: (E, H). Folded through Q_e's last (linear) layer when possible."""
        P_e = self.edge_propagator
        if not self.fold:
            return P_e.part(0, z_e, bias=True)
        last = self.edge_encoder[-1]
        w_e = P_e.weight_part(0)
        a = self.edge_encoder[:-1](x_e)                     # last hidden layer of Q_e
        return torch.addmm(w_e @ last.bias + P_e.linear.bias, a, (w_e @ last.weight).T)

    def forward(self, x_v: torch.Tensor, x_e: torch.Tensor, recv: torch.Tensor, send: torch.Tensor,
                n_out: int | None = None) -> torch.Tensor:
        """x_v (V, F_v), x_e (E, F_e), recv/send (E,) node indices -> (n_out, O) for nodes 0..n_out-1."""
        V = len(x_v)
        n_out = V if n_out is None else n_out
        z_v = self.node_encoder(x_v)
        h = z_v
        P_e, P_v = self.edge_propagator, self.node_propagator
        if self.cache_edge_encoding:
            z_e = None if self.fold else self.edge_encoder(x_e)
            if self.split_edge_linear:
                edge_const = self._edge_const(x_e, z_e)   # (E, H), fixed for all L steps
        node_const = P_v.part(0, z_v, bias=True) if self.split_edge_linear else None
        for _ in range(self.steps):
            if not self.cache_edge_encoding:
                z_e = self.edge_encoder(x_e)
                if self.split_edge_linear:
                    edge_const = self._edge_const(x_e, z_e)
            if self.split_edge_linear:
                # Per-node products, gathered per edge: V*H^2 instead of E*H^2 multiply-adds.
                m = edge_const + P_e.part(1, h).index_select(0, recv)
                m += P_e.part(2, h).index_select(0, send)
                m = m.relu_()
            else:
                m = P_e(z_e, h[recv], h[send])
            agg = m.new_zeros(V, m.shape[1]).index_add_(0, recv, m)
            if self.split_edge_linear:
                u = node_const + P_v.part(1, h)
                u += P_v.part(2, agg)
                h = u.relu_() + h
            else:
                h = P_v(z_v, h, agg) + h
        return self.decoder(h[:n_out])
