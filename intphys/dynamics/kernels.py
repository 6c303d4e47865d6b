"""CPU inference kernels of the graph network: the same function as
``EncodePropagateDecode``'s reference forward, faster without autograd.

``infer(net, x_v, x_e, recv, send, n_out)`` is what ``EncodePropagateDecode.forward``
runs when autograd is off (rollouts, evaluation). Four changes leave the function as it is
(tests/dynamics/test_network.py compares them with the reference):

- fused gathers: each message's three terms W_e z_e + b, W_r h_recv, W_s h_send are summed
  in one ``embedding_bag`` pass over a table of edge and node rows, and the sum per
  receiver is a second one over receiver-sorted edges (``EdgeSegments``);
- the node blocks W_r, W_s and P_v's W_h are one (V, 3H) product per step;
- products go to oneDNN's fused linear (bias and ReLU in the same call), on rows padded to
  a few bucket sizes, since oneDNN compiles a kernel for every new row count (``dense``);
- weight blocks (and their bfloat16 copies) are cut once and cached until a parameter
  changes (``WeightCache``); with linear-ending encoders W_e is folded into Q_e's last layer.

``net.matmul_dtype = torch.bfloat16`` runs the products in bfloat16 (AMX / AVX-512 BF16 on
recent CPUs); gathers, sums, residuals and the output stay float32. Not the same
function: close (tested), and the evaluation reports both (``learned_bf16``). On a CPU
without native bfloat16 (``NATIVE_BF16`` false: AVX2-only, e.g. many AMD EPYC) oneDNN
has no bfloat16 inner product at all, and the products fall back to PyTorch's addmm,
which emulates bfloat16 several times slower than float32.

Glossary as in ``network``: V nodes, E edges, H hidden width.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from torch import nn

try:   # oneDNN's fused linear (+ bias + ReLU) for CPU inference; absent from some builds
    _FUSED_LINEAR = torch.ops.mkldnn._linear_pointwise
except (AttributeError, RuntimeError):
    _FUSED_LINEAR = None


def _cpu_has_native_bf16() -> bool:
    """Whether oneDNN runs bfloat16 inner products on this CPU (AVX-512 / AMX). Without
    them its fused linear fails with "could not create a primitive descriptor"."""
    check = getattr(torch.ops.mkldnn, "_is_mkldnn_bf16_supported", None)
    try:
        return _FUSED_LINEAR is not None and check is not None and bool(check())
    except RuntimeError:
        return False


NATIVE_BF16 = _cpu_has_native_bf16()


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
    (CPU, no autograd; bfloat16 where the CPU has it natively, float32 from
    ``ONEDNN_MIN_ROWS`` rows)."""
    if _FUSED_LINEAR is None or device.type != "cpu" or torch.is_grad_enabled():
        return False
    return NATIVE_BF16 if dtype == torch.bfloat16 else rows >= ONEDNN_MIN_ROWS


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


