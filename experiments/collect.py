"""Collect a Hydra multirun into its tables and plots: mean +- std over seeds.

    python -m experiments.collect multirun/paper_table/small/2026-12-16_10-00-00 [more folders] [--out DIR]
    python -m experiments.collect <new multirun folder> --jobs <an earlier jobs.csv> --out DIR

Several folders (parts of one sweep run as separate multiruns, e.g. one per ablation on
different machines) are collected into one table. ``--jobs`` adds the rows of a
``jobs.csv`` this command wrote before, where the job folders themselves are gone or on
another machine (more seeds of a setting collected earlier, say).

Reads every finished job's ``eval/metrics.json`` and ``.hydra/overrides.yaml``. Jobs that
differ only in ``seed`` are one group; each (group, method, split) row gives the mean and
the standard deviation over its seeds (``n``) of the rollout Chamfer, the late-third
Chamfer, the motion ratio per material, the scene quantities' last-frame error and the
learned model's run time per step. Writes, under ``--out`` (default: the multirun folder;
required for several):

- ``table.md`` / ``table.csv``: the grouped rows (what experiments/README.md shows);
- ``jobs.csv``: one row per job, method and split (the numbers the means come from);
- ``late_chamfer_<scenario>.png``: late Chamfer per group and method, error bars = std;
- ``motion_ratio_<scenario>.png``: the motion ratio per group, method and free material
  (copy-last's is 0 and left out), error bars = std, the physics bars' band [0.6, 1.4] shaded;
- ``tradeoff_<scenario>.png``: late Chamfer against the learned model's run time per
  step, one point per group and split (the engine's time per frame as a reference line).
  The plots name a setting by what tells it from the others (``short_settings``).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from collections import defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import yaml  # noqa: E402

from experiments.results_table import SPLIT_ORDER  # noqa: E402
from experiments.results_table import rows as run_rows  # noqa: E402
from intphys.evaluate.plots import MATERIAL_COLOURS, error_vs_runtime  # noqa: E402
from intphys.shared.dataset import GENERATE_RUN_ONLY_KEYS  # noqa: E402
from intphys.shared.paths import KEYS_NOT_HASHED  # noqa: E402

# Overrides that name what a row already shows (its scene and method), the sweep itself,
# what is averaged (the seed), or which stages a run ran: a single run's folder that holds
# an evaluation says ``stage=evaluate`` (its model was trained by an earlier
# ``stage=dynamics`` run of the same keys), a sweep's job nothing (``stage=all``).
NOT_A_SETTING = ("seed", "scenario", "baseline", "experiment", "stage")
# Overrides that change how fast a job runs or where it writes, not what it computes
# (they enter no cache key): jobs that differ only in them are the same setting.
RUN_ONLY = ({f"dynamics.{k}" for k in KEYS_NOT_HASHED} | {f"generate.{k}" for k in GENERATE_RUN_ONLY_KEYS}
            | {"logger"})
RUN_ONLY_PREFIXES = ("paths.", "hydra.")


def _job_order(metrics_path: Path):
    """Sort key of ``<job>/eval/metrics.json``: Hydra numbers jobs 0, 1, ..., 10 (not "10" < "2")."""
    name = metrics_path.parent.parent.name
    return (0, int(name), "") if name.isdigit() else (1, 0, name)


def load_jobs(root: Path) -> list[dict]:
    """One dict per finished job: ``job`` (folder name), ``overrides`` (key -> value) and ``metrics``."""
    jobs = []
    for metrics_path in sorted(root.glob("*/eval/metrics.json"), key=_job_order):
        job = metrics_path.parent.parent
        jobs.append({"job": job.name, "overrides": job_overrides(job), "metrics": json.loads(metrics_path.read_text())})
    return jobs


def job_overrides(job: Path) -> dict:
    """A job's command-line overrides (``.hydra/overrides.yaml``) as key -> value."""
    ov_path = job / ".hydra" / "overrides.yaml"
    overrides = yaml.safe_load(ov_path.read_text()) if ov_path.exists() else []
    return dict(o.lstrip("+").split("=", 1) for o in overrides or [] if "=" in o)


def setting_label(overrides: dict) -> str:
    """What a job sets besides its scene, method and seed: ``ablation=no_spacing`` ('default')."""
    return " ".join(f"{k}={v}" for k, v in sorted(overrides.items())
                    if k not in NOT_A_SETTING and k not in RUN_ONLY and not k.startswith(RUN_ONLY_PREFIXES)) \
        or "default"


