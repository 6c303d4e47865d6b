"""Error against run time for trained models: each job's rollout time per step, measured
alone, next to the error its evaluation measured.

    python -m benchmarks.bench_rollouts multirun/delta_ablation/small/<time> [more folders or job folders]
        [--split test] [--episodes 2] [--repeats 5] [--rounds 3] [--threads 1] [--out DIR]

A multirun's evaluations time their rollouts while other jobs share the machine, so their
"s / step" says as much about the neighbours as about the model. This benchmark reloads
each finished job's model (``<job>/.hydra/config.yaml``: the same cache keys), rolls it
out on the first ``--episodes`` episodes of ``--split`` from the evaluation's own start
clouds, ``--repeats`` times each after one warm-up, and prints per job: its setting, the
median time per model step (graph build, features and network: the whole rollout divided
by its steps), the lowest and highest of its rounds' medians, the ratio to the first
job's (the baseline, measured in the same process), and the late Chamfer and motion
ratio of the job's ``eval/metrics.json``. Jobs are timed in turn, ``--rounds`` times
(each round starting one job later: ``time_jobs``), on one thread by default (what the
evaluation gives each job on a busy machine; ``--threads`` to change it). The load
average is printed with the table.

With ``--out DIR`` it also writes ``rollout_times.csv`` (one row per job) and, per scene,
``error_vs_time_<scenario>.png``: late Chamfer against time per step, one point per setting
(mean over its seeds, bars = min..max of the seeds), copy-last's late Chamfer as a line
where all settings start from the same clouds, else as an open marker per setting
(``intphys.evaluate.plots.error_vs_runtime``).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf

from experiments.collect import job_overrides, load_sweeps, setting_label, short_settings
from intphys.evaluate.plots import error_vs_runtime
from intphys.evaluate.stage import episode_start, eval_setup


def job_folders(paths: list[Path]) -> list[Path]:
    """Job folders (``<job>/eval/metrics.json``) in ``paths``: multirun folders or jobs."""
    out = []
    for p in paths:
        if (p / "eval" / "metrics.json").exists():
            out.append(p)
        else:
            out += [p / j["job"] for j in load_sweeps([p])]
    return out


def job_config(job: Path):
    """The job's composed config, its Hydra-only paths filled in as the job had them: the
    cache under the job's working directory (or ``INTPHYS_CACHE``), the output in the job."""
    cfg = OmegaConf.load(job / ".hydra" / "config.yaml")
    if OmegaConf.is_interpolation(cfg.paths, "cache_dir"):     # not set on the job's command line
        cwd = OmegaConf.load(job / ".hydra" / "hydra.yaml").hydra.runtime.cwd
        cfg.paths.cache_dir = os.environ.get("INTPHYS_CACHE", f"{cwd}/.cache/intphys")
    cfg.paths.output_dir = str(job)
    return cfg


def prepare_job(job: Path, split: str, episodes: int) -> list[tuple]:
    """The job's ``learned`` rollout and its arguments on the first ``episodes`` episodes of
    ``split`` that have a start cloud, each rolled out once (warm-up: kernels compile per
    row count): a list of (rollout, args, horizon)."""
    st, _ = eval_setup(job_config(job))
    rollout = st.methods["learned"]
    prepared = []
    for path in st.index.episode_paths(split)[:episodes]:
        start = episode_start(st, path)
        if start is None:
            continue
        args = (start.model, start.points, start.class_id, start.shapes, start.horizon)
        rollout(*args)
        prepared.append((rollout, args, start.horizon))
    if not prepared:
        raise SystemExit(f"{job}: no episode of split {split!r} has a start cloud")
    return prepared


def time_round(prepared: list[tuple], repeats: int) -> list[float]:
    """Seconds per model step of ``repeats`` rollouts of each prepared episode."""
    per_step = []
    for rollout, args, horizon in prepared:
        for _ in range(repeats):
            t0 = time.perf_counter()
            rollout(*args)
            per_step.append((time.perf_counter() - t0) / horizon)
    return per_step


def time_jobs(prepared: list[list[tuple]], repeats: int, rounds: int) -> list[dict]:
    """Per job: the median seconds per step over all its rollouts and the lowest and highest
    of its per-round medians. The jobs are timed in turn, ``rounds`` times, each round
    starting one job later, so that a slow spell of the machine (these 2-core machines
    drift by up to a third over a minute) is spread over every job instead of landing on
    whichever came first."""
    times: list[list[float]] = [[] for _ in prepared]
    round_medians: list[list[float]] = [[] for _ in prepared]
    n = len(prepared)
    for r in range(rounds):
        for i in [(r + k) % n for k in range(n)]:
            t = time_round(prepared[i], repeats)
            times[i] += t
            round_medians[i].append(statistics.median(t))
    return [{"step_s": statistics.median(t), "rollouts": len(t), "step_s_low": min(m), "step_s_high": max(m)}
            for t, m in zip(times, round_medians)]


def job_errors(job: Path, split: str) -> dict:
    """The scene, the late Chamfer (mean over materials) and motion ratio per material of the
    job's learned rows on ``split``, and copy-last's late Chamfer, as its evaluation wrote them."""
    metrics = json.loads((job / "eval" / "metrics.json").read_text())
    m = metrics["methods"]["learned"].get(split, {})
    copy_last = metrics["methods"].get("copy_last", {}).get(split, {})
    return {"scenario": metrics.get("scenario", "?"), "late_chamfer": m.get("late_chamfer_mean"),
            "motion_ratio": m.get("motion_ratio") or {}, "copy_last_late_chamfer": copy_last.get("late_chamfer_mean")}


