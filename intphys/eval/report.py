"""Machine-readable (CSV) and human-readable (Markdown) evaluation reports."""

from __future__ import annotations

import csv
from pathlib import Path


def _f(v, fmt=".4f") -> str:
    return "-" if v is None else format(v, fmt)


def write_csv(path: Path, metrics: dict) -> Path:
    """One row per (method, split, material, metric)."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["scenario", "method", "split", "material", "metric", "value"])
        for m, by in metrics["methods"].items():
            for s, v in by.items():
                for metric in ("chamfer", "emd"):
                    for mat, val in (v.get(metric) or {}).items():
                        w.writerow([metrics["scenario"], m, s, mat, metric, val])
                w.writerow([metrics["scenario"], m, s, "all", "time_per_step_s", v.get("time_per_step_s")])
        for s, by in metrics["perception_chamfer"].items():
            for mat, val in by.items():
                w.writerow([metrics["scenario"], "perception", s, mat, "chamfer", val])
        for k, val in metrics["timings"].items():
            w.writerow([metrics["scenario"], "timing", "", "", k, val])
    return path


def write_report(path: Path, metrics: dict, figures: dict) -> Path:
    t = metrics["timings"]
    lines = [f"# Evaluation: {metrics['scenario']} ({metrics['scale']} scale)", "",
             f"Materials: {', '.join(metrics['materials'])}. Distances in metres; rollouts start from the "
             f"inferred cloud of frame 0 and are scored against the simulator's particles at every step.", "",
             "## Rollout error", "",
             "| method | split | episodes | Chamfer | EMD | per material (Chamfer) | s / step |",
             "|---|---|---|---|---|---|---|"]
    for m, by in metrics["methods"].items():
        for s, v in by.items():
            per = ", ".join(f"{k} {_f(x)}" for k, x in (v.get("chamfer") or {}).items())
            lines.append(f"| {m} | {s} | {v['episodes']} | {_f(v['chamfer_mean'])} | {_f(v['emd_mean'])} | "
                         f"{per} | {_f(v.get('time_per_step_s'), '.5f')} |")
    lines += ["", "Learned beats copy-last: " + ", ".join(f"{s}: {'yes' if b else 'no'}"
                                                         for s, b in metrics["beats_copy_last"].items()), "",
              "## Perception error (inferred points vs simulator particles, every frame)", "",
              "| split | " + " | ".join(metrics["materials"]) + " |", "|---|" + "---|" * len(metrics["materials"])]
    mats = metrics["materials"]
    for s, by in metrics["perception_chamfer"].items():
        lines.append(f"| {s} | " + " | ".join(_f(by.get(m)) for m in mats) + " |")
    lines += ["", "## Error against run time", "",
              "| part | time |", "|---|---|",
              f"| perception training | {_f(t['perception_train_s'], '.1f')} s |",
              f"| point extraction | {_f(t['points_per_frame_s'], '.4f')} s / frame |",
              f"| dynamics training | {_f(t['dynamics_train_s'], '.1f')} s |",
              f"| dynamics rollout | {_f(t['dynamics_per_step_s'], '.5f')} s / step, "
              f"{_f(t['dynamics_per_rollout_s'], '.3f')} s / rollout |",
              *([f"| dynamics rollout, bfloat16 products | {_f(t['dynamics_per_step_bf16_s'], '.5f')} s / step |"]
                if t.get("dynamics_per_step_bf16_s") else []),
              f"| physics engine ({t.get('engine', 'genesis')}, same episodes) | {_f(t['engine_per_frame_s'], '.4f')} s / frame |",
              f"| learned speed-up over the engine | {_f(t['speedup_vs_engine'], '.1f')}x |", ""]
    if metrics["stability"]:
        lines += ["## Stiff and extreme cases", "", "| case | episodes | finite | bounded | Chamfer | note |",
                  "|---|---|---|---|---|---|"]
        for r in metrics["stability"]:
            lines.append(f"| {r['case']} | {r.get('episodes', '-')} | {r.get('finite', '-')} | "
                         f"{r.get('bounded', '-')} | {_f(r.get('chamfer'))} | {r.get('note', '')} |")
        lines.append("")
    if figures:
        lines += ["## Figures", ""] + [f"![{k}]({p.name})" for k, (p, _) in figures.items()] + [""]
    path.write_text("\n".join(lines))
    return path
