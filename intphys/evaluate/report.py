"""Machine-readable (CSV) and human-readable (Markdown) evaluation reports."""

from __future__ import annotations

import csv
from pathlib import Path

PER_MATERIAL = ("chamfer", "emd", "chamfer_matched", "late_chamfer", "motion_ratio", "centroid_error")
QUANTITY_VALUES = ("pred_last", "sim_last", "last_abs_error")


def _f(v, fmt=".4f") -> str:
    return "-" if v is None else format(v, fmt)


def _csv_rows(metrics: dict):
    """(method, split, material, metric, value) of every number in ``metrics``."""
    for m, by in metrics["methods"].items():
        for s, v in by.items():
            for metric in PER_MATERIAL:
                for mat, val in (v.get(metric) or {}).items():
                    yield m, s, mat, metric, val
            for mat, a in (v.get("above_floor") or {}).items():
                yield m, s, mat, "late_chamfer_over_floor", a["ratio"]
                yield m, s, mat, "late_chamfer_above_floor_m", a["difference_m"]
            for name, q in (v.get("quantities") or {}).items():
                for key in QUANTITY_VALUES:
                    yield m, s, "all", f"{name}_{key}", q[key]
            for key in ("mean", "late", "last"):
                if v.get("particle_error"):
                    yield m, s, "all", f"particle_error_{key}", v["particle_error"][key]
            yield m, s, "all", "time_per_step_s", v.get("time_per_step_s")
    for s, by in metrics["perception_chamfer"].items():
        for mat, val in by.items():
            yield "perception", s, mat, "chamfer", val
    for s, f in metrics.get("perception_floor", {}).items():
        for key in ("chamfer_matched", "late_chamfer"):
            for mat, val in f[key].items():
                yield "perception_floor", s, mat, key, val
    for k, val in metrics["timings"].items():
        yield "timing", "", "", k, val


def write_csv(path: Path, metrics: dict) -> Path:
    """One row per (method, split, material, metric)."""
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["scenario", "method", "split", "material", "metric", "value"])
        for row in _csv_rows(metrics):
            w.writerow([metrics["scenario"], *row])
    return path


def _rollout_error(metrics: dict) -> list[str]:
    lines = ["## Rollout error", "",
             "| method | split | episodes | Chamfer | EMD | per material (Chamfer) | s / step |",
             "|---|---|---|---|---|---|---|"]
    for m, by in metrics["methods"].items():
        for s, v in by.items():
            per = ", ".join(f"{k} {_f(x)}" for k, x in (v.get("chamfer") or {}).items())
            lines.append(f"| {m} | {s} | {v['episodes']} | {_f(v['chamfer_mean'])} | {_f(v['emd_mean'])} | "
                         f"{per} | {_f(v.get('time_per_step_s'), '.5f')} |")
    for m, by in metrics["methods"].items():
        held = {s: v["empty_decodes"] for s, v in by.items() if v.get("empty_decodes")}
        if held:
            lines += ["", f"{m}: decodes with no occupied voxel for a class, whose points were held from "
                      "the step before (step x class, summed over episodes): "
                      + ", ".join(f"{s} {n}" for s, n in held.items()) + "."]
    tol = metrics.get("tie_tolerance", 0.0)
    verdicts = ", ".join(f"{s}: {v}" for s, v in metrics.get("versus_copy_last", {}).items())
    return lines + ["", f"Learned against copy-last (mean Chamfer; a tie within {100 * tol:.0f} %): "
                        f"{verdicts or '-'}.", ""]


