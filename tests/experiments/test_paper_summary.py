"""experiments.paper_summary: collected jobs files with known numbers -> the known table
(per-seed ratios to copy-last from the same job, then mean +- std), clear errors for a
bad sources file, and the committed summary rebuilt from the committed results."""

import csv
import math

import pytest

from experiments.paper_summary import (
    DEFAULT_OUT,
    DEFAULT_SOURCES,
    HERE,
    README,
    load_sources,
    main,
    markdown,
    readme_block,
    summary_rows,
)

FIELDS = ["job", "scenario", "setting", "method", "split", "seed", "chamfer", "late_chamfer", "time_per_step_s",
          "motion_ratio.granular", "push_displacement_last_error"]


def write_jobs(folder, rows):
    folder.mkdir(parents=True)
    with open(folder / "jobs.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        w.writeheader()
        for r in rows:
            w.writerow(r)


def job(name, method, seed, late, start="inferred", floor=0.04, split="test", setting="default"):
    """One job's method row and its copy-last row for one split."""
    base = {"job": name, "scenario": "granular_push", "setting": setting, "split": split, "seed": seed,
            "chamfer": 0.03}
    return [{**base, "method": method, "late_chamfer": late, "time_per_step_s": 0.01, "motion_ratio.granular": 1.0,
             "push_displacement_last_error": 0.02},
            {**base, "method": f"copy_last ({start} start)", "late_chamfer": floor, "time_per_step_s": 1e-5,
             "motion_ratio.granular": 0.0, "push_displacement_last_error": 0.08}]


@pytest.fixture
def results(tmp_path):
    # ours: seeds with copy-last 0.04 and 0.08, late 0.02 and 0.02 -> ratios 0.5 and 0.25
    write_jobs(tmp_path / "ours_runs", job("a/0", "learned", 0, 0.02, floor=0.04)
               + job("a/1", "learned", 1, 0.02, floor=0.08)
               + job("b/0", "learned", 0, 0.5, setting="other"))        # another setting: not taken
    write_jobs(tmp_path / "oracle_runs", job("c/0", "gt_particles", 0, 0.01, start="particle", floor=0.02))
    sources = tmp_path / "sources.yaml"
    sources.write_text("granular_push:\n"
                       "  ours: {results: ours_runs, method: learned}\n"
                       "  gt_particles: {results: oracle_runs}\n")
    return tmp_path, sources


def test_ratios_are_taken_per_seed_then_averaged(results):
    root, sources = results
    ours, oracle = summary_rows(load_sources(sources), root)
    assert (ours["method"], ours["n"], ours["seeds"], ours["start"]) == ("ours", 2, "0 1", "inferred")
    assert ours["late_chamfer"] == pytest.approx(0.02) and ours["late_chamfer_std"] == pytest.approx(0.0)
    assert ours["copy_last_late_chamfer"] == pytest.approx(0.06)
    # the mean of 0.5 and 0.25, not 0.02 / 0.06
    assert ours["ratio"] == pytest.approx(0.375)
    assert ours["ratio_std"] == pytest.approx(math.sqrt(2 * 0.125 ** 2))
    assert ours["push_displacement_last_error"] == pytest.approx(0.02)
    assert ours["copy_last_push_displacement_last_error"] == pytest.approx(0.08)
    assert (oracle["start"], oracle["n"], oracle["ratio"]) == ("particles", 1, pytest.approx(0.5))
    table = markdown([ours, oracle])
    assert "| granular_push | ours | test | 2 (0 1) | 0.0200 ± 0.0000 | 0.0600 (inferred) | 0.38 ± 0.18 |" in table
    assert "| granular_push | gt_particles | test | 1 (0) | 0.0100 | 0.0200 (particles) | 0.50 |" in table


def test_writes_table_csv_plot_and_the_readme_block(results, capsys):
    root, sources = results
    out = root / "summary"
    readme = root / "README.md"
    readme.write_text("intro\n<!-- paper_summary: begin -->\nold table\n<!-- paper_summary: end -->\nrest\n")
    main(["--sources", str(sources), "--results", str(root), "--out", str(out), "--readme", str(readme)])
    text = readme.read_text()
    assert text.startswith("intro\n") and text.endswith("rest\n") and "old table" not in text
    assert readme_block(text) == (out / "table.md").read_text().strip("\n")
    assert (out / "table.md").read_text().count("| granular_push |") == 2
    with open(out / "table.csv") as fh:
        assert [r["method"] for r in csv.DictReader(fh)] == ["ours", "gt_particles"]
    assert (out / "late_chamfer_ratio.png").stat().st_size > 0
    assert "wrote" in capsys.readouterr().out


def test_a_setting_without_rows_names_what_the_file_holds(results):
    root, sources = results
    sources.write_text("granular_push:\n  ours: {results: ours_runs, method: learned, setting: missing}\n")
    with pytest.raises(ValueError, match="setting 'missing'.*'other'"):
        summary_rows(load_sources(sources), root)


def test_a_job_without_its_copy_last_row_is_an_error(tmp_path):
    write_jobs(tmp_path / "runs", job("a/0", "learned", 0, 0.02)[:1])
    sources = tmp_path / "s.yaml"
    sources.write_text("granular_push:\n  ours: {results: runs, method: learned}\n")
    with pytest.raises(ValueError, match="job a/0 .* 0 copy-last rows"):
        summary_rows(load_sources(sources), tmp_path)


def test_bad_sources_are_named(tmp_path):
    sources = tmp_path / "s.yaml"
    sources.write_text("granular_push:\n  ours: {result: runs}\n")
    with pytest.raises(ValueError, match="granular_push.ours.*unknown: \\['result'\\]"):
        load_sources(sources)
    sources.write_text("granular_push:\n  ours: {results: nowhere}\n")
    with pytest.raises(FileNotFoundError, match="nowhere"):
        summary_rows(load_sources(sources), tmp_path)


def test_the_committed_summary_is_what_the_committed_results_give():
    """experiments/results/paper_table_summary/table.md is rebuilt from the committed jobs
    files: a result added without re-running the summary fails here."""
    groups = summary_rows(load_sources(DEFAULT_SOURCES), HERE / "results")
    assert {g["scenario"] for g in groups} == {"fluid_pour", "fluid_cube_shake", "granular_push"}
    assert all(g["split"] in ("test", "extrapolate") for g in groups)
    assert (DEFAULT_OUT / "table.md").read_text() == markdown(groups) + "\n"
    assert readme_block(README.read_text()) == markdown(groups)


def test_a_readme_without_the_markers_is_an_error():
    with pytest.raises(ValueError, match="paper_summary: begin"):
        readme_block("no table here")
