"""Genesis CPU threads (``QD_NUM_THREADS``): simulation speed and reproducibility.

    python -m benchmarks.bench_sim_threads [--scenes fluid_pour granular_push] [--threads 1 2]
                                           [--repeats 2] [--frames 30] [--scale small] [--quick]

Each run is a fresh process (Quadrants reads the thread count once, at start-up) that
builds one setting, simulates the same seeded episode and saves its particles. The table
gives the median simulation time (build excluded) per thread count, the ratio against
the first thread count (the baseline, measured in the same invocation), and how far the
repeats of one thread count lie apart: 0 is bit-identical.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

CHILD = """
import json, sys, tempfile, time
from pathlib import Path
import numpy as np
from intphys.generate.engine import GenesisSetting
from intphys.generate.scenes import make_scene
from intphys.shared.compose import compose_config
from intphys.shared.config import settle_frames
scenario, scale, setting, frames, out = sys.argv[1:6]
cfg = compose_config([f"scenario={scenario}", f"scale={scale}"], Path(tempfile.mkdtemp()))
scene = make_scene(cfg.scenario)
spec = scene.build_setting(cfg.scale, setting)
engine = GenesisSetting(spec)
episode = scene.sample_episode(spec, np.random.default_rng(0), int(frames))
t0 = time.perf_counter()
sim = engine.run(episode, settle_frames=settle_frames(cfg))
wall = time.perf_counter() - t0
np.save(out, sim.particles)
print(json.dumps({"sim_s": wall, "particles": int(sim.particles.shape[1])}))
"""


def run_child(scenario: str, scale: str, setting: str, frames: int, threads: int, out: Path) -> dict:
    env = dict(os.environ, QD_NUM_THREADS=str(threads))
    res = subprocess.run([sys.executable, "-c", CHILD, scenario, scale, setting, str(frames), str(out)],
                         env=env, capture_output=True, text=True, check=False)
    if res.returncode != 0:
        raise RuntimeError(f"{scenario} with {threads} threads failed:\n{res.stderr[-2000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", default=["fluid_pour", "granular_push"])
    ap.add_argument("--threads", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--scale", default="small")
    ap.add_argument("--setting", default="env1")
    ap.add_argument("--quick", action="store_true",
                    help="a smoke run of the table: tiny scale, GranularPush, 3 frames, 1 thread, 2 repeats "
                         "(two Genesis start-ups; numbers not for quoting)")
    args = ap.parse_args(argv)
    if args.quick:
        args.scale, args.scenes, args.frames, args.threads, args.repeats = "tiny", ["granular_push"], 3, [1], 2
    if args.repeats < 2:
        ap.error("--repeats must be at least 2: the spread between repeats is half of the table")
    with tempfile.TemporaryDirectory(prefix="bench_sim_threads_") as scratch:   # the saved clouds are removed
        tmp = Path(scratch)
        rows = []
        for scenario in args.scenes:
            base = None
            for threads in args.threads:
                times, clouds = [], []
                for r in range(args.repeats):
                    out = tmp / f"{scenario}_{threads}_{r}.npy"
                    res = run_child(scenario, args.scale, args.setting, args.frames, threads, out)
                    times.append(res["sim_s"])
                    clouds.append(np.load(out))
                    print(f"{scenario}, {threads} thread(s), repeat {r + 1}: {res['sim_s']:.1f} s", flush=True)
                med = statistics.median(times)
                base = med if base is None else base
                spread = max(float(np.abs(c - clouds[0]).max()) for c in clouds[1:])
                last = np.linalg.norm(clouds[1][-1] - clouds[0][-1], axis=-1)
                rows.append((scenario, res["particles"], threads, med, med / base, spread, float(np.median(last))))
    print(f"\n{args.scale} scale, setting {args.setting}, {args.frames} frames, median of {args.repeats} runs, "
          f"{os.cpu_count()} CPUs")
    head = ("scene", "particles", "threads", "sim s", f"ratio vs {args.threads[0]}", "max diff between repeats (m)",
            "median diff, last frame (m)")
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for scene, n, th, med, ratio, spread, last in rows:
        print(f"| {scene} | {n} | {th} | {med:.1f} | {ratio:.2f}x | {spread:.3g} | {last:.3g} |")


if __name__ == "__main__":
    main()
