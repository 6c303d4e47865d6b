"""Radius graphs over packed point sets, and connected components.

Glossary: N free points (the matter the model predicts), S actuated-shape points
(containers, pushers: states known), V = N + S graph nodes ordered [free, shape],
E edges, B samples packed into one graph (``batch`` vectors give each point's sample).

Edges point from a sender to a receiver. Receivers are free points only: shape states
are known, so nothing needs to be predicted for them; they only send (momentum
passing). Two edge kinds:

- free -> free within ``radius`` (no self edges),
- shape -> free within ``shape_radius`` (default ``radius``: the reach at which a falling
  point sees the floor it lands on within one step).

Each receiver keeps at most ``max_neighbours`` senders per kind (the nearest ones), so
memory is bounded however dense a cloud gets. Everything is vectorised over points;
the only Python loops run over samples of a batch and over row chunks of large sets.

``build_coarse_graph`` adds a second, coarser level: the free points of a sample are
pooled into cubic cells (a voxel grid anchored at the sample's lowest free point, so
shifting a scene shifts its cells), each occupied cell is one coarse node at its points'
centroid, and coarse nodes within reach of each other are linked. Edges exist only
between occupied cells: a message on this level travels through the matter, one cell
per step, not through empty space.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

# Receiver rows per distance block: bounds the (rows, senders) matrix for large clouds
# (1024 rows built the 5000-node graph faster than 2048 on the 2-core machine).
_ROW_CHUNK = 1024


@dataclass
class Graph:
    """Edges over V = n_free + n_shape nodes (free first). recv, send: (E,) int64."""

    recv: torch.Tensor
    send: torch.Tensor
    n_free: int
    n_shape: int

    @property
    def n_edges(self) -> int:
        return int(self.recv.numel())

    def avg_neighbours(self) -> float:
        """Mean number of senders per free point (0 for an empty cloud)."""
        return self.n_edges / self.n_free if self.n_free else 0.0


def squared_distances(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(R, Q) squared distances between a (R, 3) and b (Q, 3), from one matrix product.

    Both sets are first centred on a's mean, so the rounding error of |a|^2 + |b|^2 - 2 a.b
    stays relative to the extent of the points, not to their distance from the origin (a
    scene far from the origin gets the same graph as the same scene near it).
    """
    centre = a.mean(0) if len(a) else a.new_zeros(3)
    a, b = a - centre, b - centre
    d2 = torch.addmm((b * b).sum(1)[None], a, b.T, alpha=-2.0)
    d2 += (a * a).sum(1, keepdim=True)
    return d2.clamp_(min=0.0)


