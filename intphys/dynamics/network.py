"""A generic encode-propagate-decode graph network (DPI-Net style). Knows nothing of physics.

Glossary: V nodes, E edges (sender -> receiver), F_v / F_e input feature sizes,
H hidden width (paper: 150), L propagation steps, O output size per decoded node.

    node encoding   z_v = Q_v(x_v)                                   3-layer MLP, ReLU
    edge encoding   z_e = Q_e(x_e)                                   3-layer MLP, ReLU
    h^0 = z_v
    for l = 1..L:
      edge effect   m_e = P_e([z_e, h_recv, h_send])                 1 linear layer + ReLU
      node update   h_v = P_v([z_v, h_v, sum_{e -> v} m_e]) + h_v    1 linear layer + ReLU, residual
    output          y_v = decoder(h_v)                               Linear, ReLU, Linear

``forward`` is these lines. It applies P_e's weight [W_e | W_r | W_s] block by block (W_r h
and W_s h once per node, gathered per edge; W_e z_e once, not once per step): the same
function with E x H^2 instead of 3 E x H^2 multiply-adds per step. Without autograd
(rollouts, evaluation) it runs the CPU inference kernels of ``kernels.py`` instead, which
compute the same function faster (and with ``matmul_dtype = torch.bfloat16`` a close one).

``encoder_final_relu=False`` ends Q_v and Q_e with a linear layer (ReLU only between
layers), another architecture than DPI-Net's, whose inference folds W_e into Q_e.

``layer_norm=True`` normalises z_v, z_e, every edge effect m_e and every node update
before its residual (as GNS does): with many propagation steps (GNS: 10) the residual
sums otherwise grow step after step. It runs the reference forward in inference too.

``global_context=True`` adds a per-graph latent (the global attribute of Battaglia et
al.'s graph-network block). Every step, before the node update,

    context       g_b = P_g([mean_{decoded v in b} h_v, mean_{other v in b} h_v])   1 linear layer + ReLU
    node update   h_v = P_v([z_v, h_v, sum_{e -> v} m_e, g_{b(v)}]) + h_v

with b(v) the graph (sample) of node v, "decoded" the nodes 0..n_out-1 and "other" the
context-only nodes after them (an empty mean is 0). Messages along edges travel one edge
per step; the context reaches every node of the graph in one, so a push felt at one end of
a pile can move its far end within the same model step. It also runs the reference
forward in inference.

``coarse_steps=K > 0`` adds a coarser graph level (graph.py's ``CoarseGraph``): the decoded
nodes are pooled into C cells, and cells are linked to their occupied neighbours. Every
step, before the node update,

    pool          u_c = mean_{v in c} h_v                              over the decoded nodes of cell c
    for k = 1..K:
      cell effect m_ce = P_ce([z_ce, u_recv, u_send])                  z_ce = Q_ce(x_ce), 1 linear layer + ReLU
      cell update u_c  = P_cv([u_c, sum_{ce -> c} m_ce]) + u_c         1 linear layer + ReLU, residual
    node update   h_v = P_v([z_v, h_v, sum_{e -> v} m_e, (g_{b(v)}), u_{c(v)}]) + h_v

(context-only nodes get no u). A message on the cell level crosses one cell per
cell step, along occupied cells only: K steps of 4 cm cells carry a push through a pile
in one model step where fine edges of 2 cm reach one neighbour, and unlike the global
context it reaches the grains in contact with the pushed ones, not the whole sample
alike. It also runs the reference forward in inference.
"""

from __future__ import annotations

import torch
from torch import nn

from intphys.dynamics.graph import CoarseGraph
from intphys.dynamics.kernels import Kernels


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
    """One linear layer + ReLU over the concatenation of ``n_parts`` (.., H) inputs, kept as
    one ``nn.Linear`` (the paper's layer) and applied block by block (``part``)."""

    def __init__(self, n_parts: int, hidden: int):
        super().__init__()
        self.hidden = hidden
        self.linear = nn.Linear(n_parts * hidden, hidden)

    def weight_part(self, i: int) -> torch.Tensor:
        """The (H, H) block of the weight that multiplies the i-th input."""
        return self.linear.weight[:, i * self.hidden:(i + 1) * self.hidden]

    def part(self, i: int, x: torch.Tensor) -> torch.Tensor:
        """The i-th input's term of the layer, before bias and ReLU: x (R, H) -> (R, H)."""
        return x @ self.weight_part(i).T