# From this many settings on, a key's majority value is left out of the plots' labels
# (``short_settings``): a sweep that changes one knob at a time around a base then reads
# "steps=3", not four key=value pairs a bar.
BASE_VALUES_DROPPED_FROM = 5


def short_settings(settings: list[str], base_name: str | None = None) -> dict[str, str]:
    """Each setting label -> the part that tells it from the others in ``settings``, for
    plots: the key=value pairs all of them share are dropped, and keys keep their last
    dotted part (``dynamics.network.steps=2`` -> ``steps=2``) unless two would then read
    the same. With ``BASE_VALUES_DROPPED_FROM`` settings or more, a pair whose value more
    than half of the settings share (the sweep's base value of that key) is dropped too,
    and the setting left with nothing, the base itself, keeps its pairs (or reads
    ``base_name`` when one is given, for plots whose slots are too narrow for them).
    'default' stays 'default'; a setting left with nothing is ''."""
    pairs = {s: dict(p.split("=", 1) for p in s.split()) if s != "default" else {} for s in settings}
    common = set.intersection(*(set(p.items()) for p in pairs.values())) if pairs else set()
    keys = {k for p in pairs.values() for k in p}
    short = {k: k.rsplit(".", 1)[-1] for k in keys}
    if len(set(short.values())) < len(keys):
        short = {k: k for k in keys}

    def label(p: dict, dropped: set) -> str:
        return " ".join(f"{short[k]}={v}" for k, v in p.items() if (k, v) not in common and (k, v) not in dropped)

    labels = {s: "default" if s == "default" else label(p, set()) for s, p in pairs.items()}
    base = _majority_pairs(list(pairs.values())) - common if len(pairs) >= BASE_VALUES_DROPPED_FROM else set()
    if base:
        shorter = {s: "default" if s == "default" else label(p, base) or base_name or labels[s]
                   for s, p in pairs.items()}
        if len(set(shorter.values())) == len(shorter):     # still one label a setting
            labels = shorter
    return labels


def _majority_pairs(pairs: list[dict]) -> set[tuple[str, str]]:
    """The (key, value) pairs that more than half of ``pairs`` hold, for keys every one
    of them sets (a key some settings lack has no base value to leave out)."""
    keys = set.intersection(*(set(p) for p in pairs)) if pairs else set()
    out = set()
    for k in keys:
        values = [p[k] for p in pairs]
        top = max(set(values), key=values.count)
        if values.count(top) * 2 > len(values):
            out.add((k, top))
    return out


def job_rows(jobs: list[dict]) -> list[dict]:
    """One flat row per job, method and split (``learned`` named after the job's model)."""
    out = []
    for j in jobs:
        m = j["metrics"]
        seed = m.get("seed", j["overrides"].get("seed", 0))
        for r in run_rows(m):
            if "bf16" in r["method"]:
                continue                      # the bf16 rollout is a speed column, not a method
            flat = {"job": j["job"], "scenario": r["scenario"], "setting": setting_label(j["overrides"]),
                    "method": r["method"], "split": r["split"], "seed": seed, "chamfer": r["chamfer"],
                    "late_chamfer": r["late_chamfer"], "time_per_step_s": r["time_per_step_s"]}
            flat.update({f"motion_ratio.{k}": x for k, x in r["motion_ratio"].items()})
            flat.update({f"{k}_last_error": x for k, x in r["quantities"].items()})
            if r.get("particle_error") is not None:
                flat["particle_error"] = r["particle_error"]
            flat["engine_per_frame_s"] = (m.get("timings") or {}).get("engine_per_frame_s")
            flat.update(validation_columns(m.get("validation"), r["method"]))
            out.append(flat)
    return out


def validation_columns(validation: dict | None, method: str) -> dict:
    """A job's validation score (``metrics.json``'s ``validation``: the mean of the last
    epochs of its training curve) as row columns: the model's late Chamfer and motion
    ratio on a learned row, copy-last's late Chamfer on the same episodes on a copy-last
    row. The same on the job's test and extrapolate rows: validation is one split of its
    own. Nothing where the job has none (evaluations before 2026-12-24, NeRF-dy)."""
    if not validation:
        return {}
    if method.startswith("copy_last"):
        return {"val_late_chamfer": validation["copy_last_late_chamfer"]}
    return {"val_late_chamfer": validation["late_chamfer"], "val_motion_ratio": validation["motion_ratio"]}


def _mean_std(values: list[float]) -> tuple[float | None, float | None]:
    xs = [float(x) for x in values if x is not None and math.isfinite(float(x))]
    if not xs:
        return None, None
    mean = sum(xs) / len(xs)
    std = math.sqrt(sum((x - mean) ** 2 for x in xs) / (len(xs) - 1)) if len(xs) > 1 else 0.0
    return mean, std


