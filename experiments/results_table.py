"""The results table of the README: methods x splits from finished evaluation runs.

    python -m experiments.results_table outputs/fluid_pour/small/<time> [more run dirs ...]

Each run folder holds ``eval/metrics.json``. A run's ``learned`` rows are named after its
model (``learned`` from inferred clouds, or the baseline it trained, e.g. ``gt_particles``);
copy-last appears once per start (inferred cloud or simulator particles), since it is the
reference each model has to beat from the same start. Columns: mean Chamfer over the
rollout, the late-third density-matched Chamfer (``late_chamfer``), the motion ratio per
material and the last-frame error of the scene's physical quantities.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def _f(v, fmt=".4f") -> str:
    return "-" if v is None else format(v, fmt)


def rows(metrics: dict) -> list[dict]:
    """One row per (method, split) of one run."""
    out = []
    model, source = metrics.get("model", "learned"), metrics.get("source", "inferred")
    for method, by_split in metrics["methods"].items():
        if method == "copy_last":
            name = f"copy_last ({'inferred' if source == 'inferred' else 'particle'} start)"
        else:
            name = method.replace("learned", model, 1)
        for split, v in by_split.items():
            if not v.get("episodes"):
                continue
            out.append({"scenario": metrics["scenario"], "method": name, "split": split,
                        "chamfer": v.get("chamfer_mean"), "late_chamfer": v.get("late_chamfer_mean"),
                        "motion_ratio": v.get("motion_ratio") or {}, "time_per_step_s": v.get("time_per_step_s"),
                        "quantities": {q: r.get("last_abs_error") for q, r in (v.get("quantities") or {}).items()},
                        # with correspondence only (the baselines on the simulator's particles)
                        "particle_error": (v.get("particle_error") or {}).get("mean")})
    return out


SPLIT_ORDER = ("test", "extrapolate")


def ordered(all_rows: list[dict]) -> list[dict]:
    """Scenes in the order given; the learned model, the baselines, copy-last; test, extrapolate."""
    scenes = list(dict.fromkeys(r["scenario"] for r in all_rows))

    def key(r):
        split = SPLIT_ORDER.index(r["split"]) if r["split"] in SPLIT_ORDER else len(SPLIT_ORDER)
        rank = 0 if r["method"].startswith("learned") else 2 if r["method"].startswith("copy_last") else 1
        return scenes.index(r["scenario"]), rank, r["method"], split

    return sorted(all_rows, key=key)


def table(all_rows: list[dict]) -> str:
    """Markdown table of ``rows`` (several runs, one or more scenes)."""
    lines = ["| scene | method | split | Chamfer | late Chamfer | motion ratio | last-frame error |",
             "|---|---|---|---|---|---|---|"]
    for r in all_rows:
        motion = ", ".join(f"{m} {_f(x, '.2f')}" for m, x in r["motion_ratio"].items()) or "-"
        quant = ", ".join(f"{q} {_f(x, '.3f')}" for q, x in r["quantities"].items()) or "-"
        lines.append(f"| {r['scenario']} | {r['method']} | {r['split']} | {_f(r['chamfer'])} | "
                     f"{_f(r['late_chamfer'])} | {motion} | {quant} |")
    return "\n".join(lines)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path, nargs="+", help="run folders (each with eval/metrics.json)")
    args = ap.parse_args(argv)
    all_rows, seen = [], set()
    for run in args.runs:
        path = run / "eval" / "metrics.json"
        if not path.exists():
            raise SystemExit(f"{path}: no evaluation here (run python run.py ... stage=evaluate first)")
        for r in rows(json.loads(path.read_text())):
            key = (r["scenario"], r["method"], r["split"])
            if key not in seen:          # copy-last from the same start is the same in every run
                seen.add(key)
                all_rows.append(r)
    print(table(ordered(all_rows)))


if __name__ == "__main__":
    main()
