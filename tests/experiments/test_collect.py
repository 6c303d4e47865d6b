"""experiments.collect: a multirun folder with known numbers -> the known table (mean +- std
over seeds), the per-job CSV and the plots."""

import csv
import json

import pytest
import yaml

from experiments.collect import group_rows, job_rows, load_jobs, main, setting_label, short_settings


def fake_job(root, name, overrides, late, chamfer=0.05, model="learned", scenario="granular_push", seed=0,
             step_s=0.002, motion=0.8, validation=None):
    """A finished multirun job: eval/metrics.json with the keys the collector reads + overrides."""
    job = root / name
    (job / "eval").mkdir(parents=True)
    (job / ".hydra").mkdir()
    (job / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(overrides))

    def split(late_value, motion_value, step):
        return {"episodes": 2, "chamfer_mean": chamfer, "late_chamfer_mean": late_value, "time_per_step_s": step,
                "motion_ratio": {"granular": motion_value},
                "quantities": {"push_displacement": {"last_abs_error": 2 * late_value}}}

    metrics = {"scenario": scenario, "model": model, "source": "inferred", "seed": seed,
               "methods": {"learned": {"test": split(late, motion, step_s), "extrapolate": {"episodes": 0}},
                           "learned_bf16": {"test": split(late, motion, step_s / 2)},
                           "copy_last": {"test": split(0.09, 0.0, 1e-5)}},
               "timings": {"engine_per_frame_s": 0.12}}
    if validation is not None:          # the training curve's tail (late Chamfer, copy-last's)
        metrics["validation"] = {"epochs": 10, "late_chamfer": validation[0], "motion_ratio": 0.9,
                                 "copy_last_late_chamfer": validation[1]}
    (job / "eval" / "metrics.json").write_text(json.dumps(metrics))


def grid(root):
    """2 settings x 3 seeds (late Chamfer 0.01/0.02/0.03 and 0.05/0.05/0.05) and one unfinished job."""
    for i, (ablation, seed, late) in enumerate([("none", 0, 0.01), ("none", 1, 0.02), ("none", 2, 0.03),
                                                ("no_spacing", 0, 0.05), ("no_spacing", 1, 0.05),
                                                ("no_spacing", 2, 0.05)]):
        fake_job(root, str(i), [f"ablation={ablation}", f"seed={seed}"], late, seed=seed)
    (root / "6").mkdir()


def test_seeds_are_averaged_into_mean_and_std(tmp_path):
    grid(tmp_path)
    jobs = load_jobs(tmp_path)
    assert [j["job"] for j in jobs] == ["0", "1", "2", "3", "4", "5"]
    rows = job_rows(jobs)
    assert len(rows) == 6 * 2                           # learned + copy-last, test only (bf16 and empty left out)
    groups = {(g["setting"], g["method"]): g for g in group_rows(rows)}
    ours = groups["ablation=none", "learned"]
    assert ours["n"] == 3 and ours["seeds"] == "0 1 2"
    assert ours["late_chamfer"] == pytest.approx(0.02) and ours["late_chamfer_std"] == pytest.approx(0.01)
    assert ours["push_displacement_last_error"] == pytest.approx(0.04)
    assert groups["ablation=no_spacing", "learned"]["late_chamfer_std"] == pytest.approx(0.0)
    assert groups["ablation=none", "copy_last (inferred start)"]["motion_ratio.granular"] == 0.0


def test_a_copy_last_row_shared_by_two_methods_of_a_seed_counts_once():
    from experiments.collect import unique_copy_last

    def row(method, seed, late):
        return {"scenario": "granular_push", "setting": "default", "method": method, "split": "test",
                "seed": seed, "chamfer": late / 2, "late_chamfer": late}

    rows = [row("gt_particles", 0, 0.01), row("copy_last (particle start)", 0, 0.02),
            row("gns", 0, 0.03), row("copy_last (particle start)", 0, 0.02),       # the same start as gt_particles
            row("copy_last (particle start)", 1, 0.02),                            # another seed: kept
            row("copy_last (particle start)", 0, 0.04)]                            # another start of seed 0: kept
    assert [r["late_chamfer"] for r in unique_copy_last(rows)] == [0.01, 0.02, 0.03, 0.02, 0.04]
    groups = {g["method"]: g for g in group_rows(rows)}
    assert groups["copy_last (particle start)"]["n"] == 3 and groups["copy_last (particle start)"]["seeds"] == "0 1 0"