def unique_copy_last(rows: list[dict]) -> list[dict]:
    """``rows`` without repeats of one copy-last row: two methods of a seed that start from
    the same cloud (``gt_particles`` and ``gns`` from the same particle subset) give the same
    copy-last numbers, one seed's, which must count once in its mean and ``n``."""
    seen, out = set(), []
    for r in rows:
        if r["method"].startswith("copy_last"):
            key = (r["scenario"], r["setting"], r["method"], r["split"], r["seed"], r["chamfer"], r["late_chamfer"])
            if key in seen:
                continue
            seen.add(key)
        out.append(r)
    return out


def once_per_seed(rows: list[dict]) -> list[dict]:
    """``rows`` with each (scene, setting, method, split, seed) once: the same job collected
    twice (its folder and an earlier ``jobs.csv``, or a re-run sweep that found it
    finished) would count one seed twice in the mean and ``n``. A repeat with the same
    late Chamfer is dropped, with a note; one with other numbers is two different models
    under one name, an error that names both jobs."""
    seen: dict[tuple, dict] = {}
    out = []
    for r in rows:
        if r["method"].startswith("copy_last"):
            out.append(r)                      # unique_copy_last counts these once
            continue
        key = (r["scenario"], r["setting"], r["method"], r["split"], r["seed"])
        if key not in seen:
            seen[key] = r
            out.append(r)
        elif seen[key]["late_chamfer"] == r["late_chamfer"]:
            print(f"note: job {r['job']} repeats job {seen[key]['job']} ({r['method']}, {r['split']}, seed "
                  f"{r['seed']}): counted once")
        else:
            raise SystemExit(f"jobs {seen[key]['job']} and {r['job']} are both {r['setting']!r} seed {r['seed']} "
                             f"({r['method']}, {r['split']}) with different results: collect one of them")
    return out


def group_rows(rows: list[dict]) -> list[dict]:
    """Rows of the same scene, setting, method and split averaged over their seeds (a
    copy-last row repeated by another method of the same seed counted once): each metric
    ``k`` becomes ``k`` (mean) and ``k_std`` (sample std; 0 for one seed)."""
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in unique_copy_last(rows):
        groups[(r["scenario"], r["setting"], r["method"], r["split"])].append(r)
    skip = {"job", "scenario", "setting", "method", "split", "seed"}
    out = []
    for (scenario, setting, method, split), rs in groups.items():
        g = {"scenario": scenario, "setting": setting, "method": method, "split": split,
             "n": len(rs), "seeds": " ".join(str(r["seed"]) for r in rs)}
        for k in dict.fromkeys(k for r in rs for k in r if k not in skip):
            g[k], g[f"{k}_std"] = _mean_std([r.get(k) for r in rs])
            counted = sum(r.get(k) is not None for r in rs)
            if 0 < counted < len(rs):          # some seeds lack it: say over how many the mean is
                g[f"{k}_n"] = counted
        out.append(g)
    scenes = list(dict.fromkeys(g["scenario"] for g in out))
    return sorted(out, key=lambda g: (scenes.index(g["scenario"]), g["setting"], g["method"].startswith("copy_last"),
                                      g["method"], _split_rank(g["split"])))


def _split_rank(split: str) -> int:
    return SPLIT_ORDER.index(split) if split in SPLIT_ORDER else len(SPLIT_ORDER)


def _pm(g: dict, key: str, fmt: str = ".4f") -> str:
    """Mean ± std of ``key`` over the group's seeds, "(n=k)" after it where only k have it."""
    mean, std = g.get(key), g.get(f"{key}_std")
    if mean is None:
        return "-"
    n = g.get(f"{key}_n", g["n"])
    return (format(mean, fmt) + ("" if n < 2 else f" ± {format(std, fmt)}")
            + (f" (n={n})" if f"{key}_n" in g else ""))


