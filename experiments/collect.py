"""Collect a Hydra multirun into one table and the error-against-run-time plot.

    python -m experiments.collect multirun/fluid_pour/small/2026-12-13_20-00-00 [--out DIR]

Reads every job's ``eval/metrics.json`` and ``.hydra/overrides.yaml``; writes
``tradeoff.md`` (one row per job and split), ``tradeoff.csv`` and, per scene in the
sweep, ``tradeoff_<scenario>.png`` (error against learned run time per step, one point
per job and split; the engine's time per frame as a reference line).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import yaml

from intphys.evaluate.plots import error_vs_runtime


def _job_order(metrics_path: Path):
    """Sort key of ``<job>/eval/metrics.json``: Hydra numbers jobs 0, 1, ..., 10 (not "10" < "2")."""
    name = metrics_path.parent.parent.name
    return (0, int(name), "") if name.isdigit() else (1, 0, name)


def load_jobs(root: Path) -> list[dict]:
    jobs = []
    for metrics_path in sorted(root.glob("*/eval/metrics.json"), key=_job_order):
        job = metrics_path.parent.parent
        ov_path = job / ".hydra" / "overrides.yaml"
        overrides = yaml.safe_load(ov_path.read_text()) if ov_path.exists() else []
        m = json.loads(metrics_path.read_text())
        for split, v in m["methods"]["learned"].items():
            if v.get("chamfer_mean") is None:
                continue
            jobs.append({"job": job.name, "overrides": " ".join(overrides), "split": split,
                         "chamfer": v["chamfer_mean"], "emd": v["emd_mean"],
                         "time_per_step_s": v["time_per_step_s"],
                         "copy_last": m["methods"]["copy_last"][split]["chamfer_mean"],
                         "avg_neighbours": m.get("avg_neighbours"),
                         "points_per_frame_s": m["timings"].get("points_per_frame_s"),
                         "engine_per_frame_s": m["timings"].get("engine_per_frame_s"),
                         "scenario": m["scenario"]})
    return jobs


def point_labels(jobs: list[dict]) -> list[str]:
    """Per job, the overrides that differ between the jobs, short: ``delta_scale=2.0 steps=1``
    (the job number when nothing differs)."""
    parsed = [dict(o.split("=", 1) for o in j["overrides"].split() if "=" in o) for j in jobs]
    keys = sorted({k for p in parsed for k in p})
    varying = [k for k in keys if len({p.get(k) for p in parsed}) > 1]
    return [" ".join(f"{k.split('.')[-1]}={p.get(k, '-')}" for k in varying) or f"job {j['job']}"
            for p, j in zip(parsed, jobs)]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("multirun_dir", type=Path)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    out = args.out or args.multirun_dir
    jobs = load_jobs(args.multirun_dir)
    if not jobs:
        raise SystemExit(f"no finished jobs (*/eval/metrics.json) under {args.multirun_dir}")
    out.mkdir(parents=True, exist_ok=True)
    keys = list(jobs[0])
    with open(out / "tradeoff.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(jobs)
    lines = ["| job | overrides | split | Chamfer | EMD | copy-last | s / step | neighbours |",
             "|---|---|---|---|---|---|---|---|"]
    for j in jobs:
        nb = "-" if j["avg_neighbours"] is None else f"{j['avg_neighbours']:.1f}"
        lines.append(f"| {j['job']} | {j['overrides']} | {j['split']} | {j['chamfer']:.4f} | {j['emd']:.4f} | "
                     f"{j['copy_last']:.4f} | {j['time_per_step_s']:.5f} | {nb} |")
    (out / "tradeoff.md").write_text("\n".join(lines) + "\n")
    plots = []
    for scenario in sorted({j["scenario"] for j in jobs}):
        mine = [j for j in jobs if j["scenario"] == scenario]
        engine = next((j["engine_per_frame_s"] for j in mine if j["engine_per_frame_s"]), None)
        names = point_labels(mine)
        pts = [{"label": f"{names[i]} {j['split'][:5]}", "time_s": j["time_per_step_s"], "error": j["chamfer"]}
               for i, j in enumerate(mine)]
        plots.append(out / f"tradeoff_{scenario}.png")
        error_vs_runtime(pts, f"{scenario}: error against run time", plots[-1], engine)
    print("\n".join(lines))
    print(f"\nwrote {out / 'tradeoff.md'}, {out / 'tradeoff.csv'}, " + ", ".join(map(str, plots)))


if __name__ == "__main__":
    main()