class Kernels:
    """The inference path of one network: its weight cache and the products built on it."""

    def __init__(self):
        self.weights = WeightCache()

    def cast(self, net, key: str, params: Sequence[torch.Tensor],
             make: Callable[[], torch.Tensor] | None = None) -> torch.Tensor:
        """``make()`` (default: the one parameter itself) as a contiguous ``net.matmul_dtype``
        matrix, cached under ``key``."""
        dt = net.matmul_dtype
        make = make or (lambda: params[0])
        return self.weights.get((key, dt), params, lambda: make().to(dt).contiguous())

    def run_mlp(self, net, name: str, seq: nn.Sequential, x: torch.Tensor, layers: int | None = None) -> torch.Tensor:
        """The first ``layers`` linear layers of ``seq`` (all by default) with their ReLUs:
        x (R, K) -> (R, O) in ``matmul_dtype`` (the next product's input dtype)."""
        mods = list(seq)
        linear_at = [i for i, m in enumerate(mods) if isinstance(m, nn.Linear)]
        x = x.to(net.matmul_dtype)
        for i in linear_at[:layers]:
            layer = mods[i]
            relu = i + 1 < len(mods) and isinstance(mods[i + 1], nn.ReLU)
            x = dense(x, self.cast(net, f"{name}.{i}.w", [layer.weight]),
                      self.cast(net, f"{name}.{i}.b", [layer.bias]), relu)
        return x

    def edge_term(self, net, x_e: torch.Tensor) -> torch.Tensor:
        """W_e z_e + b of P_e: (E', H) in ``matmul_dtype``; folded through Q_e's last (linear)
        layer when the encoders end linear."""
        P_e = net.edge_propagator
        if net.encoder_final_relu:
            z_e = self.run_mlp(net, "edge_encoder", net.edge_encoder, x_e)
            w = self.cast(net, "P_e.w0", [P_e.linear.weight], lambda: P_e.weight_part(0))
            return dense(z_e, w, self.cast(net, "P_e.b", [P_e.linear.bias]), relu=False)
        last = net.edge_encoder[-1]
        params = [P_e.linear.weight, P_e.linear.bias, last.weight, last.bias]
        w = self.cast(net, "fold.w", params, lambda: P_e.weight_part(0) @ last.weight)
        b = self.cast(net, "fold.b", params, lambda: P_e.weight_part(0) @ last.bias + P_e.linear.bias)
        return dense(self.run_mlp(net, "edge_encoder", net.edge_encoder, x_e, layers=-1), w, b, relu=False)

    def node_products(self, net, h: torch.Tensor) -> torch.Tensor:
        """[W_r h | W_s h | W_h h] in one product: h (V, H) -> (V, 3H) float32."""
        P_e, P_v = net.edge_propagator, net.node_propagator
        w = self.cast(net, "nodes.w", [P_e.linear.weight, P_v.linear.weight],
                      lambda: torch.cat([P_e.weight_part(1), P_e.weight_part(2), P_v.weight_part(1)]))
        return dense(h.to(net.matmul_dtype), w, None, relu=False).float()

    def infer(self, net, x_v: torch.Tensor, x_e: torch.Tensor, recv: torch.Tensor, send: torch.Tensor,
              n_out: int) -> torch.Tensor:
        """``net``'s function without autograd: (n_out, O) float32 (module docstring)."""
        E = len(recv)
        recv, send, x_e = sort_by_receiver(recv, send, x_e)
        # Padded once here, every product of the encoders and the node side runs on
        # bucket-sized rows (see ``dense``); padded rows are never gathered or decoded.
        if use_onednn(len(x_v), net.matmul_dtype, x_v.device):
            x_v = pad_rows(x_v, bucket_rows(len(x_v)))
        if use_onednn(E, net.matmul_dtype, x_e.device):
            x_e = pad_rows(x_e, bucket_rows(E))
        V = len(x_v)
        segments = EdgeSegments(recv, send, V)
        segments.set_edge_term(self.edge_term(net, x_e)[:E])          # fixed for all L steps
        z_v = self.run_mlp(net, "node_encoder", net.node_encoder, x_v)
        P_v = net.node_propagator
        w_z = self.cast(net, "P_v.w0", [P_v.linear.weight], lambda: P_v.weight_part(0))
        w_agg = self.cast(net, "P_v.w2", [P_v.linear.weight], lambda: P_v.weight_part(2))
        node_term = dense(z_v, w_z, self.cast(net, "P_v.b", [P_v.linear.bias]), relu=False).float()
        h = z_v.float()
        H = h.shape[1]
        for _ in range(net.steps):
            # Per-node products, gathered per edge: V*H^2 instead of E*H^2 multiply-adds;
            # the three terms of each message are summed in one gather pass.
            nodes = self.node_products(net, h)                      # [W_r h | W_s h | W_h h]
            m = segments.gather_sum(nodes[:, :2 * H]).relu_()
            agg = segments.sum_per_receiver(m)
            u = node_term + nodes[:, 2 * H:]
            u += dense(agg.to(net.matmul_dtype), w_agg, None, relu=False).float()
            h = u.relu_() + h
        return self.run_mlp(net, "decoder", net.decoder, h[:n_out]).float()