def markdown(groups: list[dict]) -> str:
    motion = sorted({k for g in groups for k in g if k.startswith("motion_ratio.") and not k.endswith("_std")})
    quants = sorted({k for g in groups for k in g if k.endswith("_last_error")})
    # The per-particle error exists only where a method has correspondence: a column when any has.
    particle = any(g.get("particle_error") is not None for g in groups)
    validation = any(g.get("val_late_chamfer") is not None for g in groups)
    head = ["scene", "setting", "method", "split", "n", "Chamfer", "late Chamfer",
            *[f"motion {k.split('.', 1)[1]}" for k in motion], *[k.replace("_last_error", "") for k in quants],
            *(["per-particle error"] if particle else []),
            *(["validation late Chamfer", "validation motion"] if validation else []), "s / step"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for g in groups:
        cells = [g["scenario"], g["setting"], g["method"], g["split"], str(g["n"]), _pm(g, "chamfer"),
                 _pm(g, "late_chamfer"), *[_pm(g, k, ".2f") for k in motion], *[_pm(g, k, ".3f") for k in quants],
                 *([_pm(g, "particle_error")] if particle else []),
                 *([_pm(g, "val_late_chamfer"), _pm(g, "val_motion_ratio", ".2f")] if validation else []),
                 "-" if g.get("time_per_step_s") is None or g["method"].startswith("copy_last")
                 else format(g["time_per_step_s"], ".4f")]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_csv(path: Path, rows: list[dict]) -> None:
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)


def _panels_per_split(groups: list[dict], title: str, ylabel: str, path: Path, draw) -> None:
    """One bar panel per split of ``groups`` (one scene's rows), labelled by method and
    setting; ``draw(ax, rows)`` draws the bars of one split, one x slot per row."""
    splits = sorted(dict.fromkeys(g["split"] for g in groups), key=_split_rank)
    # Wider panels for more bars, so that the slanted labels do not run into each other.
    bars = max(sum(g["split"] == split for g in groups) for split in splits)
    fig, axes = plt.subplots(1, len(splits), figsize=(max(4.5, 0.5 * bars) * len(splits), 3.8 + 0.1 * bars),
                             dpi=100, squeeze=False)
    for ax, split in zip(axes[0], splits):
        gs = [g for g in groups if g["split"] == split]
        draw(ax, gs)
        settings = [g["setting"] for g in gs]
        # The base of a one-knob sweep reads "base" under its bars (its four or more pairs,
        # one line each, run into the neighbouring labels) and is spelled out in the title.
        short = short_settings(settings, base_name="base")
        base = next((s for s in settings if short[s] == "base"), None)
        # one line per key=value, under the method
        labels = [g["method"] if short[g["setting"]] in ("default", "")
                  else "\n".join([g["method"], *short[g["setting"]].split(" ")]) for g in gs]
        upright = any("\n" in label for label in labels)     # slanted multi-line labels overlap
        ax.set_xticks(range(len(gs)), labels, rotation=90 if upright else 35, ha="center" if upright else "right",
                      fontsize=7)
        ax.set_title(f"{title}, {split}" + (f"\nbase: {short_settings(settings)[base]}" if base else ""),
                     fontsize=10)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def late_chamfer_plot(groups: list[dict], scenario: str, path: Path) -> None:
    """Bars of late Chamfer (mean, std error bars) per setting and method, one panel per split."""
    def draw(ax, gs):
        ax.bar(range(len(gs)), [g["late_chamfer"] for g in gs], yerr=[g["late_chamfer_std"] for g in gs],
               capsize=3, color=["0.6" if g["method"].startswith("copy_last") else "C0" for g in gs])

    mine = [g for g in groups if g["scenario"] == scenario and g.get("late_chamfer") is not None]
    _panels_per_split(mine, scenario, "late-third Chamfer (m)", path, draw)


MOTION_BAND = (0.6, 1.4)        # the physics issue's bar on the learned motion ratio


def motion_ratio_plot(groups: list[dict], scenario: str, path: Path) -> bool:
    """Bars of the motion ratio (mean, std error bars) per setting, method and material, one
    panel per split; 1 = moves as far as the simulator. False (nothing written) when no
    learned row of ``scenario`` has a motion ratio."""
    mine = [g for g in groups if g["scenario"] == scenario and not g["method"].startswith("copy_last")]
    materials = sorted({k.split(".", 1)[1] for g in mine for k in g
                        if k.startswith("motion_ratio.") and not k.endswith("_std") and g[k] is not None})
    if not materials:
        return False
    width = 0.8 / len(materials)

    def draw(ax, gs):
        ax.axhspan(*MOTION_BAND, color="C2", alpha=0.12, lw=0)
        ax.axhline(1.0, color="C2", lw=1)
        for i, mat in enumerate(materials):
            key = f"motion_ratio.{mat}"
            xs = [j + (i - (len(materials) - 1) / 2) * width for j in range(len(gs))]
            ax.bar(xs, [g.get(key) or 0.0 for g in gs], width, yerr=[g.get(f"{key}_std") or 0.0 for g in gs],
                   capsize=2, label=mat, color=MATERIAL_COLOURS.get(mat, f"C{i}"))
        ax.legend(fontsize=7)

    _panels_per_split(mine, scenario, "motion ratio (1 = as the simulator)", path, draw)
    return True


