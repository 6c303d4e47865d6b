"""The physics wrapper: features from history, radius graph, normalisation, integration, rollout.

Glossary: B samples packed in a batch, N free points (fluid, cube, grain points that the
model predicts), S actuated-shape points (containers, pusher; their states are known),
n_s history length (``n_history``), H rollout horizon, T_s = n_s + H shape frames,
F_v / F_e node / edge feature sizes. Positions are metres, velocities are displacements
per frame (metres/frame) divided by ``vel_scale``.

Node types: one per free material present in the scene (``materials``, e.g. [fluid,
rigid]) plus one for shape points: the one-hot is ``len(materials) + 1`` long, so a
scene never carries a slot for matter it lacks.

Node features (F_v = 3 n_s + types): the n_s most recent velocities and the type one-hot.
- Shape points carry their true velocities. The most recent one is the move into the
  frame being predicted (the shape is actuated: its next state is the action), so the
  window for predicting frame t+1 is v_{t+2-n_s} .. v_{t+1}, with v_k = s_k - s_{k-1}.
- Free points have no correspondence between inferred frames, so a rollout starts them
  with all-zero history (momentum passing: motion reaches them through the shape edges).
  **Choice:** during a rollout each predicted point keeps its *own predicted* history
  (the displacements the model gave it), since the prediction does have correspondence.
  Training rolls out the same way, so train and test see the same kind of history.
  ``init_history`` lets a ground-truth-particle baseline start from observed velocities.

Edge features (F_e = 4 + 2 types): relative position (receiver - sender) / delta, its
length / delta, and both type one-hots. ``shape_pose`` says where a shape point sits in
the graph (its edges and relative positions) for the step t -> t+1: ``current`` at its
pose of frame t (DPI-Net), ``next`` at its pose of frame t+1, which is known (the action).
With ``next`` the free points the shape reaches in this step get its edges (a pusher
moves up to 3 cm a step at small scale, the radius is 2.1 cm); on GranularPush's
ground-truth-particle baseline it bought nothing (docs/dynamics.md). No absolute
position enters anywhere, so shifting the whole scene shifts the prediction
(translation equivariance).

Integration (semi-implicit Euler, as learned simulators do): the decoder outputs a
normalised acceleration a, and x_{t+1} = x_t + v_t + acc_scale * a with v_t the point's
most recent velocity (the last history entry). Inertia is built in, so the network
only learns the *change* of motion (gravity, contact, pressure); with the earlier
x_{t+1} = x_t + vel_scale * output it had to reproduce each point's velocity from its
history every step, and the pour was never learned (docs/dynamics.md). ``acc_scale``
is by default g dt^2, the velocity change gravity gives in one step (a physical unit
known without looking at the data), or the training data's RMS acceleration
(``dynamics.acceleration_unit=data``, stage.py); ``gravity`` optionally adds the known
gravity to a. For
rigid materials the displacements of each body are projected on a rigid motion
(``rigid.py``); positions are clamped into the scene bounds (the velocity along a
clamped axis becomes 0) and the clamped count is reported.

With a cell level in the network (``network.coarse_steps`` > 0) the free points are also
pooled into cubic cells of ``coarse_cell`` metres (default 2 ``radius``) at their frame-t
positions, cells whose centroids lie within 2 cells are linked (graph.py,
``build_coarse_graph``): a cell's centroid is at most two cells from a face, edge or corner
neighbour's.

``integrator="first_order"`` drops the built-in inertia: x_{t+1} = x_t + vel_scale * a,
the output is the step's displacement (the history still enters as a feature). For
matter whose motion friction stops within a step once the pusher stops (GranularPush's
grains move 0.4 mm in the step the plate lifts) the second-order form has to learn to
cancel each grain's own velocity; on GranularPush's oracle the first-order form scored as
the default (docs/dynamics.md, "Where the late error comes from"). Normalised inputs and
outputs are clipped to ``+-feature_clip`` so that extreme inputs (huge shape
velocities) give a finite, bounded result.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import torch
from hydra.utils import instantiate
from torch import nn

from intphys.dynamics.graph import build_coarse_graph, build_graph, connected_components
from intphys.dynamics.rigid import rigid_projection
from intphys.shared.config import BOUNDS_GRADIENTS, INTEGRATORS, SHAPE_POSES
from intphys.shared.materials import class_materials


@dataclass
class FreeState:
    """State of the free points of a packed batch during a rollout.

    pos (N, 3) metres; hist (N, n_s, 3) normalised velocities, oldest first;
    kind (N,) material index; batch (N,) sample index (sorted); body (N,) rigid-body
    label (-1 for non-rigid points).
    """

    pos: torch.Tensor
    hist: torch.Tensor
    kind: torch.Tensor
    batch: torch.Tensor
    body: torch.Tensor


@dataclass
class StepInfo:
    """What a step or rollout reports: edges, neighbours, points clamped into the bounds."""

    n_edges: list[int] = field(default_factory=list)
    n_free: list[int] = field(default_factory=list)
    n_clamped: int = 0

    @property
    def avg_neighbours(self) -> float:
        nodes = sum(self.n_free)
        return sum(self.n_edges) / nodes if nodes else 0.0


class ParticleSimulator(nn.Module):
    """Learned simulator over free points pushed by known shapes.

    Args:
        classes: dataset class names (index = class id); maps class ids to materials.
        materials: free materials present in the scene (sizes the type one-hot).
        n_history: n_s, velocities per node.
        radius: neighbour threshold delta, metres.
        max_neighbours: cap on senders per receiver and edge kind.
        network: config of the graph network (``_target_`` + kwargs); its input and
            output sizes are filled in here from the scene.
        vel_scale: metres per frame of one normalised velocity unit.
        acc_scale: metres per frame^2 of one normalised acceleration unit (g dt^2).
        bounds: [[xmin, ymin, zmin], [xmax, ymax, zmax]] scene bounds, metres.
        rigid_link_radius: points of a rigid material closer than this (chains) form
            one body; default ``radius``.
        shape_spacing: voxel size used to thin shape surface points, metres.
        feature_clip: bound on normalised inputs and outputs.
        gravity: a known acceleration (3,) in normalised units (with ``acc_scale`` = g dt^2,
            [0, 0, -1] is gravity) added to the network's output for every free point:
            unsupported matter falls without having to learn it, and the network learns
            the support (containers, pusher, neighbours) instead. None: no prior.
        frame_stride: the episode frames one step spans (1: every frame); the caller
            feeds shapes at frames 0, s, 2s, ... and reads predictions at those frames.
            ``vel_scale`` and ``acc_scale`` are per step.
        shape_velocities: shape points carry their velocities (momentum passing). False
            zeroes them (the no-momentum ablation): shapes still send edges, with
            positions and type only, so motion reaches the matter by contact alone.
        shape_pose: ``current`` (frame t) or ``next`` (frame t+1): the shape pose that
            builds the edges and relative positions of the step t -> t+1 (module docstring).
        boundary_features: every node also carries its distance to each of the six walls of
            the scene bounds, in units of ``radius`` and clipped at 1 (GNS's boundary
            feature): the table a pile rests on is such a wall, and without it a point
            only meets it when the position clamp stops it.
        shape_radius: reach of the shape -> free edges, metres (default ``radius``). A
            liquid falling 2.8 m/s covers 37 cm in a FluidPour step of 0.133 s, against
            a radius of 8 cm: it meets the target's floor only after passing it. Edge
            features stay in units of ``radius``.
        bounds_gradient: ``none``: the clamp into the bounds passes no gradient along a
            clamped axis, so a prediction that overshoots the table (or falls through a
            container onto it) is never told how far it overshot; ``straight_through``:
            the forward pass still clamps, the backward pass treats the clamp as the
            identity, so the loss against targets inside the bounds reaches the
            displacement that overshot. Only training sees a difference.
        integrator: ``second_order`` (x + v + acc_scale a) or ``first_order`` (x + vel_scale
            a; module docstring). ``gravity`` must be None with ``first_order``.
        coarse_cell: cell size of the network's cell level, metres (default 2 ``radius``;
            used only with ``network.coarse_steps`` > 0).
    The constructor arguments are kept in ``self.config`` (plain values) so a checkpoint
    can rebuild the module; ``vel_scale``, ``acc_scale``, ``radius`` and ``bounds`` are
    also buffers.
    """

    def __init__(self, classes: Sequence[str], materials: Sequence[str], n_history: int, radius: float,
                 max_neighbours: int, network: Mapping, vel_scale: float, acc_scale: float,
                 bounds: Sequence[Sequence[float]],
                 rigid_link_radius: float | None = None, shape_spacing: float | None = None,
                 feature_clip: float = 100.0, gravity: Sequence[float] | None = None, frame_stride: int = 1,
                 shape_velocities: bool = True, shape_pose: str = "current", boundary_features: bool = False,
                 shape_radius: float | None = None, bounds_gradient: str = "none",
                 integrator: str = "second_order", coarse_cell: float | None = None):
        super().__init__()
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator={integrator!r}; allowed: {', '.join(INTEGRATORS)}")
        if integrator == "first_order" and gravity is not None:
            raise ValueError("integrator='first_order' predicts displacements: a gravity prior has no place there")
        if n_history < 1:
            raise ValueError(f"n_history={n_history}; allowed: an integer >= 1")
        if bounds_gradient not in BOUNDS_GRADIENTS:
            raise ValueError(f"bounds_gradient={bounds_gradient!r}; allowed: {', '.join(BOUNDS_GRADIENTS)}")
        if shape_pose not in SHAPE_POSES:
            raise ValueError(f"shape_pose={shape_pose!r}; allowed: {', '.join(SHAPE_POSES)}")
        self.config = {
            "classes": list(classes), "materials": list(materials), "n_history": int(n_history),
            "radius": float(radius), "max_neighbours": int(max_neighbours), "network": {**network},
            "vel_scale": float(vel_scale), "acc_scale": float(acc_scale), "bounds": [list(map(float, b)) for b in bounds],
            "rigid_link_radius": None if rigid_link_radius is None else float(rigid_link_radius),
            "shape_spacing": None if shape_spacing is None else float(shape_spacing),
            "feature_clip": float(feature_clip),
            "gravity": None if gravity is None else [float(g) for g in gravity],
            "frame_stride": int(frame_stride),
            "shape_velocities": bool(shape_velocities),
            "shape_pose": shape_pose,
            "boundary_features": bool(boundary_features),
            "shape_radius": None if shape_radius is None else float(shape_radius),
            "bounds_gradient": bounds_gradient,
            "integrator": integrator,
            "coarse_cell": None if coarse_cell is None else float(coarse_cell),
        }
        self.integrator = integrator
        self.bounds_gradient = bounds_gradient
        # -1: the shape's pose of frame t+1 in the (n_s + 1)-frame window; -2: of frame t.
        self._pose_index = -1 if shape_pose == "next" else -2
        if int(frame_stride) < 1:
            raise ValueError(f"frame_stride={frame_stride}; allowed: an integer >= 1")
        self.frame_stride = int(frame_stride)
        self.shape_velocities = bool(shape_velocities)
        self.materials = list(materials)
        self.n_history = int(n_history)
        self.max_neighbours = int(max_neighbours)
        self.shape_radius = float(shape_radius) if shape_radius is not None else None
        self.n_types = len(self.materials) + 1
        self.shape_type = len(self.materials)
        self.rigid_type = self.materials.index("rigid") if "rigid" in self.materials else None
        self.rigid_link_radius = float(rigid_link_radius or radius)
        self.shape_spacing = float(shape_spacing) if shape_spacing else 0.5 * float(radius)
        self.feature_clip = float(feature_clip)
        self.boundary_features = bool(boundary_features)
        self.node_in = 3 * self.n_history + self.n_types + (6 if self.boundary_features else 0)
        self.edge_in = 4 + 2 * self.n_types
        net_cfg = {k: v for k, v in dict(network).items() if k != "_partial_"}
        self.network = instantiate(net_cfg, node_in=self.node_in, edge_in=self.edge_in, out=3)
        if coarse_cell is not None and not coarse_cell > 0:
            raise ValueError(f"coarse_cell={coarse_cell}; allowed: a length > 0 (metres) or None")
        self.coarse_cell = float(coarse_cell) if coarse_cell is not None else 2.0 * float(radius)
        self.register_buffer("vel_scale", torch.tensor(float(vel_scale)))
        self.register_buffer("acc_scale", torch.tensor(float(acc_scale)))
        self.register_buffer("gravity", torch.tensor(gravity if gravity is not None else [0.0, 0.0, 0.0],
                                                     dtype=torch.float32))
        self.register_buffer("radius", torch.tensor(float(radius)))
        self.register_buffer("bounds", torch.tensor(self.config["bounds"], dtype=torch.float32))
        self.register_buffer("kind_of_class", torch.tensor(class_materials(classes, self.materials)))
        self.register_buffer("_eye", torch.eye(self.n_types), persistent=False)

    @property
    def bf16(self) -> bool:
        """Runtime switch (not saved): the network's matrix products in bfloat16 (fast on
        CPUs with AMX / AVX-512 BF16); features, sums and integration stay float32."""
        return self.network.matmul_dtype == torch.bfloat16

    @bf16.setter
    def bf16(self, on: bool) -> None:
        self.network.matmul_dtype = torch.bfloat16 if on else torch.float32

    @classmethod
    def from_config(cls, config: Mapping) -> ParticleSimulator:
        return cls(**copy.deepcopy(dict(config)))

    # ---- state ---------------------------------------------------------------------

    def init_state(self, pos: torch.Tensor, kind: torch.Tensor, batch: torch.Tensor,
                   hist: torch.Tensor | None = None) -> FreeState:
        """Rollout start: pos (N, 3), kind (N,) material index, batch (N,) sorted sample
        index, hist (N, n_s, 3) metres/frame or None for all-zero history."""
        N = len(pos)
        if hist is None:
            hist = pos.new_zeros(N, self.n_history, 3)
        else:
            hist = hist / self.vel_scale
        body = torch.full((N,), -1, dtype=torch.long, device=pos.device)
        if self.rigid_type is not None:
            rigid = kind == self.rigid_type
            if rigid.any():
                body[rigid] = connected_components(pos[rigid], batch[rigid], self.rigid_link_radius)
        return FreeState(pos=pos, hist=hist, kind=kind, batch=batch, body=body)

    # ---- features --------------------------------------------------------------------

    def node_features(self, hist: torch.Tensor, types: torch.Tensor, pos: torch.Tensor | None = None) -> torch.Tensor:
        """hist (V, n_s, 3) normalised velocities, types (V,), pos (V, 3) metres (needed
        with ``boundary_features``) -> (V, F_v)."""
        h = hist.clamp(-self.feature_clip, self.feature_clip).flatten(1)
        if not self.boundary_features:
            return torch.cat([h, self._eye[types]], dim=1)
        if pos is None:
            raise ValueError("boundary_features needs the node positions")
        lo = ((pos - self.bounds[0]) / self.radius).clamp(0.0, 1.0)
        hi = ((self.bounds[1] - pos) / self.radius).clamp(0.0, 1.0)
        return torch.cat([h, self._eye[types], lo, hi], dim=1)

    def edge_features(self, pos: torch.Tensor, types: torch.Tensor, recv: torch.Tensor,
                      send: torch.Tensor) -> torch.Tensor:
        """pos (V, 3), types (V,), recv/send (E,) -> (E, F_e): relative geometry + both types."""
        rel = (pos[recv] - pos[send]) / self.radius
        dist = (rel * rel).sum(-1, keepdim=True).add(1e-12).sqrt()
        return torch.cat([rel, dist, self._eye[types[recv]], self._eye[types[send]]], dim=1)

    # ---- one step --------------------------------------------------------------------

    def step(self, state: FreeState, shape_window: torch.Tensor, shape_batch: torch.Tensor, n_samples: int,
             info: StepInfo | None = None) -> FreeState:
        """Advance one frame.

        shape_window (n_s + 1, S, 3): shape points at frames t+1-n_s .. t+1 (the last is the
        actuated next state); shape_batch (S,) sorted sample index. Returns the state at t+1.
        """
        N = len(state.pos)
        if N == 0:
            return state
        graph = build_graph(state.pos, state.batch, shape_window[self._pose_index], shape_batch, float(self.radius),
                            self.max_neighbours, n_samples, shape_radius=self.shape_radius)
        # Shape points out of every free point's reach send nothing: leaving them out of
        # the network changes no output and saves their encoding and propagation.
        send, used = self._keep_sending_shapes(graph.send, N, shape_window.shape[1])
        window = shape_window[:, used]
        shape_hist = (window[1:] - window[:-1]).permute(1, 0, 2) / self.vel_scale   # (S', n_s, 3)
        if not self.shape_velocities:
            shape_hist = torch.zeros_like(shape_hist)
        types = torch.cat([state.kind, state.kind.new_full((len(used),), self.shape_type)])
        pos_all = torch.cat([state.pos, window[self._pose_index]])
        x_v = self.node_features(torch.cat([state.hist, shape_hist]), types, pos_all)
        x_e = self.edge_features(pos_all, types, graph.recv, send)
        node_batch = torch.cat([state.batch, shape_batch[used]])
        cells = {}
        # getattr: a network without a cell level (benchmarks/pyg_peer.py) keeps the plain call.
        if getattr(self.network, "coarse_steps", 0):
            cells["coarse"] = build_coarse_graph(state.pos, state.batch, n_samples, self.coarse_cell,
                                                 2.0 * self.coarse_cell)
        out = self.network(x_v, x_e, graph.recv, send, n_out=N, batch=node_batch, n_graphs=n_samples, **cells)
        if self.integrator == "first_order":
            disp = out.clamp(-self.feature_clip, self.feature_clip) * self.vel_scale
        else:
            acc = (out.clamp(-self.feature_clip, self.feature_clip) + self.gravity) * self.acc_scale
            vel = state.hist[:, -1].clamp(-self.feature_clip, self.feature_clip) * self.vel_scale
            disp = vel + acc
        if self.rigid_type is not None:
            rigid = state.body >= 0
            if rigid.any():
                disp = disp.clone()
                disp[rigid] = rigid_projection(state.pos[rigid], disp[rigid], state.body[rigid])
        moved = state.pos + disp
        new_pos = torch.maximum(torch.minimum(moved, self.bounds[1]), self.bounds[0])
        hit = new_pos != moved
        if self.bounds_gradient == "straight_through":
            # The clamped value exactly (x - x.detach() is 0), the identity's gradient.
            new_pos = new_pos.detach() + (moved - moved.detach())
        if info is not None:
            info.n_edges.append(graph.n_edges)
            info.n_free.append(N)
            info.n_clamped += int(hit.any(-1).sum())
        # A point stopped by a bound keeps no velocity along that axis (an inelastic wall):
        # its clamped jump is not a velocity to carry on with.
        new_vel = (torch.where(hit, 0.0, new_pos - state.pos) / self.vel_scale)[:, None]
        return replace(state, pos=new_pos, hist=torch.cat([state.hist[:, 1:], new_vel], dim=1))

    @staticmethod
    def _keep_sending_shapes(send: torch.Tensor, n_free: int, n_shape: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Indices of the shape points that send (S',) and ``send`` renumbered to them."""
        is_shape = send >= n_free
        used = torch.unique(send[is_shape]) - n_free
        if n_shape == 0 or len(used) == n_shape:
            return send, torch.arange(n_shape, device=send.device)
        remap = send.new_full((n_shape,), -1)
        remap[used] = torch.arange(len(used), device=send.device)
        return torch.where(is_shape, n_free + remap[(send - n_free).clamp(min=0)], send), used

    def rollout(self, state: FreeState, shape_seq: torch.Tensor, shape_batch: torch.Tensor, n_samples: int,
                horizon: int, info: StepInfo | None = None) -> list[torch.Tensor]:
        """Predict ``horizon`` frames.

        shape_seq (n_s + horizon, S, 3): shape points at frames t0+1-n_s .. t0+horizon.
        Returns a list of ``horizon`` position tensors (N, 3) for frames t0+1 .. t0+horizon.
        """
        return self.advance(state, shape_seq, shape_batch, n_samples, horizon, info)[1]

    def advance(self, state: FreeState, shape_seq: torch.Tensor, shape_batch: torch.Tensor, n_samples: int,
                horizon: int, info: StepInfo | None = None) -> tuple[FreeState, list[torch.Tensor]]:
        """``rollout`` that also returns the state after the last step (to continue from)."""
        if shape_seq.shape[0] < self.n_history + horizon:
            raise ValueError(f"shape_seq has {shape_seq.shape[0]} frames; a rollout of {horizon} steps "
                             f"needs n_history + horizon = {self.n_history + horizon}")
        out = []
        for k in range(horizon):
            state = self.step(state, shape_seq[k:k + self.n_history + 1], shape_batch, n_samples, info)
            out.append(state.pos)
        return state, out
