"""Time of one dynamics rollout step (graph build + features + network) on the CPU or a GPU.

    python -m benchmarks.bench_dynamics [--sizes 300 700 2000 5000] [--repeats 15] [--threads 2] [--compile]
    python -m benchmarks.bench_dynamics --profile 300 --threads 1     # where the default step's time goes
    python -m benchmarks.bench_dynamics --allocator --threads 2       # what intphys.shared.runtime's setting buys
    python -m benchmarks.bench_dynamics --device cuda                 # the table on a GPU (synchronised timers)

A synthetic FluidPour-like scene: 80 % of the nodes are free points in a cube whose
density gives about 25 neighbours within delta (the paper's 20-30), 20 % are shape points
on a plate beneath it; the paper's network (hidden 150, 3-layer encoders, L = 2).
Every timing is a 10-step rollout divided by 10: the points move, so every step builds a
new graph with its own edge count, as in a real rollout (a benchmark that repeats one
step with fixed sizes hides costs that depend on the shapes, such as oneDNN compiling a
kernel per new row count).

The table gives, per size, the median over ``--repeats`` rollouts of: the graph build
alone (first step); the whole step as the package runs it (float32, every exact speed-up
on, glibc told to keep freed memory: "step"); the same with bfloat16 matrix products
("bf16"); the network's readable reference forward instead of its inference kernels
("reference": the autograd path training runs, ``intphys/dynamics/network.py``, against
``intphys/dynamics/kernels.py``; ratio to "step" in brackets); encoders ending linear so
W_e folds into Q_e ("linear_end", another architecture), also with bfloat16 products; the
per-sample context latent ("context") and the latent with 2 steps on a level of 2-delta
cells ("context_cells", GranularPush's oracle recipe), both of which run the reference
forward; and, for "step" and "bf16", the per-step time of the very first
rollout of the process (oneDNN compiles its kernels for each new row count then). With
``--compile``, "step" with ``torch.compile(network, dynamic=True)`` ("compiled"). Timings
are inference (no gradient). Shared machines: the load average is printed with the table.

"pyg": the same network and weights written with PyTorch Geometric's ``MessagePassing``
(``benchmarks/pyg_peer.py``, checked equal to ours before timing, on a random graph and on
each size's own timed rollout to 1e-4 m; the column is left out when torch_geometric is
not installed: ``pip install -e .[pyg]``).

``--allocator`` measures the glibc setting instead: it cannot be undone in a process, so
child processes with and without it alternate (``--pairs`` of each) and time "step" and
"bf16".
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from functools import partial

import torch

from intphys.dynamics.graph import build_graph
from intphys.dynamics.kernels import NATIVE_BF16
from intphys.dynamics.physics import ParticleSimulator
from intphys.shared.runtime import keep_freed_memory

DELTA = 0.04            # FluidPour: 0.2 paper units x 0.2 m
TARGET_NEIGHBOURS = 25
VARIANTS = {            # name: network arguments
    "default": {},
    "linear_end": {"encoder_final_relu": False},     # encoders end linear: W_e folds into Q_e
    "context": {"global_context": True},              # the per-sample latent (reference forward)
    "context_cells": {"global_context": True, "coarse_steps": 2},   # + the cell level: GranularPush's oracle
}
BF16_TWINS = {"default": "bf16", "linear_end": "linear_end_bf16"}
COLUMNS = ["bf16", "reference", "linear_end", "linear_end_bf16", "context", "context_cells"]


ROLLOUT_STEPS = 10      # steps per timed rollout: the graph changes from step to step


def make_scene(n_nodes: int, seed: int = 0, steps: int = ROLLOUT_STEPS, n_history: int = 3):
    """Free points (0.8 n, 3) and the shape points of a rollout (n_s + steps, 0.2 n, 3): a
    plate beneath them sliding 3 mm per frame."""
    g = torch.Generator().manual_seed(seed)
    n_free = int(0.8 * n_nodes)
    n_shape = n_nodes - n_free
    # Uniform density rho with rho * 4/3 pi delta^3 = target neighbours.
    rho = TARGET_NEIGHBOURS / (4.0 / 3.0 * torch.pi * DELTA ** 3)
    side = (n_free / rho) ** (1.0 / 3.0)
    free = torch.rand(n_free, 3, generator=g) * side
    plate = torch.rand(n_shape, 3, generator=g) * torch.tensor([side, side, 0.0]) - torch.tensor([0, 0, 0.01])
    shapes = torch.stack([plate + 0.003 * k * torch.tensor([1.0, 0, 0]) for k in range(n_history + steps)])
    return free, shapes


DEVICE = torch.device("cpu")   # --device


def synchronize() -> None:
    """Wait for queued GPU work, so that a timer measures it (no-op on the CPU)."""
    if DEVICE.type == "cuda":
        torch.cuda.synchronize(DEVICE)


def make_simulator(switches: dict) -> ParticleSimulator:
    torch.manual_seed(0)
    net = {"_target_": "intphys.dynamics.network.EncodePropagateDecode", "hidden": 150, "steps": 2,
           "encoder_layers": 3, **switches}
    return ParticleSimulator(classes=["background", "fluid", "container"], materials=["fluid"], n_history=3,
                             radius=DELTA, max_neighbours=32, network=net, vel_scale=0.005, acc_scale=0.005,
                             bounds=[[-5.0, -5.0, -5.0], [5.0, 5.0, 5.0]]).eval().to(DEVICE)


def rollout_fn(sim: ParticleSimulator, free: torch.Tensor, shapes: torch.Tensor, steps: int = ROLLOUT_STEPS):
    """A ``steps``-step rollout of ``sim`` from zero history, as a no-argument call. The
    untrained network moves the points a little every step, so each step has its own
    graph (edge count) as in a real rollout; time per step = call time / steps."""
    free, shapes = free.to(DEVICE), shapes.to(DEVICE)
    zeros = torch.zeros(len(free), dtype=torch.long, device=DEVICE)
    shape_batch = torch.zeros(shapes.shape[1], dtype=torch.long, device=DEVICE)
    roll = partial(sim.rollout, sim.init_state(free, zeros, zeros), shapes, shape_batch, 1, steps)

    def run():
        out = roll()
        synchronize()
        return out

    return run


_COMPILED: dict = {}


def compiled_simulator() -> ParticleSimulator:
    """The default simulator with ``torch.compile(network, dynamic=True)``; compiled once
    (the first step pays the compile time, reported separately), reused for every size."""
    if "sim" not in _COMPILED:
        sim = make_simulator({})
        sim.network = torch.compile(sim.network, dynamic=True)
        run = rollout_fn(sim, *make_scene(300))
        t0 = time.perf_counter()
        with torch.no_grad():
            run()
        _COMPILED.update(sim=sim, compile_s=time.perf_counter() - t0)
    return _COMPILED["sim"]


def interleaved_medians(fns: dict, repeats: int, warmup: int = 3, first: dict | None = None) -> dict[str, float]:
    """Median time of each no-argument call in ``fns``, timed round-robin so that a drifting
    machine load shifts every column alike. In each round a call runs once untimed first:
    a rollout repeats the same step, so it is timed with its data in the caches. The
    time of each call's very first run (kernels compiled, caches filled) goes into
    ``first`` when given."""
    for name, fn in fns.items():
        t0 = time.perf_counter()
        fn()
        if first is not None:
            first[name] = time.perf_counter() - t0
        for _ in range(warmup - 1):   # lazy init, weight caches, the heap growing to its working size
            fn()
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            fn()
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {name: statistics.median(ts) for name, ts in times.items()}


def _positions(steps: list[torch.Tensor]) -> torch.Tensor:
    """(H, N, 3): a rollout's predicted positions, step by step."""
    return torch.stack([p.float().cpu() for p in steps])