# jobs.csv columns that are text; every other column is a number (empty: none).
TEXT_COLUMNS = ("job", "scenario", "setting", "method", "split")


def read_jobs_csv(path: Path) -> list[dict]:
    """The rows of a ``jobs.csv`` this module wrote, as ``job_rows`` gives them: numbers
    as floats (the seed an int), empty cells as None. A file that is not such a table
    (no ``setting`` or ``late_chamfer`` column) is named in the error."""
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        missing = {"job", "scenario", "setting", "method", "split", "seed", "late_chamfer"} - set(reader.fieldnames or [])
        if missing:
            raise SystemExit(f"{path}: not a jobs.csv of experiments.collect (no column {', '.join(sorted(missing))})")
        rows = []
        for r in reader:
            row = {}
            for k, v in r.items():
                if k in TEXT_COLUMNS:
                    row[k] = v
                elif v in ("", None):
                    row[k] = None
                else:
                    try:
                        row[k] = int(v) if k == "seed" else float(v)
                    except ValueError:
                        raise SystemExit(f"{path}: column {k!r} of job {r['job']!r} is not a number: {v!r}") from None
            rows.append(row)
    return rows


def load_sweeps(roots: list[Path]) -> list[dict]:
    """``load_jobs`` of each folder; with several, a job is named ``<folder>/<job>``."""
    if len(roots) == 1:
        return load_jobs(roots[0])
    return [{**j, "job": f"{root.name}/{j['job']}"} for root in roots for j in load_jobs(root)]


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("multirun_dirs", type=Path, nargs="*", metavar="multirun_dir")
    ap.add_argument("--jobs", type=Path, nargs="+", default=[], metavar="JOBS_CSV",
                    help="also the rows of jobs.csv files an earlier collect wrote")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    if not args.multirun_dirs and not args.jobs:
        ap.error("give a multirun folder or --jobs")
    if args.out is None and (len(args.multirun_dirs) > 1 or args.jobs):
        ap.error("--out is required with several multirun folders or with --jobs")
    out = args.out or args.multirun_dirs[0]
    jobs = load_sweeps(args.multirun_dirs) if args.multirun_dirs else []
    if args.multirun_dirs and not jobs:
        raise SystemExit(f"no finished jobs (*/eval/metrics.json) under {' '.join(map(str, args.multirun_dirs))}")
    earlier = [r for path in args.jobs for r in read_jobs_csv(path)]
    out.mkdir(parents=True, exist_ok=True)
    rows = once_per_seed(earlier + job_rows(jobs))
    groups = group_rows(rows)
    write_csv(out / "jobs.csv", rows)
    write_csv(out / "table.csv", groups)
    text = markdown(groups)
    (out / "table.md").write_text(text + "\n")
    plots = []
    for scenario in dict.fromkeys(g["scenario"] for g in groups):
        plots.append(out / f"late_chamfer_{scenario}.png")
        late_chamfer_plot(groups, scenario, plots[-1])
        if motion_ratio_plot(groups, scenario, out / f"motion_ratio_{scenario}.png"):
            plots.append(out / f"motion_ratio_{scenario}.png")
        learned = [g for g in groups if g["scenario"] == scenario and not g["method"].startswith("copy_last")
                   and g.get("time_per_step_s") and g.get("late_chamfer") is not None]
        if learned:
            engine = next((g["engine_per_frame_s"] for g in learned if g.get("engine_per_frame_s")), None)
            short = short_settings([g["setting"] for g in learned])
            pts = [{"label": " ".join(x for x in (g["method"], short[g["setting"]], g["split"][:5])
                                      if x and x != "default"),
                    "time_s": g["time_per_step_s"], "error": g["late_chamfer"]} for g in learned]
            plots.append(out / f"tradeoff_{scenario}.png")
            error_vs_runtime(pts, f"{scenario}: error against run time", plots[-1], engine,
                             ylabel="late-third Chamfer to the simulator (m)")
    print(text)
    print(f"\n{len(jobs)} jobs" + (f" and {len(earlier)} rows of {len(args.jobs)} jobs.csv" if earlier else "")
          + f"; wrote {out / 'table.md'}, {out / 'table.csv'}, {out / 'jobs.csv'}, "
          + ", ".join(map(str, plots)))


if __name__ == "__main__":
    main()