def radius_neighbours(recv_pos: torch.Tensor, send_pos: torch.Tensor, radius: float, max_neighbours: int,
                      exclude_self: bool = False, split_at: int | None = None,
                      split_radius: float | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Pairs (i, j) with |recv_pos[i] - send_pos[j]| <= radius, at most ``max_neighbours``
    nearest j per i.

    recv_pos (R, 3), send_pos (Q, 3) of one sample. ``exclude_self`` drops i == j (the
    receivers are the first R senders). ``split_at`` s makes senders [0, s) and [s, Q) two
    kinds, each capped at ``max_neighbours`` on its own; ``split_radius`` (default
    ``radius``) is the reach of the second kind. Returns (recv index (E,), send index
    (E,)), sorted by i, then j. Only receivers with more senders in reach than the cap pay
    for a top-k (with the paper's density, a few per cent of them).
    """
    dev = recv_pos.device
    empty = torch.zeros(0, dtype=torch.long, device=dev)
    R, Q = len(recv_pos), len(send_pos)
    if R == 0 or Q == 0 or max_neighbours <= 0:
        return empty, empty
    r2 = float(radius) ** 2
    kinds = [(0, Q, r2)] if split_at is None else [
        (0, split_at, r2), (split_at, Q, float(radius if split_radius is None else split_radius) ** 2)]
    out_r, out_s = [], []
    for start in range(0, R, _ROW_CHUNK):
        d2 = squared_distances(recv_pos[start:start + _ROW_CHUNK], send_pos)
        if exclude_self:
            # An infinite self distance is never within the radius nor among the k nearest.
            d2[torch.arange(len(d2), device=dev), torch.arange(start, start + len(d2), device=dev)] = float("inf")
        within = torch.empty_like(d2, dtype=torch.bool)
        for c0, c1, reach2 in kinds:
            within[:, c0:c1] = d2[:, c0:c1] <= reach2
        for c0, c1, reach2 in kinds:
            k = min(max_neighbours, c1 - c0)
            if k == c1 - c0:
                continue
            crowded = (within[:, c0:c1].sum(1) > k).nonzero().squeeze(1)
            if len(crowded):
                # Cap: of each crowded receiver keep only its k nearest senders of this kind.
                dist, cols = d2[crowded, c0:c1].topk(k, dim=1, largest=False)
                keep = torch.zeros(len(crowded), c1 - c0, dtype=torch.bool, device=dev)
                within[crowded, c0:c1] = keep.scatter_(1, cols, dist <= reach2)
        ri, s = within.nonzero(as_tuple=True)
        out_r.append(ri + start)
        out_s.append(s)
    return torch.cat(out_r), torch.cat(out_s)


def _sample_slices(batch: torch.Tensor, n_samples: int) -> list[tuple[int, int]]:
    """(start, stop) of each sample in a packed, sample-sorted ``batch`` vector."""
    counts = torch.bincount(batch, minlength=n_samples).tolist() if batch.numel() else [0] * n_samples
    starts = np.concatenate([[0], np.cumsum(counts)]).astype(int)
    return [(int(starts[b]), int(starts[b + 1])) for b in range(n_samples)]


def build_graph(free_pos: torch.Tensor, free_batch: torch.Tensor, shape_pos: torch.Tensor,
                shape_batch: torch.Tensor, radius: float, max_neighbours: int, n_samples: int,
                shape_radius: float | None = None) -> Graph:
    """The dynamics graph of a packed batch.

    free_pos (N, 3), free_batch (N,) sample of each free point (sorted); shape_pos (S, 3),
    shape_batch (S,) likewise. Node v < N is free point v, node N + s is shape point s.
    Each free point gets at most ``max_neighbours`` free senders within ``radius`` and as
    many shape senders within ``shape_radius`` (default ``radius``). Edges are sorted by
    receiver (the network sums messages per receiver as contiguous segments).
    """
    N, S = len(free_pos), len(shape_pos)
    recv, send = [], []
    free_sl = _sample_slices(free_batch, n_samples)
    shape_sl = _sample_slices(shape_batch, n_samples)
    with torch.no_grad():  # indices only; no gradient flows through the graph structure
        for (f0, f1), (s0, s1) in zip(free_sl, shape_sl):
            if f1 == f0:
                continue
            # One distance block per sample, senders [free | shape], each kind capped alone:
            # edges come out sorted by receiver, free senders before shape senders.
            senders = torch.cat([free_pos[f0:f1], shape_pos[s0:s1]])
            r, s = radius_neighbours(free_pos[f0:f1], senders, radius, max_neighbours, exclude_self=True,
                                     split_at=f1 - f0 if s1 > s0 else None, split_radius=shape_radius)
            recv += [r + f0]
            send += [torch.where(s < f1 - f0, s + f0, s - (f1 - f0) + N + s0)]
    dev = free_pos.device

    def cat(xs: list[torch.Tensor]) -> torch.Tensor:
        return torch.cat(xs) if xs else torch.zeros(0, dtype=torch.long, device=dev)

    return Graph(recv=cat(recv), send=cat(send), n_free=N, n_shape=S)


@dataclass
class CoarseGraph:
    """The free points pooled into C occupied cells, and edges between cells.

    cluster (N,) int64 cell of each free point (0..C-1, cells of one sample contiguous,
    samples in order); centre (C, 3) the cells' centroids, metres; batch (C,) sample of each
    cell; recv, send (E_c,) int64 cell indices, sorted by receiver; cell: the cell size, m.
    """

    cluster: torch.Tensor
    centre: torch.Tensor
    batch: torch.Tensor
    recv: torch.Tensor
    send: torch.Tensor
    cell: float

    @property
    def n_clusters(self) -> int:
        return len(self.centre)

    def edge_features(self) -> torch.Tensor:
        """(E_c, 4): the receiver's centroid minus the sender's, in cells, and its length."""
        rel = (self.centre[self.recv] - self.centre[self.send]) / self.cell
        dist = (rel * rel).sum(-1, keepdim=True).add(1e-12).sqrt()
        return torch.cat([rel, dist], dim=1)


def build_coarse_graph(free_pos: torch.Tensor, free_batch: torch.Tensor, n_samples: int, cell: float,
                       reach: float, max_neighbours: int = 26) -> CoarseGraph:
    """Cells of size ``cell`` over free_pos (N, 3) (free_batch (N,) sorted sample index) and
    edges between cells whose centroids lie within ``reach`` metres (at most
    ``max_neighbours`` nearest per cell; 26 is a cell's full ring of neighbours)."""
    dev = free_pos.device
    with torch.no_grad():
        pos = free_pos.detach()
        if len(pos) == 0:
            empty = torch.zeros(0, dtype=torch.long, device=dev)
            return CoarseGraph(empty, pos.new_zeros(0, 3), empty, empty, empty, float(cell))
        origin = pos.new_full((n_samples, 3), float("inf")).scatter_reduce(
            0, free_batch[:, None].expand(-1, 3), pos, reduce="amin")
        ijk = torch.floor((pos - origin[free_batch]) / float(cell)).long()
        span = int(ijk.max()) + 1
        # One integer per (sample, cell), the sample most significant: unique's sorted
        # order keeps each sample's cells contiguous and the samples in order.
        key = ((free_batch * span + ijk[:, 0]) * span + ijk[:, 1]) * span + ijk[:, 2]
        keys, cluster = torch.unique(key, return_inverse=True)
        C = len(keys)
        count = pos.new_zeros(C).index_add(0, cluster, pos.new_ones(len(pos)))
        centre = pos.new_zeros(C, 3).index_add(0, cluster, pos) / count[:, None]
        batch = torch.div(keys, span ** 3, rounding_mode="floor")
        graph = build_graph(centre, batch, centre.new_zeros(0, 3), batch.new_zeros(0), reach, max_neighbours,
                            n_samples)
    return CoarseGraph(cluster=cluster, centre=centre, batch=batch, recv=graph.recv, send=graph.send,
                       cell=float(cell))


def connected_components(pos: torch.Tensor, batch: torch.Tensor, radius: float) -> torch.Tensor:
    """Component label (N,) int64 of points linked by chains of pairs within ``radius``.

    pos (N, 3), batch (N,): points of different samples are never linked. Labels are
    0..C-1 over the whole batch. Used to split a rigid class into separate bodies.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components as cc

    N = len(pos)
    if N == 0:
        return torch.zeros(0, dtype=torch.long, device=pos.device)
    pos = pos.detach()
    n_samples = int(batch.max()) + 1
    rows, cols = [], []
    for f0, f1 in _sample_slices(batch, n_samples):
        r, s = radius_neighbours(pos[f0:f1], pos[f0:f1], radius, max_neighbours=N, exclude_self=False)
        rows.append(r + f0)
        cols.append(s + f0)
    r = torch.cat(rows).cpu().numpy()
    c = torch.cat(cols).cpu().numpy()
    adj = coo_matrix((np.ones(len(r), dtype=np.int8), (r, c)), shape=(N, N))
    _, labels = cc(adj, directed=False)
    return torch.as_tensor(labels, dtype=torch.long, device=pos.device)