@torch.no_grad()
def bench_size(n_nodes: int, repeats: int, compile_network: bool = False) -> dict:
    """Seconds per rollout step of each variant (and of the first step's graph build)."""
    free, shapes = make_scene(n_nodes)
    N = len(free)
    fns = {}
    for name, switches in VARIANTS.items():
        fns[name] = rollout_fn(make_simulator(switches), free, shapes)
        if name in BF16_TWINS:
            sim = make_simulator(switches)   # same seed, same weights
            sim.bf16 = True                  # bfloat16 products (AMX / AVX-512 BF16 where the CPU has them)
            fns[BF16_TWINS[name]] = rollout_fn(sim, free, shapes)
    reference = rollout_fn(make_simulator({}), free, shapes)

    def reference_forward():   # autograd on: the network runs its reference forward, not the kernels
        with torch.enable_grad():
            return reference()

    fns["reference"] = reference_forward
    if pyg_available():
        from benchmarks.pyg_peer import PygEncodePropagateDecode, check_equal

        sim = make_simulator({})                           # same seed, same weights
        peer = PygEncodePropagateDecode(sim.network)
        check_equal(make_simulator({}).network, peer)
        sim.network = peer
        fns["pyg"] = rollout_fn(sim, free, shapes)
        # ... and on this size's own graphs: the whole timed rollout gives the same points.
        diff = (_positions(fns["pyg"]()) - _positions(fns["default"]())).abs().max().item()
        if diff > 1e-4:
            raise AssertionError(f"{n_nodes} nodes: the PyG peer's rollout differs from ours by {diff:.2e} m")
    if compile_network:
        fns["compiled"] = rollout_fn(compiled_simulator(), free, shapes)
    first: dict[str, float] = {}
    row = {"nodes": n_nodes, **{k: v / ROLLOUT_STEPS for k, v in interleaved_medians(fns, repeats, first=first).items()}}
    row["first"] = first["default"] / ROLLOUT_STEPS
    row["first_bf16"] = first["bf16"] / ROLLOUT_STEPS
    free_d, shapes_t = free.to(DEVICE), shapes[2].to(DEVICE)   # shapes at frame t of the first step (n_s = 3)
    zeros = torch.zeros(N, dtype=torch.long, device=DEVICE)
    sb = torch.zeros(len(shapes_t), dtype=torch.long, device=DEVICE)

    def graph():
        g = build_graph(free_d, zeros, shapes_t, sb, DELTA, 32, 1)
        synchronize()
        return g

    row["graph"] = interleaved_medians({"g": graph}, repeats)["g"]
    g = graph()
    row["edges"] = g.n_edges
    row["avg_neighbours"] = g.avg_neighbours()
    return row