def _motion(metrics: dict) -> list[str]:
    lines = ["## Motion and density-matched Chamfer", "",
             "Motion ratio: sum over steps and episodes of d_pred · d_sim / sum of |d_sim|², with d the "
             "centroid's displacement from frame 0 (1: moves as the simulator's matter, 0: copy-last). "
             "Chamfer (matched): the simulator's particles thinned by farthest point sampling to the "
             "predicted cloud's size; late: the last third of the steps. x floor / above floor: late "
             "Chamfer over / minus the floor's late third (perception or subset floor, below).", "",
             "| method | split | material | motion ratio | centroid error | Chamfer (matched) | late Chamfer "
             "| x floor | above floor | skipped steps |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for m, by in metrics["methods"].items():
        for s, v in by.items():
            for mat in v.get("late_chamfer") or {}:
                a = (v.get("above_floor") or {}).get(mat, {})
                lines.append(f"| {m} | {s} | {mat} | {_f(v['motion_ratio'][mat], '.3f')} | "
                             f"{_f(v['centroid_error'][mat])} | {_f(v['chamfer_matched'][mat])} | "
                             f"{_f(v['late_chamfer'][mat])} | {_f(a.get('ratio'), '.2f')} | "
                             f"{_f(a.get('difference_m'))} | {v['motion_skipped_steps'][mat]} |")
    return lines + [""]


def _validation(metrics: dict) -> list[str]:
    """The training probe's validation rollouts (the split that picks defaults), when the model has them."""
    v = metrics.get("validation")
    if not v:
        return []
    return ["## Validation (training probe)", "",
            f"Mean of the last {v['epochs']} epochs of the dynamics stage's `curve.csv` (whole validation "
            f"episodes from frame 0, free materials together): late Chamfer {_f(v['late_chamfer'])} against "
            f"copy-last's {_f(v['copy_last_late_chamfer'])}, motion ratio {_f(v['motion_ratio'], '.3f')}.", ""]


def _floor(metrics: dict) -> list[str]:
    floors = metrics.get("perception_floor") or {}
    if not floors:
        return ["## Perception floor", "", "No floor was computed.", ""]
    title = ("Subset floor (the baseline's particle subset of each frame, density-matched Chamfer: "
             "the score of a model that moved every particle exactly as the simulator)"
             if metrics.get("floor_source") == "particle subset"
             else "Perception floor (inferred cloud of each frame, density-matched Chamfer)")
    lines = [f"## {title}", "",
             "| split | material | rollout frames | late third | skipped frames |", "|---|---|---|---|---|"]
    for s, f in floors.items():
        for mat in f["chamfer_matched"]:
            lines.append(f"| {s} | {mat} | {_f(f['chamfer_matched'][mat])} | {_f(f['late_chamfer'][mat])} | "
                         f"{f['skipped_steps'][mat]} |")
    return lines + [""]


def _particle_error(metrics: dict) -> list[str]:
    rows = [(m, s, v["particle_error"]) for m, by in metrics["methods"].items() for s, v in by.items()
            if v.get("particle_error")]
    if not rows:
        return []
    lines = ["## Per-particle error (with correspondence)", "",
             "Each predicted point against the same simulator particle at the same frame (the start is a "
             "subset of the simulator's particles and keeps its order), metres.", "",
             "| method | split | all steps | late third | last step | skipped steps |", "|---|---|---|---|---|---|"]
    for m, s, e in rows:
        lines.append(f"| {m} | {s} | {_f(e['mean'])} | {_f(e['late'])} | {_f(e['last'])} | {e['skipped_steps']} |")
    return lines + [""]


def _quantities(metrics: dict) -> list[str]:
    if not metrics.get("quantities"):
        return []
    lines = ["## Scene quantities (prediction against the simulator)", "",
             "| method | split | quantity | unit | predicted, last frame | simulator, last frame "
             "| last-frame error | episodes | skipped |",
             "|---|---|---|---|---|---|---|---|---|"]
    for m, by in metrics["methods"].items():
        for s, v in by.items():
            for name, q in (v.get("quantities") or {}).items():
                lines.append(f"| {m} | {s} | {name} | {q['unit']} | {_f(q['pred_last'])} | {_f(q['sim_last'])} | "
                             f"{_f(q['last_abs_error'])} | {q['episodes']} | {q['skipped']} |")
    return lines + ["", "Last-frame error: |predicted - simulator| at each rollout's last step, mean over "
                        "episodes (for cube_position_error: the cubes' centre distance).", ""]


def _perception(metrics: dict) -> list[str]:
    mats = metrics["materials"]
    lines = ["## Perception error (inferred points vs simulator particles, every frame)", "",
             "| split | " + " | ".join(mats) + " |", "|---|" + "---|" * len(mats)]
    for s, by in metrics["perception_chamfer"].items():
        lines.append(f"| {s} | " + " | ".join(_f(by.get(m)) for m in mats) + " |")
    return lines + [""]


def _timings(t: dict) -> list[str]:
    bf16_label = "bfloat16 products" + ("" if t.get("bf16_native", True) else " (emulated: no native bfloat16 on this CPU)")
    return ["## Error against run time", "",
            "| part | time |", "|---|---|",
            f"| perception training | {_f(t['perception_train_s'], '.1f')} s |",
            f"| point extraction | {_f(t['points_per_frame_s'], '.4f')} s / frame |",
            f"| dynamics training | {_f(t['dynamics_train_s'], '.1f')} s |",
            f"| dynamics rollout | {_f(t['dynamics_per_step_s'], '.5f')} s / step, "
            f"{_f(t['dynamics_per_rollout_s'], '.3f')} s / rollout |",
            *([f"| dynamics rollout, {bf16_label} | {_f(t['dynamics_per_step_bf16_s'], '.5f')} s / step |"]
              if t.get("dynamics_per_step_bf16_s") else []),
            f"| physics engine ({t.get('engine', 'genesis')}, same episodes) | "
            f"{_f(t['engine_per_frame_s'], '.4f')} s / frame |",
            f"| learned speed-up over the engine | {_f(t['speedup_vs_engine'], '.1f')}x |", ""]


def _stability(rows: list[dict]) -> list[str]:
    if not rows:
        return []
    lines = ["## Stiff and extreme cases", "",
             "Bounded: finite and no predicted point faster than the simulator's own limit "
             "(`generate.checks.max_speed_m_s`); clamped: point-steps held at the scene bounds (the "
             "table is the lower bound, so resting matter counts there).", "",
             "| case | episodes | finite | bounded | max speed (m/s) | clamped | Chamfer | note |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['case']} | {r.get('episodes', '-')} | {r.get('finite', '-')} | "
                     f"{r.get('bounded', '-')} | {_f(r.get('max_speed_m_s'), '.2f')} | {r.get('clamped', '-')} | "
                     f"{_f(r.get('chamfer'))} | {r.get('note', '')} |")
    return lines + [""]


def write_report(path: Path, metrics: dict, figures: dict) -> Path:
    start = ("the inferred cloud of frame 0" if metrics.get("source", "inferred") == "inferred"
             else "the simulator's particles of frame 0 (the model's particle subset)")
    lines = [f"# Evaluation: {metrics['scenario']} ({metrics['scale']} scale), model: {metrics.get('model', 'learned')}",
             "", f"Materials: {', '.join(metrics['materials'])}. Distances in metres; rollouts start from "
             f"{start} and are scored against the simulator's particles at every step.", "",
             *_rollout_error(metrics), *_motion(metrics), *_validation(metrics), *_floor(metrics),
             *_particle_error(metrics),
             *_quantities(metrics),
             *_perception(metrics), *_timings(metrics["timings"]), *_stability(metrics["stability"])]
    if metrics.get("rollouts_dir"):
        lines += ["## Saved rollouts", "", f"Every method's predicted clouds: `{metrics['rollouts_dir']}/<split>/"
                  "<episode>.h5`, one group per method (`points` (H, N, 3), `class_id` (N,); "
                  "`intphys.evaluate.rollout_files.read_rollouts`).", ""]
    if figures:
        lines += ["## Figures", ""] + [f"![{k}]({p.name})" for k, (p, _) in figures.items()] + [""]
    path.write_text("\n".join(lines))
    return path
