"""Time of one dynamics rollout step (graph build + features + network) on the CPU.

    python -m benchmarks.bench_dynamics [--sizes 300 700 2000 5000] [--repeats 15] [--threads 2] [--compile]
    python -m benchmarks.bench_dynamics --profile 300 --threads 1     # where the default step's time goes

A synthetic FluidPour-like scene: 80 % of the nodes are free points in a cube whose
density gives about 25 neighbours within delta (the paper's 20-30), 20 % are shape points
on a plate beneath it; the paper's network (hidden 150, 3-layer encoders, L = 2).
Prints, per size, the median over ``--repeats`` runs of: the graph build alone; the
whole step with both exact speed-ups (split edge linear + edge encoding once, "step");
the whole step with each speed-up switched off (ratio to "step" in brackets); with
encoders ending linear so W_e folds into Q_e ("linear_end", another architecture); and
"step" with a bfloat16 network ("bf16"), and both ("linear_end_bf16"); with ``--compile``, "step" with
``torch.compile(network, dynamic=True)`` ("compiled"). Timings are inference (no
gradient). Shared machines: the load average is printed with the table.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from functools import partial

import torch

from intphys.dynamics.graph import build_graph
from intphys.dynamics.physics import ParticleSimulator

DELTA = 0.04            # FluidPour: 0.2 paper units x 0.2 m
TARGET_NEIGHBOURS = 25
VARIANTS = {            # name: network switches
    "default": {},
    "no_split": {"split_edge_linear": False},
    "no_cache": {"cache_edge_encoding": False},
    "neither": {"split_edge_linear": False, "cache_edge_encoding": False},
    "linear_end": {"encoder_final_relu": False},     # encoders end linear: W_e folds into Q_e
}


def make_scene(n_nodes: int, seed: int = 0):
    """Free points (0.8 n, 3), shape window (n_s + 1, 0.2 n, 3) for ``n_nodes`` nodes."""
    g = torch.Generator().manual_seed(seed)
    n_free = int(0.8 * n_nodes)
    n_shape = n_nodes - n_free
    # Uniform density rho with rho * 4/3 pi delta^3 = target neighbours.
    rho = TARGET_NEIGHBOURS / (4.0 / 3.0 * torch.pi * DELTA ** 3)
    side = (n_free / rho) ** (1.0 / 3.0)
    free = torch.rand(n_free, 3, generator=g) * side
    plate = torch.rand(n_shape, 3, generator=g) * torch.tensor([side, side, 0.0]) - torch.tensor([0, 0, 0.01])
    window = torch.stack([plate + 0.003 * k * torch.tensor([1.0, 0, 0]) for k in range(4)])
    return free, window


def make_simulator(switches: dict) -> ParticleSimulator:
    torch.manual_seed(0)
    net = {"_target_": "intphys.dynamics.network.EncodePropagateDecode", "hidden": 150, "steps": 2,
           "encoder_layers": 3, **switches}
    return ParticleSimulator(classes=["background", "fluid", "container"], materials=["fluid"], n_history=3,
                             radius=DELTA, max_neighbours=32, network=net, vel_scale=0.005,
                             bounds=[[-5.0, -5.0, -5.0], [5.0, 5.0, 5.0]]).eval()


def step_fn(sim: ParticleSimulator, free: torch.Tensor, window: torch.Tensor):
    """One rollout step of ``sim`` from zero history on the scene, as a no-argument call."""
    zeros = torch.zeros(len(free), dtype=torch.long)
    shape_batch = torch.zeros(window.shape[1], dtype=torch.long)
    return partial(sim.step, sim.init_state(free, zeros, zeros), window, shape_batch, 1)


def median_time(fn, repeats: int) -> float:
    fn()  # warm-up (allocator, lazy init)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


_COMPILED: dict = {}


def compiled_simulator() -> ParticleSimulator:
    """The default simulator with ``torch.compile(network, dynamic=True)``; compiled once
    (the first step pays the compile time, reported separately), reused for every size."""
    if "sim" not in _COMPILED:
        sim = make_simulator({})
        sim.network = torch.compile(sim.network, dynamic=True)
        step = step_fn(sim, *make_scene(300))
        t0 = time.perf_counter()
        with torch.no_grad():
            step()
        _COMPILED.update(sim=sim, compile_s=time.perf_counter() - t0)
    return _COMPILED["sim"]


@torch.no_grad()
def bench_size(n_nodes: int, repeats: int, compile_network: bool = False) -> dict:
    free, window = make_scene(n_nodes)
    N = len(free)
    zeros = torch.zeros(N, dtype=torch.long)
    sb = torch.zeros(window.shape[1], dtype=torch.long)
    row = {"nodes": n_nodes}
    for name, switches in VARIANTS.items():
        sim = make_simulator(switches)
        step = step_fn(sim, free, window)
        row[name] = median_time(step, repeats)
        if name in ("default", "linear_end"):
            sim.bf16 = True          # bfloat16 network (AMX / AVX-512 BF16 where the CPU has them)
            row["bf16" if name == "default" else "linear_end_bf16"] = median_time(step, repeats)
    if compile_network:
        row["compiled"] = median_time(step_fn(compiled_simulator(), free, window), repeats)
    g = build_graph(free, zeros, window[-2], sb, DELTA, 32, 1)
    row["graph"] = median_time(lambda: build_graph(free, zeros, window[-2], sb, DELTA, 32, 1), repeats)
    row["edges"] = g.n_edges
    row["avg_neighbours"] = g.avg_neighbours()
    return row


@torch.no_grad()
def profile_step(n_nodes: int, steps: int = 10) -> None:
    """Print torch.profiler's table (self CPU time per operator) for ``steps`` default steps."""
    from torch.profiler import ProfilerActivity, profile

    step = step_fn(make_simulator({}), *make_scene(n_nodes))
    for _ in range(3):
        step()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(steps):
            step()
    print(f"default step, {n_nodes} nodes, {steps} steps, {torch.get_num_threads()} threads")
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=12))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[300, 700, 2000, 5000])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")
    ap.add_argument("--compile", action="store_true", help="add a torch.compile column (compiles once)")
    ap.add_argument("--profile", type=int, default=None, metavar="NODES",
                    help="instead of the table: profile the default step at NODES nodes")
    args = ap.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.profile:
        profile_step(args.profile)
        return
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, {os.cpu_count()} CPUs, "
          f"load average {load:.2f}, median of {args.repeats}")
    cols = ["no_split", "no_cache", "neither", "linear_end", "bf16", "linear_end_bf16"] + (["compiled"] if args.compile else [])
    print("| nodes | edges | avg neighbours | graph (ms) | step (ms) | "
          + " | ".join(f"{c} (ms, x step)" for c in cols) + " |")
    print("|" + "---|" * (5 + len(cols)))
    for n in args.sizes:
        r = bench_size(n, args.repeats if n <= 2000 else max(3, args.repeats // 3), args.compile)
        cells = [f"{1e3 * r[c]:.2f} ({r[c] / r['default']:.2f}x)" for c in cols]
        print(f"| {n} | {r['edges']} | {r['avg_neighbours']:.1f} | {1e3 * r['graph']:.2f} | "
              f"{1e3 * r['default']:.2f} | " + " | ".join(cells) + " |", flush=True)
    if args.compile:
        print(f"torch.compile: {_COMPILED['compile_s']:.1f} s once (first step), not in the table")


if __name__ == "__main__":
    main()