def pyg_available() -> bool:
    try:
        import torch_geometric  # noqa: F401
    except ImportError:
        return False
    return True


@torch.no_grad()
def profile_step(n_nodes: int, steps: int = 10) -> None:
    """Print torch.profiler's table (self CPU time per operator) for ``steps`` default steps."""
    from torch.profiler import ProfilerActivity, profile

    run = rollout_fn(make_simulator({}), *make_scene(n_nodes, steps=steps), steps=steps)
    for _ in range(3):
        run()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        run()
    print(f"default rollout, {n_nodes} nodes, {steps} steps, {torch.get_num_threads()} threads")
    print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=12))


def allocator_child(sizes: list[int], repeats: int, threads: int | None, tuned: bool) -> dict[int, dict]:
    """{nodes: {"default": s, "bf16": s}} per step, from a child process with or without
    ``keep_freed_memory``."""
    cmd = [sys.executable, "-m", "benchmarks.bench_dynamics", "--child", "tuned" if tuned else "untuned",
           "--repeats", str(repeats), "--sizes", *map(str, sizes)] + (["--threads", str(threads)] if threads else [])
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return {int(k): v for k, v in json.loads(out.strip().splitlines()[-1]).items()}


@torch.no_grad()
def child_times(sizes: list[int], repeats: int) -> dict[int, dict]:
    out = {}
    for n in sizes:
        free, shapes = make_scene(n)
        fns = {"default": rollout_fn(make_simulator({}), free, shapes)}
        sim = make_simulator({})
        sim.bf16 = True
        fns["bf16"] = rollout_fn(sim, free, shapes)
        out[n] = {k: v / ROLLOUT_STEPS for k, v in interleaved_medians(fns, _repeats(n, repeats)).items()}
    return out