class EncodePropagateDecode(nn.Module):
    """Graph network mapping node features (V, F_v) and edge features (E, F_e) to (n_out, O).

    Args:
        node_in, edge_in: input feature sizes F_v, F_e.
        out: output size O per decoded node.
        hidden: width H of encoders, propagators and decoder (paper: 150).
        steps: propagation steps L.
        encoder_layers: linear layers in Q_v and Q_e (paper: 3).
        encoder_final_relu: False ends the encoders linear (another architecture).
        layer_norm: LayerNorm on the encodings, edge effects and node updates (GNS style).
        global_context: a per-graph latent fed to every node update (module docstring);
            ``forward`` then needs ``batch`` and ``n_graphs``.
        zero_init_output: the decoder's last layer starts at zero, so the untrained network
            outputs 0 for every node (no acceleration: the matter keeps its velocity).
        coarse_steps: K message-passing steps on the cell level per step (module
            docstring; 0: no cell level); ``forward`` then needs ``coarse``.
        coarse_edge_in: feature size of a cell edge (graph.py: 4).

    ``matmul_dtype`` (runtime attribute, not saved; default float32) is the dtype of the
    inference kernels' matrix products (``torch.bfloat16``: the CPU's AMX / AVX-512 BF16).
    """

    def __init__(self, node_in: int, edge_in: int, out: int, hidden: int = 150, steps: int = 2,
                 encoder_layers: int = 3, encoder_final_relu: bool = True, layer_norm: bool = False,
                 global_context: bool = False, zero_init_output: bool = False, coarse_steps: int = 0,
                 coarse_edge_in: int = 4):
        super().__init__()
        if steps < 1:
            raise ValueError(f"steps={steps}; allowed: an integer >= 1")
        if coarse_steps < 0:
            raise ValueError(f"coarse_steps={coarse_steps}; allowed: an integer >= 0")
        self.steps = steps
        self.encoder_final_relu = encoder_final_relu
        self.node_encoder = mlp(node_in, hidden, hidden, encoder_layers, final_relu=encoder_final_relu)  # Q_v
        self.edge_encoder = mlp(edge_in, hidden, hidden, encoder_layers, final_relu=encoder_final_relu)  # Q_e
        self.global_context = bool(global_context)
        self.edge_propagator = Propagator(3, hidden)                                                      # P_e
        self.coarse_steps = int(coarse_steps)
        self.node_propagator = Propagator(3 + self.global_context + (self.coarse_steps > 0), hidden)       # P_v
        if self.global_context:
            self.context_propagator = Propagator(2, hidden)                                               # P_g
        if self.coarse_steps:
            self.coarse_edge_encoder = mlp(coarse_edge_in, hidden, hidden, encoder_layers,
                                           final_relu=encoder_final_relu)                                 # Q_ce
            self.coarse_edge_propagator = Propagator(3, hidden)                                           # P_ce
            self.coarse_node_propagator = Propagator(2, hidden)                                           # P_cv
        self.decoder = mlp(hidden, hidden, out, 2, final_relu=False)
        if zero_init_output:
            # A deep untrained network sends rollouts from rest to the scene bounds, where the
            # position clamp passes no gradient; starting at zero output it starts at rest.
            nn.init.zeros_(self.decoder[-1].weight)
            nn.init.zeros_(self.decoder[-1].bias)
        self.layer_norm = bool(layer_norm)
        # One norm per place, shared across steps like the propagators; Identity (no
        # parameters, so checkpoints without LayerNorm are unchanged) when off.
        self.norms = nn.ModuleDict({k: nn.LayerNorm(hidden) if self.layer_norm else nn.Identity()
                                    for k in ("node", "edge", "effect", "node_update")})
        self.matmul_dtype = torch.float32
        self.kernels = Kernels()

    @property
    def runs_inference_kernels(self) -> bool:
        """Whether inference runs ``kernels.py`` (and so ``matmul_dtype``): not with LayerNorm
        the global context or the cell level, which run the reference forward in float32."""
        return not self.layer_norm and not self.global_context and not self.coarse_steps

    def forward(self, x_v: torch.Tensor, x_e: torch.Tensor, recv: torch.Tensor, send: torch.Tensor,
                n_out: int | None = None, batch: torch.Tensor | None = None,
                n_graphs: int | None = None, coarse: CoarseGraph | None = None) -> torch.Tensor:
        """x_v (V, F_v), x_e (E, F_e), recv/send (E,) node indices -> (n_out, O) for nodes 0..n_out-1.

        batch (V,) graph index of every node and n_graphs (B) are needed with
        ``global_context`` (and ignored without it); ``coarse`` (cells of the n_out decoded
        nodes) with ``coarse_steps`` > 0."""
        n_out = len(x_v) if n_out is None else n_out
        if self.global_context and (batch is None or n_graphs is None):
            raise ValueError("global_context=True needs the nodes' graph index: pass batch (V,) and n_graphs")
        if self.coarse_steps and (coarse is None or len(coarse.cluster) != n_out):
            raise ValueError(f"coarse_steps={self.coarse_steps} needs the cell of every decoded node: pass coarse "
                             f"(a CoarseGraph over the {n_out} decoded nodes)")
        if not torch.is_grad_enabled() and self.runs_inference_kernels:
            return self.kernels.infer(self, x_v, x_e, recv, send, n_out)
        P_e, P_v = self.edge_propagator, self.node_propagator
        norm = self.norms
        z_v, z_e = norm["node"](self.node_encoder(x_v)), norm["edge"](self.edge_encoder(x_e))
        edge_term = P_e.part(0, z_e) + P_e.linear.bias           # W_e z_e + b: the same every step
        node_term = P_v.part(0, z_v) + P_v.linear.bias
        if self.coarse_steps:
            P_ce = self.coarse_edge_propagator
            coarse_edge_term = P_ce.part(0, self.coarse_edge_encoder(coarse.edge_features())) + P_ce.linear.bias
        h = z_v
        for _ in range(self.steps):
            m = norm["effect"](torch.relu(edge_term + P_e.part(1, h)[recv] + P_e.part(2, h)[send]))    # P_e
            agg = h.new_zeros(h.shape).index_add(0, recv, m)                                          # sum_{e -> v}
            update = node_term + P_v.part(1, h) + P_v.part(2, agg)
            if self.global_context:
                update = update + P_v.part(3, self._context(h, batch, n_graphs, n_out))[batch]          # g_{b(v)}
            if self.coarse_steps:
                cells = self._cells(h[:n_out], coarse, coarse_edge_term)
                update[:n_out] += P_v.part(3 + self.global_context, cells)[coarse.cluster]            # u_{c(v)}
            h = norm["node_update"](torch.relu(update)) + h                                           # P_v, residual
        return self.decoder(h[:n_out])

    def _context(self, h: torch.Tensor, batch: torch.Tensor, n_graphs: int, n_out: int) -> torch.Tensor:
        """Per-graph context g (n_graphs, H) from the node states h (V, H): the means of the
        decoded nodes and of the others, through P_g."""
        decoded = torch.zeros(len(h), dtype=torch.bool, device=h.device)
        decoded[:n_out] = True
        means = [segment_mean(h[mask], batch[mask], n_graphs) for mask in (decoded, ~decoded)]
        P_g = self.context_propagator
        return torch.relu(P_g.part(0, means[0]) + P_g.part(1, means[1]) + P_g.linear.bias)

    def _cells(self, h_out: torch.Tensor, coarse: CoarseGraph, edge_term: torch.Tensor) -> torch.Tensor:
        """Cell states u (C, H) from the decoded nodes' states h_out (n_out, H): pooled,
        then ``coarse_steps`` residual message-passing steps between cells."""
        P_ce, P_cv = self.coarse_edge_propagator, self.coarse_node_propagator
        u = segment_mean(h_out, coarse.cluster, coarse.n_clusters)
        for _ in range(self.coarse_steps):
            m = torch.relu(edge_term + P_ce.part(1, u)[coarse.recv] + P_ce.part(2, u)[coarse.send])
            agg = u.new_zeros(u.shape).index_add(0, coarse.recv, m)
            u = torch.relu(P_cv.part(0, u) + P_cv.part(1, agg) + P_cv.linear.bias) + u
        return u


def segment_mean(x: torch.Tensor, index: torch.Tensor, n: int) -> torch.Tensor:
    """Mean of the rows of x (R, H) per segment index (R,) in 0..n-1 -> (n, H); 0 where empty."""
    total = x.new_zeros(n, x.shape[1]).index_add(0, index, x)
    count = x.new_zeros(n).index_add(0, index, x.new_ones(len(index)))
    return total / count.clamp(min=1.0)[:, None]