def test_the_table_csv_and_plots_are_written(tmp_path, capsys):
    grid(tmp_path)
    main([str(tmp_path), "--out", str(tmp_path / "out")])
    out = tmp_path / "out"
    table = (out / "table.md").read_text().splitlines()
    assert len(table) == 2 + 4
    row = next(line for line in table if "ablation=none | learned" in line)
    assert "| 3 |" in row and "0.0200 ± 0.0100" in row and "0.80 ± 0.00" in row
    groups = list(csv.DictReader(open(out / "table.csv")))
    assert {g["setting"] for g in groups} == {"ablation=none", "ablation=no_spacing"}
    assert len(list(csv.DictReader(open(out / "jobs.csv")))) == 12
    assert (out / "late_chamfer_granular_push.png").stat().st_size > 1000
    assert (out / "tradeoff_granular_push.png").stat().st_size > 1000
    assert (out / "motion_ratio_granular_push.png").stat().st_size > 1000
    assert "6 jobs" in capsys.readouterr().out


def test_no_motion_ratio_figure_without_a_learned_motion_ratio(tmp_path):
    from experiments.collect import motion_ratio_plot

    copy_only = [{"scenario": "granular_push", "setting": "default", "method": "copy_last (inferred start)",
                  "split": "test", "motion_ratio.granular": 0.0}]
    assert not motion_ratio_plot(copy_only, "granular_push", tmp_path / "m.png")
    assert not (tmp_path / "m.png").exists()


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_several_multirun_folders_are_one_table(tmp_path):
    # The grid's two settings run as two multiruns (Hydra numbers both from 0).
    for i, (seed, late) in enumerate([(0, 0.01), (1, 0.02), (2, 0.03)]):
        fake_job(tmp_path / "a", str(i), ["ablation=none", f"seed={seed}"], late, seed=seed)
        fake_job(tmp_path / "b", str(i), ["ablation=no_spacing", f"seed={seed}"], 0.05, seed=seed)
    main([str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "out")])
    groups = {g["setting"]: g for g in read_csv(tmp_path / "out" / "table.csv") if g["method"] == "learned"}
    assert set(groups) == {"ablation=none", "ablation=no_spacing"} and groups["ablation=none"]["n"] == "3"
    jobs = {r["job"] for r in read_csv(tmp_path / "out" / "jobs.csv")}
    assert jobs == {f"{d}/{i}" for d in "ab" for i in range(3)}
    with pytest.raises(SystemExit):          # two folders and no --out: where would it write?
        main([str(tmp_path / "a"), str(tmp_path / "b")])


def test_a_setting_names_what_the_jobs_set_besides_scene_method_and_seed():
    assert setting_label({"scenario": "a", "seed": "2", "baseline": "gns", "experiment": "paper_table"}) == "default"
    # What only sets speed or places (in no cache key) is not a setting either.
    assert setting_label({"seed": "0", "dynamics.num_threads": "1", "generate.workers": "4",
                          "paths.cache_dir": "/scratch"}) == "default"
    # Nor which stages ran: single runs collected together (stage=evaluate after a
    # stage=dynamics run) are the sweep's jobs (stage=all) of the same keys.
    assert setting_label({"stage": "evaluate", "seed": "2", "dynamics.frame_stride": "2"}) == "dynamics.frame_stride=2"
    assert setting_label({"ablation": "no_spacing", "seed": "1", "dynamics.network.steps": "3"}) == \
        "ablation=no_spacing dynamics.network.steps=3"