def allocator_table(sizes: list[int], repeats: int, threads: int | None, pairs: int) -> None:
    runs = {True: [], False: []}
    for _ in range(pairs):
        for tuned in (True, False):
            runs[tuned].append(allocator_child(sizes, repeats, threads, tuned))
    print(f"allocator: {pairs} child processes each, alternating; median over them of the median of "
          f"{repeats} rollouts")
    print("| nodes | step, glibc defaults (ms) | step, freed memory kept (ms) | x | "
          "bf16, glibc defaults (ms) | bf16, kept (ms) | x |")
    print("|---|---|---|---|---|---|---|")
    for n in sizes:
        med = {(t, k): statistics.median(r[n][k] for r in runs[t]) for t in runs for k in ("default", "bf16")}
        cells = []
        for k in ("default", "bf16"):
            cells += [f"{1e3 * med[False, k]:.2f}", f"{1e3 * med[True, k]:.2f}",
                      f"{med[False, k] / med[True, k]:.2f}x"]
        print(f"| {n} | " + " | ".join(cells) + " |", flush=True)


def _repeats(n: int, repeats: int) -> int:
    return repeats if n <= 2000 else max(3, repeats // 3)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[300, 700, 2000, 5000])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")
    ap.add_argument("--device", choices=["cpu", "cuda"], default="cpu",
                    help="where the rollouts run (cuda: the table, timed with synchronisation)")
    ap.add_argument("--compile", action="store_true", help="add a torch.compile column (compiles once)")
    ap.add_argument("--profile", type=int, default=None, metavar="NODES",
                    help="instead of the table: profile the default step at NODES nodes")
    ap.add_argument("--allocator", action="store_true",
                    help="instead of the table: glibc's defaults against intphys.shared.runtime.keep_freed_memory")
    ap.add_argument("--pairs", type=int, default=3, help="child processes per allocator setting")
    ap.add_argument("--child", choices=["tuned", "untuned"], help=argparse.SUPPRESS)
    ap.add_argument("--quick", action="store_true",
                    help="a smoke run of the table: 300 nodes, 2 repeats (numbers not for quoting)")
    args = ap.parse_args(argv)
    if args.quick:
        args.sizes, args.repeats = [300], 2
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.device == "cuda":
        if not torch.cuda.is_available():
            ap.error("--device cuda: no CUDA device here (torch.cuda.is_available() is False)")
        if args.allocator or args.profile or args.compile:
            ap.error("--device cuda times the table only (no --allocator, --profile or --compile)")
        global DEVICE
        DEVICE = torch.device("cuda")
    if args.child:   # one --allocator measurement: print {nodes: {variant: seconds}} as JSON
        if args.child == "tuned":
            keep_freed_memory()
        print(json.dumps(child_times(args.sizes, args.repeats)))
        return
    if args.allocator:
        allocator_table(args.sizes, args.repeats, args.threads, args.pairs)
        return
    keep_freed_memory()
    if args.profile:
        profile_step(args.profile)
        return
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    where = torch.cuda.get_device_name(DEVICE) if DEVICE.type == "cuda" else "CPU"
    print(f"torch {torch.__version__}, {where}, {torch.get_num_threads()} threads, {os.cpu_count()} CPUs, "
          f"load average {load:.2f}, median of {args.repeats}")
    if DEVICE.type == "cpu" and not NATIVE_BF16:
        print("(this CPU has no native bfloat16 products: the bf16 columns are PyTorch's emulation)")
    cols = COLUMNS + (["pyg"] if pyg_available() else []) + (["compiled"] if args.compile else [])
    if not pyg_available():
        print("(no pyg column: torch_geometric is not installed; pip install -e .[pyg])")
    print("| nodes | edges | avg neighbours | graph (ms) | step (ms) | "
          + " | ".join(f"{c} (ms, x step)" for c in cols) + " | first rollout: step, bf16 (ms) |")
    print("|" + "---|" * (6 + len(cols)))
    for n in args.sizes:
        r = bench_size(n, _repeats(n, args.repeats), args.compile)
        cells = [f"{1e3 * r[c]:.2f} ({r[c] / r['default']:.2f}x)" for c in cols]
        print(f"| {n} | {r['edges']} | {r['avg_neighbours']:.1f} | {1e3 * r['graph']:.2f} | "
              f"{1e3 * r['default']:.2f} | " + " | ".join(cells)
              + f" | {1e3 * r['first']:.2f}, {1e3 * r['first_bf16']:.2f} |", flush=True)
    if args.compile:
        print(f"torch.compile: {_COMPILED['compile_s']:.1f} s once (first step), not in the table")


if __name__ == "__main__":
    main()