def by_setting(rows: list[dict]) -> dict[tuple[str, str], list[dict]]:
    """Rows grouped by (scene, setting): the seeds of one setting together, in first-seen order."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["setting"]), []).append(r)
    return groups


def write_outputs(rows: list[dict], out: Path, split: str) -> list[Path]:
    """``rollout_times.csv`` and one error-against-time figure per scene (module docstring)."""
    out.mkdir(parents=True, exist_ok=True)
    written = [out / "rollout_times.csv"]
    with open(written[0], "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["job", "scenario", "setting", "seed", "split", "step_s", "step_s_low", "step_s_high", "rollouts",
                    "late_chamfer", "copy_last_late_chamfer", "motion_ratio"])
        for r in rows:
            w.writerow([r["job"], r["scenario"], r["setting"], r["seed"], split, f"{r['step_s']:.6f}",
                        f"{r['step_s_low']:.6f}", f"{r['step_s_high']:.6f}", r["rollouts"],
                        r["late_chamfer"], r["copy_last_late_chamfer"],
                        " ".join(f"{k}={v:.3f}" for k, v in r["motion_ratio"].items())])
    groups = by_setting(rows)
    for scenario in dict.fromkeys(s for s, _ in groups):
        written.append(out / f"error_vs_time_{scenario}.png")
        error_vs_time_plot({k[1]: rs for k, rs in groups.items() if k[0] == scenario}, f"{scenario}: error against "
                           "run time", split, written[-1])
    return written


# Copy-last scores within this share of each other count as one floor (one dashed line).
SHARED_FLOOR_TOLERANCE = 0.02


def setting_points(settings: dict[str, list[dict]]) -> tuple[list[dict], tuple[str, float] | None]:
    """The figure's points, one per setting: the median step time of its jobs, their
    mean late Chamfer with the lowest and highest seed, and ``baseline``, the mean of
    their copy-last late Chamfer. Where the settings' copy-last scores agree within
    ``SHARED_FLOOR_TOLERANCE`` they are one floor: returned as the reference line
    ("copy-last", mean) and the per-point baselines dropped. Where they differ (another
    read-out grid or FPS share starts from other clouds) each point keeps its own: a mean
    of floors from different starts is nobody's floor."""
    points = []
    short = short_settings(list(settings))
    for setting, rs in settings.items():
        errs = [r["late_chamfer"] for r in rs if r["late_chamfer"] is not None]
        if errs:
            floors = [r["copy_last_late_chamfer"] for r in rs if r["copy_last_late_chamfer"] is not None]
            points.append({"label": f"{short[setting] or setting} (n={len(errs)})",
                           "time_s": statistics.median(r["step_s"] for r in rs),
                           "error": statistics.fmean(errs), "low": min(errs), "high": max(errs),
                           "baseline": statistics.fmean(floors) if floors else None})
    floors = [p["baseline"] for p in points if p["baseline"] is not None]
    if floors and max(floors) - min(floors) <= SHARED_FLOOR_TOLERANCE * min(floors):
        for p in points:
            p["baseline"] = None
        return points, ("copy-last", statistics.fmean(floors))
    return points, None


def error_vs_time_plot(settings: dict[str, list[dict]], title: str, split: str, path: Path) -> None:
    """Late Chamfer against time per step, one point per setting (``setting_points``)."""
    points, reference = setting_points(settings)
    error_vs_runtime(points, title, path, ylabel=f"late-third Chamfer, {split} (m)", reference=reference)


def table(rows: list[dict]) -> str:
    base = rows[0]["step_s"]
    lines = ["| job | setting | late Chamfer (m) | motion ratio | s / step (median) | rounds' medians | x first |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        late = "-" if r["late_chamfer"] is None else f"{r['late_chamfer']:.4f}"
        motion = ", ".join(f"{k} {v:.2f}" for k, v in r["motion_ratio"].items()) or "-"
        lines.append(f"| {r['job']} | {r['setting']} seed={r['seed']} | {late} | {motion} | {r['step_s']:.4f} | "
                     f"{r['step_s_low']:.4f}..{r['step_s_high']:.4f} | {r['step_s'] / base:.2f} |")
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", type=Path, nargs="+", help="multirun folders or job folders")
    ap.add_argument("--split", default="test")
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=5, help="rollouts per episode and round")
    ap.add_argument("--rounds", type=int, default=3, help="times every job is timed, in turn")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None, help="also write rollout_times.csv and the figures here")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    jobs = job_folders(args.folders)
    if not jobs:
        raise SystemExit("no finished jobs (<job>/eval/metrics.json) in " + " ".join(map(str, args.folders)))
    timed = time_jobs([prepare_job(job, args.split, args.episodes) for job in jobs], args.repeats, args.rounds)
    rows = []
    for job, t in zip(jobs, timed):
        parsed = job_overrides(job)
        rows.append({"job": f"{job.parent.name}/{job.name}", "setting": setting_label(parsed),
                     "seed": parsed.get("seed", "0"), **t, **job_errors(job, args.split)})
    print(table(rows))
    print(f"\n{args.split} split, {args.episodes} episodes x {args.repeats} rollouts per job and round, "
          f"{args.rounds} rounds, {args.threads} thread(s); load average {os.getloadavg()[0]:.2f}")
    if args.out is not None:
        print("wrote " + ", ".join(map(str, write_outputs(rows, args.out, args.split))))


if __name__ == "__main__":
    main()
