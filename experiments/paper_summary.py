"""The paper table at a glance: every scene x method x split in one table, from the
collected folders under ``experiments/results/``.

    python -m experiments.paper_summary [--sources experiments/paper_table_sources.yaml] [--out DIR]
                                        [--readme experiments/README.md]

The methods of ``paper_table`` were run and collected at different times, some on more
than one dataset or setting, so one collected folder does not hold the table. The sources
file names, for each scene and method, the folder (its ``jobs.csv``: one row per job,
method and split, written by ``python -m experiments.collect``) and the setting whose rows
to take. Each method row is paired with the copy-last row of the same job and split:
copy-last from the same start (the inferred cloud, or the simulator's particles for the
baselines trained on them), the floor every model has to beat. The ratio of the two late
Chamfers is taken per seed, then averaged, so a seed with an easier dataset or start does
not weigh more. Writes ``table.md``, ``table.csv`` and ``late_chamfer_ratio.png`` under
``--out`` (default ``experiments/results/paper_table_summary``) and, with ``--readme
experiments/README.md``, the table into that file's marked block.

Glossary: a *source* is one (scene, method) entry of the sources file; a *pair* one
job's method row and its copy-last row for one split.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import yaml  # noqa: E402

from experiments.collect import _mean_std, _pm, write_csv  # noqa: E402
from experiments.results_table import SPLIT_ORDER  # noqa: E402

HERE = Path(__file__).resolve().parent
DEFAULT_SOURCES = HERE / "paper_table_sources.yaml"
DEFAULT_OUT = HERE / "results" / "paper_table_summary"
SOURCE_KEYS = ("results", "setting", "method")


def load_sources(path: Path) -> dict[str, dict[str, dict]]:
    """``{scene: {method label: {results, setting, method}}}`` from the sources file;
    ``setting`` defaults to ``default``, ``method`` (the name in jobs.csv) to the label.
    An entry with an unknown key or without ``results`` is an error naming it."""
    raw = yaml.safe_load(Path(path).read_text()) or {}
    out: dict[str, dict[str, dict]] = {}
    for scene, methods in raw.items():
        out[scene] = {}
        for label, entry in (methods or {}).items():
            entry = entry or {}
            unknown = sorted(set(entry) - set(SOURCE_KEYS))
            if unknown or "results" not in entry:
                raise ValueError(f"{path}: {scene}.{label}: keys {sorted(entry)}; expected 'results' "
                                 f"and optionally 'setting', 'method' (unknown: {unknown})")
            out[scene][label] = {"results": str(entry["results"]), "setting": str(entry.get("setting", "default")),
                                 "method": str(entry.get("method", label))}
    return out


def read_jobs(path: Path) -> list[dict]:
    """Rows of a collected ``jobs.csv``; numbers as float, empty cells as None."""
    if not path.is_file():
        raise FileNotFoundError(f"no collected jobs file {path} (python -m experiments.collect ... --out {path.parent})")
    out = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            row = {}
            for k, v in r.items():
                if k in ("job", "scenario", "setting", "method", "split"):
                    row[k] = v
                else:
                    try:
                        row[k] = float(v) if v not in ("", None) else None
                    except ValueError:
                        row[k] = v
            out.append(row)
    return out


def pairs(rows: list[dict], scene: str, method: str, setting: str) -> list[tuple[dict, dict]]:
    """(method row, copy-last row of the same job and split) for each of ``method``'s rows
    of ``scene`` and ``setting``. No such row, or a job without exactly one copy-last row
    for a split, is an error that names what the file holds."""
    mine = [r for r in rows if r["scenario"] == scene and r["method"] == method and r["setting"] == setting]
    if not mine:
        have = sorted({(r["scenario"], r["setting"], r["method"]) for r in rows})
        raise ValueError(f"no rows of {scene} / {method} / setting {setting!r}; the file holds {have}")
    out = []
    for r in mine:
        floor = [c for c in rows if c["job"] == r["job"] and c["split"] == r["split"]
                 and c["method"].startswith("copy_last")]
        if len(floor) != 1:
            raise ValueError(f"job {r['job']} ({method}, {r['split']}) has {len(floor)} copy-last rows, expected 1")
        out.append((r, floor[0]))
    return out


def _start(copy_last_method: str) -> str:
    return "particles" if "particle" in copy_last_method else "inferred"


def summary_rows(sources: dict[str, dict[str, dict]], results_dir: Path) -> list[dict]:
    """One row per scene, method and split: means and sample stds over the seeds of the
    late Chamfer, copy-last's from the same start, their per-seed ratio, the motion ratio
    per material, the scene quantities' last-frame error and the run time per step."""
    out, jobs_files = [], {}                     # one read per jobs file: several methods share one
    for scene, methods in sources.items():
        for label, src in methods.items():
            if src["results"] not in jobs_files:
                jobs_files[src["results"]] = read_jobs(results_dir / src["results"] / "jobs.csv")
            rows = jobs_files[src["results"]]
            by_split: dict[str, list[tuple[dict, dict]]] = {}
            for r, c in pairs(rows, scene, src["method"], src["setting"]):
                by_split.setdefault(r["split"], []).append((r, c))
            for split in sorted(by_split, key=lambda s: SPLIT_ORDER.index(s) if s in SPLIT_ORDER else 99):
                ps = by_split[split]
                g = {"scenario": scene, "method": label, "split": split, "n": len(ps),
                     "seeds": " ".join(str(int(r["seed"])) for r, _ in ps), "start": _start(ps[0][1]["method"]),
                     "source": f"{src['results']} ({src['setting']})"}
                g["late_chamfer"], g["late_chamfer_std"] = _mean_std([r["late_chamfer"] for r, _ in ps])
                g["copy_last_late_chamfer"], _ = _mean_std([c["late_chamfer"] for _, c in ps])
                ratios = [r["late_chamfer"] / c["late_chamfer"] for r, c in ps
                          if r["late_chamfer"] is not None and c["late_chamfer"]]
                g["ratio"], g["ratio_std"] = _mean_std(ratios)
                extra = [k for k in ps[0][0] if k.startswith("motion_ratio.") or k.endswith("_last_error")]
                for k in extra:
                    g[k], g[f"{k}_std"] = _mean_std([r.get(k) for r, _ in ps])
                    if k.endswith("_last_error"):
                        g[f"copy_last_{k}"], _ = _mean_std([c.get(k) for _, c in ps])
                g["time_per_step_s"], _ = _mean_std([r.get("time_per_step_s") for r, _ in ps])
                out.append(g)
    return out


