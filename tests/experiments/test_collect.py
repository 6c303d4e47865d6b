"""experiments.collect: a multirun folder -> trade-off table, CSV and one plot per scene."""

import csv
import json

import pytest
import yaml

from experiments.collect import load_jobs, main


def fake_job(root, name, scenario, chamfer, step_s, overrides):
    """A finished multirun job: eval/metrics.json (the keys the collector reads) + overrides."""
    job = root / name
    (job / "eval").mkdir(parents=True)
    (job / ".hydra").mkdir()
    (job / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(overrides))
    split = {"chamfer_mean": chamfer, "emd_mean": 2 * chamfer, "time_per_step_s": step_s}
    metrics = {"scenario": scenario, "avg_neighbours": 12.5,
               "methods": {"learned": {"test": split, "extrapolate": {"chamfer_mean": None}},
                           "copy_last": {"test": {"chamfer_mean": 0.09}}},
               "timings": {"points_per_frame_s": 0.05, "engine_per_frame_s": 0.12}}
    (job / "eval" / "metrics.json").write_text(json.dumps(metrics))


def test_collects_every_finished_job_and_plots_each_scene(tmp_path, capsys):
    fake_job(tmp_path, "0", "fluid_pour", 0.05, 0.001, ["dynamics.network.steps=1"])
    fake_job(tmp_path, "1", "fluid_pour", 0.04, 0.003, ["dynamics.network.steps=3"])
    fake_job(tmp_path, "10", "granular_push", 0.07, 0.002, ["scenario=granular_push"])
    (tmp_path / "3").mkdir()                                   # an unfinished job is skipped
    jobs = load_jobs(tmp_path)
    assert [(j["job"], j["split"]) for j in jobs] == [("0", "test"), ("1", "test"), ("10", "test")]
    main([str(tmp_path), "--out", str(tmp_path / "out")])
    out = tmp_path / "out"
    table = (out / "tradeoff.md").read_text().splitlines()
    assert len(table) == 2 + 3 and "dynamics.network.steps=3" in table[3] and "0.0400" in table[3]
    rows = list(csv.DictReader(open(out / "tradeoff.csv")))
    assert [float(r["chamfer"]) for r in rows] == [0.05, 0.04, 0.07]
    assert (out / "tradeoff_fluid_pour.png").stat().st_size > 1000
    assert (out / "tradeoff_granular_push.png").stat().st_size > 1000
    assert "tradeoff_granular_push.png" in capsys.readouterr().out


def test_plot_labels_name_what_the_jobs_vary():
    from experiments.collect import point_labels

    jobs = [{"job": "0", "overrides": "scenario=a dynamics.network.steps=1 dynamics.graph.delta_scale=1.0"},
            {"job": "1", "overrides": "scenario=a dynamics.network.steps=2 dynamics.graph.delta_scale=1.0"}]
    assert point_labels(jobs) == ["steps=1", "steps=2"]
    assert point_labels(jobs[:1]) == ["job 0"]


def test_a_folder_without_finished_jobs_says_so(tmp_path):
    with pytest.raises(SystemExit, match="no finished jobs"):
        main([str(tmp_path)])
