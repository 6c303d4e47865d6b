"""Each benchmark's ``--quick`` smoke run prints its table (the numbers are not checked:
benchmarks are not tests; this keeps their code paths working)."""

from __future__ import annotations

import pytest

from benchmarks import bench_dynamics, bench_generate, bench_generate_workers, bench_points


@pytest.mark.parametrize("bench, header", [
    (bench_dynamics, "| nodes | edges | avg neighbours | graph (ms) | step (ms) |"),
    (bench_generate, "| scene | scale | particles | substeps |"),
    (bench_points, "| scale | scene | grid | images | field |"),
    (bench_generate_workers, "| workers | episodes | wall s | ratio vs 1 | same episodes as the baseline |"),
], ids=["dynamics", "generate", "points", "generate_workers"])
def test_quick_run_prints_the_table(bench, header, capsys):
    bench.main(["--quick"])
    out = capsys.readouterr().out
    assert header in out
    table = [line for line in out.splitlines() if line.startswith("| ") and "---" not in line]
    assert len(table) >= 2, out        # the header and at least one measured row


@pytest.mark.slow
def test_sim_threads_quick_run_measures_genesis(capsys):
    """Two real Genesis child processes (1 thread, 2 repeats) at tiny scale: the same seeded
    episode twice, so the spread between the repeats is 0 (bit-identical)."""
    from benchmarks import bench_sim_threads

    bench_sim_threads.main(["--quick"])
    rows = [line.split(" | ") for line in capsys.readouterr().out.splitlines() if line.startswith("| granular_push")]
    assert len(rows) == 1 and rows[0][2] == "1" and rows[0][4] == "1.00x" and int(rows[0][1]) > 0
    assert float(rows[0][5]) == 0.0


def test_sim_threads_table_reports_speed_ratio_and_spread(monkeypatch, capsys):
    """The Genesis child processes are replaced by a stand-in (each costs a Genesis start-up):
    two threads twice as fast, and their repeats 1 mm apart; one thread bit-identical."""
    import numpy as np

    from benchmarks import bench_sim_threads

    def fake_child(scenario, scale, setting, frames, threads, out):
        repeat = int(out.stem.rsplit("_", 1)[1])
        cloud = np.zeros((frames, 4, 3), np.float32)
        if threads == 2:
            cloud[:, :, 0] += 1e-3 * repeat
        np.save(out, cloud)
        return {"sim_s": 10.0 / threads, "particles": 4}

    monkeypatch.setattr(bench_sim_threads, "run_child", fake_child)
    bench_sim_threads.main(["--scenes", "granular_push", "--frames", "3"])
    rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| granular_push")]
    assert rows == ["| granular_push | 4 | 1 | 10.0 | 1.00x | 0 | 0 |",
                    "| granular_push | 4 | 2 | 5.0 | 0.50x | 0.001 | 0.001 |"]


def test_generate_workers_quick_run_stores_the_same_episodes(capsys):
    """1 and 2 spawned workers (analytic engine) store the same episodes: the table says so."""
    bench_generate_workers.main(["--quick"])
    rows = [line.split(" | ") for line in capsys.readouterr().out.splitlines() if line.startswith("| ")][1:]
    assert [r[0] for r in rows] == ["| 1", "| 2"] and all(r[1] == "11" and r[4] == "yes |" for r in rows)


def test_rollout_times_are_written_and_plotted_per_setting(tmp_path):
    """``bench_rollouts --out``: one CSV row per job; one figure per scene, the seeds of a
    setting drawn as one point (rows as ``main`` builds them, no model needed)."""
    import csv

    from benchmarks import bench_rollouts

    def row(job, scenario, setting, seed, step_s, late):
        return {"job": job, "scenario": scenario, "setting": setting, "seed": seed, "step_s": step_s, "rollouts": 5,
                "step_s_low": 0.9 * step_s, "step_s_high": 1.2 * step_s, "late_chamfer": late, "copy_last_late_chamfer": 0.035, "motion_ratio": {"granular": 1.1}}

    rows = [row("s/0", "granular_push", "default", 0, 0.010, 0.020), row("s/1", "granular_push", "default", 1, 0.012, 0.030),
            row("s/2", "granular_push", "ablation=delta_large", 0, 0.017, 0.017), row("t/0", "fluid_pour", "default", 0, 0.02, None)]
    written = bench_rollouts.write_outputs(rows, tmp_path / "out", "test")
    assert [p.name for p in written] == ["rollout_times.csv", "error_vs_time_granular_push.png",
                                         "error_vs_time_fluid_pour.png"]
    with open(written[0]) as fh:
        table = list(csv.DictReader(fh))
    assert [r["job"] for r in table] == ["s/0", "s/1", "s/2", "t/0"]
    assert table[1]["seed"] == "1" and float(table[1]["step_s"]) == 0.012 and table[0]["motion_ratio"] == "granular=1.100"
    assert float(table[1]["step_s_low"]) == pytest.approx(0.0108) and float(table[1]["step_s_high"]) == pytest.approx(0.0144)
    assert all(p.stat().st_size > 1000 for p in written[1:])
    groups = bench_rollouts.by_setting(rows)
    assert [len(g) for g in groups.values()] == [2, 1, 1]


def test_error_vs_time_keeps_each_settings_own_copy_last_when_the_starts_differ():
    """One dashed copy-last line only where every setting's copy-last agrees (same start
    clouds); a coarser read-out grid has its own, worse floor, kept per point."""
    from benchmarks import bench_rollouts

    def row(setting, late, floor):
        return {"setting": setting, "step_s": 0.01, "late_chamfer": late, "copy_last_late_chamfer": floor}

    same = {"a=1": [row("a=1", 0.070, 0.0946), row("a=1", 0.072, 0.0946)], "a=2": [row("a=2", 0.075, 0.0950)]}
    points, reference = bench_rollouts.setting_points(same)
    assert reference[0] == "copy-last" and reference[1] == pytest.approx((0.0946 + 0.0950) / 2)
    assert [p["baseline"] for p in points] == [None, None]
    assert points[0]["error"] == pytest.approx(0.071) and (points[0]["low"], points[0]["high"]) == (0.070, 0.072)
    differ = {"grid=0.6": [row("grid=0.6", 0.070, 0.0946)], "grid=0.4": [row("grid=0.4", 0.090, 0.1300)]}
    points, reference = bench_rollouts.setting_points(differ)
    assert reference is None and [p["baseline"] for p in points] == [0.0946, 0.1300]
    assert [p["label"] for p in points] == ["grid=0.6 (n=1)", "grid=0.4 (n=1)"]


def test_rollout_timing_rounds_rotate_the_order_and_pool_the_medians(monkeypatch):
    """``time_jobs``: every job is timed once per round, each round starting one job later;
    a job's time is the median over all its rollouts, its range the rounds' medians."""
    from benchmarks import bench_rollouts

    order = []
    seconds = {"a": iter([1.0, 2.0]), "b": iter([3.0, 3.0])}      # per round: job a 1 s then 2 s, job b 3 s

    def fake_round(prepared, repeats):
        order.append(prepared)
        return [next(seconds[prepared])] * repeats

    monkeypatch.setattr(bench_rollouts, "time_round", fake_round)
    out = bench_rollouts.time_jobs(["a", "b"], repeats=2, rounds=2)
    assert order == ["a", "b", "b", "a"]
    assert out[0] == {"step_s": 1.5, "rollouts": 4, "step_s_low": 1.0, "step_s_high": 2.0}
    assert out[1]["step_s"] == 3.0 and out[1]["rollouts"] == 4