def test_plots_name_a_setting_by_what_tells_it_from_the_others():
    settings = ["dynamics.graph.delta_scale=1.0 dynamics.network.steps=1 scale.grid_resolution_factor=0.4",
                "dynamics.graph.delta_scale=1.0 dynamics.network.steps=2 scale.grid_resolution_factor=0.4",
                "dynamics.graph.delta_scale=1.0 dynamics.network.steps=2 scale.grid_resolution_factor=0.6"]
    # delta_scale is the same in all three: dropped; the keys that vary keep their last part.
    assert list(short_settings(settings).values()) == ["steps=1 grid_resolution_factor=0.4",
                                                       "steps=2 grid_resolution_factor=0.4",
                                                       "steps=2 grid_resolution_factor=0.6"]
    assert short_settings(["default", "ablation=no_spacing"]) == {"default": "default",
                                                                  "ablation=no_spacing": "ablation=no_spacing"}
    assert short_settings(["ablation=emd_only"]) == {"ablation=emd_only": ""}        # nothing to tell apart
    # Two keys that end alike keep their full names.
    both = short_settings(["a.steps=1 b.steps=2", "a.steps=3 b.steps=2"])
    assert both == {"a.steps=1 b.steps=2": "a.steps=1", "a.steps=3 b.steps=2": "a.steps=3"}


def test_labels_of_a_one_knob_sweep_leave_out_the_base_values():
    # Five settings around a base (L=2, grid 0.6): each label names only what it changes;
    # the base keeps its pairs, so the figure still says what the others change from.
    base = {"dynamics.network.steps": "2", "scale.grid_resolution_factor": "0.6", "dynamics.graph.delta_scale": "1.0"}
    changes = [{}, {"dynamics.network.steps": "1"}, {"dynamics.network.steps": "3"},
               {"scale.grid_resolution_factor": "0.4"}, {"dynamics.graph.delta_scale": "1.5"}]
    settings = [" ".join(f"{k}={v}" for k, v in {**base, **c}.items()) for c in changes]
    assert list(short_settings(settings).values()) == [
        "steps=2 grid_resolution_factor=0.6 delta_scale=1.0", "steps=1", "steps=3",
        "grid_resolution_factor=0.4", "delta_scale=1.5"]
    # The bar charts name the base "base" (and spell it out in the title); the rest stay.
    named = short_settings(settings, base_name="base")
    assert list(named.values()) == ["base", "steps=1", "steps=3", "grid_resolution_factor=0.4", "delta_scale=1.5"]
    # Below five settings, and where no value holds a majority (a full 3 x 2 grid), the
    # labels keep every pair that varies.
    assert list(short_settings(settings[:4]).values())[1] == "steps=1 grid_resolution_factor=0.6"
    grid = [f"a.steps={n} b.grid={g}" for n in (1, 2, 3) for g in (0.4, 0.6)]
    assert list(short_settings(grid).values()) == [s.replace("a.", "").replace("b.", "") for s in grid]
    # A setting that lacks a key: no base value for it is dropped.
    lacking = settings + ["dynamics.network.steps=3 scale.grid_resolution_factor=0.6"]
    assert short_settings(lacking)[lacking[-1]] == "steps=3"


def test_a_folder_without_finished_jobs_says_so(tmp_path):
    with pytest.raises(SystemExit, match="no finished jobs"):
        main([str(tmp_path)])


def test_the_per_particle_error_is_a_column_only_where_a_method_has_it(tmp_path):
    """Jobs of a baseline with correspondence carry ``particle_error``: averaged over seeds
    like every metric, a column of the table; a table without it has no such column."""
    for seed, err in ((0, 0.02), (1, 0.04)):
        fake_job(tmp_path, str(seed), ["baseline=gt_particles", f"seed={seed}"], 0.01, model="gt_particles", seed=seed)
        path = tmp_path / str(seed) / "eval" / "metrics.json"
        m = json.loads(path.read_text())
        m["source"] = "particles"
        m["methods"]["learned"]["test"]["particle_error"] = {"mean": err, "late": 2 * err, "last": 3 * err}
        path.write_text(json.dumps(m))
    main([str(tmp_path), "--out", str(tmp_path / "out")])
    table = (tmp_path / "out" / "table.md").read_text().splitlines()
    assert "per-particle error" in table[0]
    row = next(line for line in table if "| gt_particles |" in line)
    assert "0.0300 ± 0.0141" in row
    assert next(line for line in table if "copy_last (particle start)" in line).count("| - |") >= 1
    plain = tmp_path / "plain"
    grid(plain)
    main([str(plain), "--out", str(plain / "out")])
    assert "per-particle error" not in (plain / "out" / "table.md").read_text()


