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

Without autograd (rollouts, evaluation) three more changes leave the function as it is:

- ``fused_gathers``: each message's three terms W_e z_e + b, W_r h_recv, W_s h_send are
  summed in one ``embedding_bag`` pass over a table of edge and node rows, and the sum
  per receiver is a second one over receiver-sorted edges (training keeps index_select /
  index_add, whose backward is faster).
- products go to oneDNN's fused linear (bias and ReLU in the same call), on rows padded
  to a few bucket sizes, since oneDNN compiles a kernel for every new row count;
- weight blocks (and their bfloat16 copies) are cut once and cached until a parameter
  changes (``WeightCache``).

``matmul_dtype = torch.bfloat16`` runs the products in bfloat16 (AMX / AVX-512 BF16 on
recent CPUs); gathers, sums, residuals and the output stay float32. Not the same
function: close (tested), and the evaluation reports both (``learned_bf16``).

``encoder_final_relu=False`` ends Q_v and Q_e with a linear layer (ReLU only between
layers). Then W_e z_e is linear in the last hidden layer of Q_e, and with the split the
two matrices are folded into one (W_e W_3, computed once per forward): one H x H product
per edge less. It is a different architecture (DPI-Net's encoders end with a ReLU), so
it is a switch of its own.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from torch import nn

try:   # oneDNN's fused linear (+ bias + ReLU) for CPU inference; absent from some builds
    _FUSED_LINEAR = torch.ops.mkldnn._linear_pointwise
except (AttributeError, RuntimeError):
    _FUSED_LINEAR = None


def mlp(n_in: int, hidden: int, n_out: int, layers: int, final_relu: bool) -> nn.Sequential:
    """``layers`` linear layers with ReLU between them (and after the last if ``final_relu``)."""
    sizes = [n_in] + [hidden] * (layers - 1) + [n_out]
    mods: list[nn.Module] = []
    for i in range(layers):
        mods.append(nn.Linear(sizes[i], sizes[i + 1]))
        if i < layers - 1 or final_relu:
            mods.append(nn.ReLU(inplace=True))   # saves one (rows, H) buffer per layer
    return nn.Sequential(*mods)


def bucket_rows(n: int) -> int:
    """``n`` rounded up to one of eight sizes per doubling (at most 12.5 % more; 64 at least)."""
    if n <= 64:
        return 64
    step = 1 << (n.bit_length() - 4)
    return -(-n // step) * step


def pad_rows(x: torch.Tensor, rows: int) -> torch.Tensor:
    """x (n, ...) with zero rows appended up to ``rows`` (x itself when it has them)."""
    n = len(x)
    if n == rows:
        return x
    out = x.new_empty(rows, *x.shape[1:])
    out[:n] = x
    out[n:] = 0
    return out


# Below this many rows a float32 product is as fast through addmm (MKL), which compiles
# nothing per shape; measured on the 2-core machine (tie at 400 rows, oneDNN 10 % faster
# at 4400).
ONEDNN_MIN_ROWS = 1024


def use_onednn(rows: int, dtype: torch.dtype, device: torch.device) -> bool:
    """Whether ``dense`` sends a (rows, K) product of ``dtype`` to oneDNN's fused linear
    (CPU, no autograd; bfloat16 always, float32 from ``ONEDNN_MIN_ROWS`` rows)."""
    return (_FUSED_LINEAR is not None and device.type == "cpu" and not torch.is_grad_enabled()
            and (dtype != torch.float32 or rows >= ONEDNN_MIN_ROWS))


def dense(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None, relu: bool) -> torch.Tensor:
    """x (R, K) W^T (+ b) (then ReLU): weight (O, K), bias (O,) or None, all of x's dtype.

    For inference on the CPU (``use_onednn``) this is one oneDNN call with the bias and
    the ReLU fused into the product (no separate pass over the (R, O) result); otherwise
    addmm + ReLU. oneDNN compiles a kernel for every new row count (about 1 ms each,
    measured) and a rollout's edge count changes every step, so its rows are padded to
    ``bucket_rows`` sizes; a caller can pad once for a whole chain (``pad_rows``).
    """
    n = len(x)
    if use_onednn(n, x.dtype, x.device):
        y = _FUSED_LINEAR(pad_rows(x, bucket_rows(n)), weight, bias, "relu" if relu else "none", [], "")
        return y[:n]
    y = x @ weight.T if bias is None else torch.addmm(bias, x, weight.T)
    return y.relu_() if relu else y


class Propagator(nn.Module):
    """One linear layer + ReLU over the concatenation of ``n_parts`` (.., H) inputs.

    The weight is kept as one ``nn.Linear`` (the paper's layer) but can be applied
    block by block: ``weight_part(i)`` multiplies the i-th input.
    """

    def __init__(self, n_parts: int, hidden: int):
        super().__init__()
        self.hidden = hidden
        self.linear = nn.Linear(n_parts * hidden, hidden)

    def weight_part(self, i: int) -> torch.Tensor:
        """The (H, H) block of the weight that multiplies the i-th input."""
        return self.linear.weight[:, i * self.hidden:(i + 1) * self.hidden]

    def forward(self, *parts: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.linear(torch.cat(parts, dim=-1)))


class WeightCache:
    """Matrices derived from parameters (blocks, dtype copies, folds), kept for inference.

    With autograd on, ``get`` always recomputes (the result must carry gradients). With it
    off, a value is reused until one of its parameters changes: an optimizer step or
    ``load_state_dict`` bumps the parameter's version, ``.to(device)`` its storage.
    """

    def __init__(self):
        self._store: dict[tuple, tuple[tuple, object]] = {}

    def get(self, key: tuple, params: Sequence[torch.Tensor], make: Callable[[], object]):
        if torch.is_grad_enabled():
            return make()
        stamp = tuple((p.data_ptr(), p._version) for p in params)
        hit = self._store.get(key)
        if hit is None or hit[0] != stamp:
            hit = (stamp, make())
            self._store[key] = hit
        return hit[1]


class EncodePropagateDecode(nn.Module):
    """Graph network mapping node features (V, F_v) and edge features (E, F_e) to (n_out, O).

    Args:
        node_in, edge_in: input feature sizes F_v, F_e.
        out: output size O per decoded node.
        hidden: width H of encoders, propagators and decoder (paper: 150).
        steps: propagation steps L.
        encoder_layers: linear layers in Q_v and Q_e (paper: 3).
        split_edge_linear, cache_edge_encoding, fused_gathers: exact speed-ups (module docstring).
        encoder_final_relu: False ends the encoders linear (another architecture).

    ``matmul_dtype`` (runtime attribute, not saved; default float32) is the dtype of the
    matrix products: ``torch.bfloat16`` runs them on the CPU's AMX / AVX-512 BF16 units.
    Activations between products (gathers, sums, ReLU, residuals) stay float32 and the
    output is float32.
    """

    def __init__(self, node_in: int, edge_in: int, out: int, hidden: int = 150, steps: int = 2,
                 encoder_layers: int = 3, split_edge_linear: bool = True, cache_edge_encoding: bool = True,
                 encoder_final_relu: bool = True, fused_gathers: bool = True):
        super().__init__()
        if steps < 1:
            raise ValueError(f"steps={steps}; allowed: an integer >= 1")
        self.steps = steps
        self.split_edge_linear = split_edge_linear
        self.cache_edge_encoding = cache_edge_encoding
        self.fused_gathers = fused_gathers
        self.fold = split_edge_linear and not encoder_final_relu
        self.node_encoder = mlp(node_in, hidden, hidden, encoder_layers, final_relu=encoder_final_relu)  # Q_v
        self.edge_encoder = mlp(edge_in, hidden, hidden, encoder_layers, final_relu=encoder_final_relu)  # Q_e
        self.edge_propagator = Propagator(3, hidden)                                        # P_e
        self.node_propagator = Propagator(3, hidden)                                        # P_v
        self.decoder = mlp(hidden, hidden, out, 2, final_relu=False)
        self.matmul_dtype = torch.float32
        self._weights = WeightCache()

    # ---- products with cached, dtype-converted weights ------------------------------------

    def _cast(self, key: str, params: Sequence[torch.Tensor],
              make: Callable[[], torch.Tensor] | None = None) -> torch.Tensor:
        """``make()`` (default: the one parameter itself) as a contiguous ``matmul_dtype``
        matrix, cached for inference under ``key``."""
        dt = self.matmul_dtype
        make = make or (lambda: params[0])
        return self._weights.get((key, dt), params, lambda: make().to(dt).contiguous())

    def _run_mlp(self, name: str, seq: nn.Sequential, x: torch.Tensor, layers: int | None = None) -> torch.Tensor:
        """Apply the first ``layers`` linear layers of ``seq`` (all by default) with their
        ReLUs: x (R, K) -> (R, O) in ``matmul_dtype`` (the next product's input dtype)."""
        mods = list(seq)
        linear_at = [i for i, m in enumerate(mods) if isinstance(m, nn.Linear)]
        x = x.to(self.matmul_dtype)
        for i in linear_at[:layers]:
            layer = mods[i]
            relu = i + 1 < len(mods) and isinstance(mods[i + 1], nn.ReLU)
            w = self._cast(f"{name}.{i}.w", [layer.weight])
            b = self._cast(f"{name}.{i}.b", [layer.bias])
            x = dense(x, w, b, relu)
        return x

    def _block(self, name: str, P: Propagator, i: int, x: torch.Tensor, bias: bool = False,
               out_float: bool = True) -> torch.Tensor:
        """x (R, H) times the i-th weight block of P (plus P's bias if ``bias``): (R, H),
        float32 or, with ``out_float=False``, ``matmul_dtype``."""
        w = self._cast(f"{name}.w{i}", [P.linear.weight], lambda: P.weight_part(i))
        b = self._cast(f"{name}.b", [P.linear.bias]) if bias else None
        y = dense(x.to(self.matmul_dtype), w, b, relu=False)
        return y.float() if out_float else y

    def _full(self, name: str, P: Propagator, parts: Sequence[torch.Tensor]) -> torch.Tensor:
        """P applied to the concatenation of ``parts`` (no split): (R, H) float32."""
        w = self._cast(f"{name}.w", [P.linear.weight])
        b = self._cast(f"{name}.b", [P.linear.bias])
        return dense(torch.cat(parts, dim=-1).to(self.matmul_dtype), w, b, relu=True).float()

    def _edge_const(self, x_e: torch.Tensor, z_e: torch.Tensor | None) -> torch.Tensor:
        """W_e z_e + b of P_e: (E, H) in ``matmul_dtype`` (its one conversion to float32 is the
        copy into the gather table). Folded through Q_e's last (linear) layer when possible."""
        P_e = self.edge_propagator
        if not self.fold:
            return self._block("P_e", P_e, 0, z_e, bias=True, out_float=False)
        last = self.edge_encoder[-1]
        params = [P_e.linear.weight, P_e.linear.bias, last.weight, last.bias]
        w = self._cast("fold.w", params, lambda: P_e.weight_part(0) @ last.weight)
        b = self._cast("fold.b", params, lambda: P_e.weight_part(0) @ last.bias + P_e.linear.bias)
        a = self._run_mlp("edge_encoder", self.edge_encoder, x_e, layers=-1)   # last hidden layer of Q_e
        return dense(a, w, b, relu=False)

    def _node_products(self, h: torch.Tensor) -> torch.Tensor:
        """[W_r h | W_s h | W_v1 h] in one product: h (V, H) -> (V, 3H) float32."""
        P_e, P_v = self.edge_propagator, self.node_propagator
        w = self._cast("nodes.w", [P_e.linear.weight, P_v.linear.weight],
                       lambda: torch.cat([P_e.weight_part(1), P_e.weight_part(2), P_v.weight_part(1)]))
        return dense(h.to(self.matmul_dtype), w, None, relu=False).float()

    # ---- forward ------------------------------------------------------------------------

    def forward(self, x_v: torch.Tensor, x_e: torch.Tensor, recv: torch.Tensor, send: torch.Tensor,
                n_out: int | None = None) -> torch.Tensor:
        """x_v (V, F_v), x_e (E, F_e), recv/send (E,) node indices -> (n_out, O) for nodes 0..n_out-1."""
        n_out = len(x_v) if n_out is None else n_out
        E = len(recv)
        split = self.split_edge_linear
        # Fused gathers only without autograd: embedding_bag's backward is slower than the
        # index ops' (measured 1.2x on a training step), so training keeps index ops.
        fused = split and self.fused_gathers and not torch.is_grad_enabled()
        if fused:
            recv, send, x_e = sort_by_receiver(recv, send, x_e)
        # Padded once here, every product of the encoders and the node side runs on
        # bucket-sized rows (see ``dense``); padded rows are never gathered or decoded.
        if use_onednn(len(x_v), self.matmul_dtype, x_v.device):
            x_v = pad_rows(x_v, bucket_rows(len(x_v)))
        if use_onednn(E, self.matmul_dtype, x_e.device):
            x_e = pad_rows(x_e, bucket_rows(E))
        V = len(x_v)
        if fused:
            segments = EdgeSegments(recv, send, V)
        encode_edges = (lambda: self._run_mlp("edge_encoder", self.edge_encoder, x_e)[:E])
        z_v = self._run_mlp("node_encoder", self.node_encoder, x_v)
        h = z_v.float()
        if self.cache_edge_encoding:
            z_e = None if self.fold else encode_edges()
            if split:
                edge_const = self._edge_const(x_e, z_e)[:E]   # (E, H), fixed for all L steps
                if fused:
                    segments.set_edge_term(edge_const)
        node_const = self._block("P_v", self.node_propagator, 0, z_v, bias=True) if split else None
        for _ in range(self.steps):
            if not self.cache_edge_encoding:
                z_e = None if self.fold else encode_edges()
                if split:
                    edge_const = self._edge_const(x_e, z_e)[:E]
                    if fused:
                        segments.set_edge_term(edge_const)
            H = h.shape[1]
            if fused:
                # Per-node products, gathered per edge: V*H^2 instead of E*H^2 multiply-adds;
                # the three terms of each message are summed in one gather pass.
                nodes = self._node_products(h)                     # [W_r h | W_s h | W_v1 h]
                m = segments.gather_sum(nodes[:, :2 * H]).relu_()
                agg = segments.sum_per_receiver(m)
                own = nodes[:, 2 * H:]
            elif split:
                m = self._block("P_e", self.edge_propagator, 1, h).index_select(0, recv)
                m += edge_const
                m += self._block("P_e", self.edge_propagator, 2, h).index_select(0, send)
                m = m.relu_()
                agg = m.new_zeros(V, H).index_add_(0, recv, m)
                own = self._block("P_v", self.node_propagator, 1, h)
            else:
                m = self._full("P_e", self.edge_propagator, [z_e.to(h.dtype), h[recv], h[send]])
                agg = m.new_zeros(V, H).index_add_(0, recv, m)
            if split:
                u = node_const + own
                u += self._block("P_v", self.node_propagator, 2, agg)
                h = u.relu_() + h
            else:
                h = self._full("P_v", self.node_propagator, [z_v.to(h.dtype), h, agg]) + h
        return self._run_mlp("decoder", self.decoder, h[:n_out]).float()


def sort_by_receiver(recv: torch.Tensor, send: torch.Tensor, x_e: torch.Tensor):
    """Edges (recv, send (E,), features (E, F_e)) reordered by receiver (stable); returned
    unchanged when already sorted, as ``build_graph`` makes them. The network's output
    does not depend on the edge order (messages are summed)."""
    if len(recv) < 2 or bool((recv[1:] >= recv[:-1]).all()):
        return recv, send, x_e
    order = torch.argsort(recv, stable=True)
    return recv[order], send[order], x_e[order]


class EdgeSegments:
    """Gathers and sums over receiver-sorted edges as ``embedding_bag`` passes (inference).

    ``embedding_bag(mode="sum")`` reads the rows named by each bag and writes their sum:
    one pass where index_select + add + index_select + add + index_add make five (and
    allocate four (E, H) buffers). recv, send (E,) sorted by receiver; V nodes.
    """

    def __init__(self, recv: torch.Tensor, send: torch.Tensor, V: int):
        E = len(recv)
        self.E, self.V = E, V
        ar = torch.arange(E, device=recv.device)
        # Table rows: [E edge rows | node v's W_r h at E + 2v, its W_s h at E + 2v + 1].
        self.bags = torch.stack([ar, E + 2 * recv, E + 2 * send + 1], dim=1)   # (E, 3)
        self.edge_ids = ar
        counts = torch.bincount(recv, minlength=V)
        self.offsets = torch.cumsum(counts, 0) - counts                         # (V,) first edge of v
        self._table: torch.Tensor | None = None

    def set_edge_term(self, edge_term: torch.Tensor) -> None:
        """The per-edge term (E, H) of every message until the next call (W_e z_e + b);
        kept in float32 whatever its dtype."""
        if self._table is None:
            self._table = edge_term.new_empty(self.E + 2 * self.V, edge_term.shape[1], dtype=torch.float32)
        self._table[:self.E] = edge_term   # converts to float32 while copying

    def gather_sum(self, node_terms: torch.Tensor) -> torch.Tensor:
        """edge_term + node_terms[recv, :H] + node_terms[send, H:]: (E, H) float32.

        node_terms (V, 2H). The table is allocated once; only its node rows are refilled.
        """
        table = self._table
        table[self.E:].view(self.V, -1).copy_(node_terms)
        return nn.functional.embedding_bag(self.bags, table, mode="sum")

    def sum_per_receiver(self, m: torch.Tensor) -> torch.Tensor:
        """Sum of the messages m (E, H) of each receiver: (V, H), zeros where none arrive."""
        if self.E == 0:
            return m.new_zeros(self.V, m.shape[1])
        return nn.functional.embedding_bag(self.edge_ids, m, self.offsets, mode="sum")