def markdown(groups: list[dict]) -> str:
    """The table: one line per scene, method and split."""
    head = ["scene", "method", "split", "seeds", "late Chamfer (m)", "copy-last's (same start)", "x copy-last",
            "motion ratio", "last-frame error (copy-last's)", "s / step"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for g in groups:
        motion = ", ".join(f"{k.split('.', 1)[1]} {_pm(g, k, '.2f')}" for k in g
                           if k.startswith("motion_ratio.") and not k.endswith("_std"))
        quants = ", ".join(f"{k.replace('_last_error', '')} {_pm(g, k, '.3f')} ({g[f'copy_last_{k}']:.3f})"
                           for k in g if k.endswith("_last_error") and not k.startswith("copy_last_")
                           and g.get(k) is not None and g.get(f"copy_last_{k}") is not None)
        cells = [g["scenario"], g["method"], g["split"], f"{g['n']} ({g['seeds']})", _pm(g, "late_chamfer", ".4f"),
                 f"{g['copy_last_late_chamfer']:.4f} ({g['start']})", _pm(g, "ratio", ".2f"), motion or "-",
                 quants or "-", "-" if g.get("time_per_step_s") is None else format(g["time_per_step_s"], ".4f")]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def ratio_plot(groups: list[dict], path: Path) -> None:
    """Bars of the late Chamfer as a multiple of copy-last's, per scene and split (x) and
    method (colour); error bars = std over seeds; copy-last = 1 (dashed)."""
    cells = list(dict.fromkeys((g["scenario"], g["split"]) for g in groups))
    methods = list(dict.fromkeys(g["method"] for g in groups))
    width = 0.8 / max(len(methods), 1)
    fig, ax = plt.subplots(figsize=(max(6.0, 1.4 * len(cells)), 3.6))
    for m_i, method in enumerate(methods):
        xs, ys, es = [], [], []
        for c_i, cell in enumerate(cells):
            g = next((g for g in groups if (g["scenario"], g["split"]) == cell and g["method"] == method), None)
            if g is not None and g["ratio"] is not None:
                xs.append(c_i + (m_i - (len(methods) - 1) / 2) * width)
                ys.append(g["ratio"])
                es.append(g["ratio_std"] or 0.0)
        ax.bar(xs, ys, width, yerr=es, capsize=2, label=method)
    ax.axhline(1.0, color="k", ls="--", lw=1, label="copy-last")
    ax.set_xticks(range(len(cells)), [f"{s}\n{sp}" for s, sp in cells], fontsize=8)
    ax.set_ylabel("late Chamfer / copy-last's")
    ax.set_title("paper_table, small scale: mean ± std over seeds")
    ax.legend(fontsize=7, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


README = HERE / "README.md"
BEGIN, END = "<!-- paper_summary: begin -->", "<!-- paper_summary: end -->"


def readme_block(text: str) -> str:
    """The table between the markers of experiments/README.md (the markers are an error
    to miss: the README's glance table would go stale unseen)."""
    if BEGIN not in text or END not in text:
        raise ValueError(f"no '{BEGIN}' ... '{END}' block in the README")
    return text.split(BEGIN, 1)[1].split(END, 1)[0].strip("\n")


def write_readme_block(path: Path, table: str) -> None:
    """Replace the table between the markers of ``path`` with ``table``."""
    text = path.read_text()
    readme_block(text)                                       # the markers are there
    head, rest = text.split(BEGIN, 1)
    path.write_text(f"{head}{BEGIN}\n{table}\n{END}{rest.split(END, 1)[1]}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sources", type=Path, default=DEFAULT_SOURCES)
    ap.add_argument("--results", type=Path, default=HERE / "results", help="folder of the collected folders")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--readme", type=Path, default=None,
                    help=f"also write the table into this file's '{BEGIN}' block (experiments/README.md)")
    args = ap.parse_args(argv)
    groups = summary_rows(load_sources(args.sources), args.results)
    args.out.mkdir(parents=True, exist_ok=True)
    table = markdown(groups)
    (args.out / "table.md").write_text(table + "\n")
    write_csv(args.out / "table.csv", groups)
    ratio_plot(groups, args.out / "late_chamfer_ratio.png")
    if args.readme is not None:
        write_readme_block(args.readme, table)
    print(table)
    print(f"wrote {args.out / 'table.md'}, table.csv, late_chamfer_ratio.png")


if __name__ == "__main__":
    main()