def test_an_earlier_jobs_csv_adds_its_seeds_to_a_new_multirun(tmp_path, capsys):
    # Seed 0 was collected before (its job folder is gone); seeds 1 and 2 are a new multirun.
    fake_job(tmp_path / "old", "0", ["ablation=none", "seed=0"], 0.01, seed=0)
    main([str(tmp_path / "old"), "--out", str(tmp_path / "first")])
    for i, (seed, late) in enumerate([(1, 0.02), (2, 0.03)]):
        fake_job(tmp_path / "new", str(i), ["ablation=none", f"seed={seed}"], late, seed=seed)
    main([str(tmp_path / "new"), "--jobs", str(tmp_path / "first" / "jobs.csv"), "--out", str(tmp_path / "all")])
    assert "2 jobs and 2 rows of 1 jobs.csv" in capsys.readouterr().out
    ours = next(g for g in read_csv(tmp_path / "all" / "table.csv") if g["method"] == "learned")
    assert ours["n"] == "3" and ours["seeds"] == "0 1 2"
    assert float(ours["late_chamfer"]) == pytest.approx(0.02) and float(ours["late_chamfer_std"]) == pytest.approx(0.01)
    floor = next(g for g in read_csv(tmp_path / "all" / "table.csv") if g["method"].startswith("copy_last"))
    assert floor["n"] == "3" and float(floor["push_displacement_last_error"]) == pytest.approx(0.18)
    # A jobs.csv alone rebuilds the same table.
    main(["--jobs", str(tmp_path / "all" / "jobs.csv"), "--out", str(tmp_path / "again")])
    assert (tmp_path / "again" / "table.md").read_text() == (tmp_path / "all" / "table.md").read_text()


def test_one_seed_collected_twice_counts_once_and_two_results_under_one_name_fail(tmp_path, capsys):
    fake_job(tmp_path / "a", "0", ["ablation=none", "seed=0"], 0.01, seed=0)
    main([str(tmp_path / "a"), "--out", str(tmp_path / "first")])
    main([str(tmp_path / "a"), "--jobs", str(tmp_path / "first" / "jobs.csv"), "--out", str(tmp_path / "twice")])
    assert "repeats job 0" in capsys.readouterr().out
    assert next(g for g in read_csv(tmp_path / "twice" / "table.csv") if g["method"] == "learned")["n"] == "1"
    fake_job(tmp_path / "b", "0", ["ablation=none", "seed=0"], 0.04, seed=0)      # retrained: other numbers
    with pytest.raises(SystemExit, match="both 'ablation=none' seed 0"):
        main([str(tmp_path / "b"), "--jobs", str(tmp_path / "first" / "jobs.csv"), "--out", str(tmp_path / "clash")])


def test_a_file_that_is_not_a_jobs_csv_is_named(tmp_path):
    bad = tmp_path / "table.csv"
    bad.write_text("scene,setting\nx,y\n")
    with pytest.raises(SystemExit, match="table.csv: not a jobs.csv"):
        main(["--jobs", str(bad), "--out", str(tmp_path / "out")])
    with pytest.raises(SystemExit):                     # --jobs without --out: where would it write?
        main(["--jobs", str(bad)])


def test_the_validation_score_is_a_column_with_the_seeds_that_have_it(tmp_path):
    # Seeds 1 and 2 were evaluated with the validation score, seed 0 before it existed.
    fake_job(tmp_path, "0", ["seed=0"], 0.01, seed=0)
    fake_job(tmp_path, "1", ["seed=1"], 0.02, seed=1, validation=(0.03, 0.06))
    fake_job(tmp_path, "2", ["seed=2"], 0.03, seed=2, validation=(0.05, 0.06))
    main([str(tmp_path), "--out", str(tmp_path / "out")])
    table = (tmp_path / "out" / "table.md").read_text().splitlines()
    assert "| validation late Chamfer | validation motion |" in table[0]
    learned = next(line for line in table if "| learned |" in line)
    assert "| 0.0400 ± 0.0141 (n=2) | 0.90 ± 0.00 (n=2) |" in learned and "| 3 |" in learned
    floor = next(line for line in table if "| copy_last" in line)
    assert "| 0.0600 ± 0.0000 (n=2) | - |" in floor
    # Without any validation score the table has no such columns.
    fake_job(tmp_path / "old", "0", ["seed=0"], 0.01, seed=0)
    main([str(tmp_path / "old"), "--out", str(tmp_path / "old_out")])
    assert "validation" not in (tmp_path / "old_out" / "table.md").read_text()
