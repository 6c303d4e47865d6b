"""Every experiment file runs as a Hydra multirun: 2 jobs each, tiny scale, debug=fast,
the basic launcher, the analytic engine; the collector then tables the sweep. The jobs
of one scene share a cache, so each dataset and its clouds are made once."""

from __future__ import annotations

import importlib
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from experiments.collect import main as collect

ROOT = Path(__file__).resolve().parents[2]
FAST = ["scale=tiny", "debug=fast", "generate.engine=analytic", "logger=none", "eval.stiff_cases=[]",
        "eval.videos=false", "eval.splits=[test]"]

# Per experiment file, the overrides that cut its sweep to 2 jobs (command-line values
# replace the file's swept values for the same key).
TWO_JOBS = {
    "paper_table": ["scenario=fluid_pour", "baseline=none,gt_particles", "seed=0"],
    "spacing_ablation": ["ablation=none,no_spacing", "seed=0"],
    "delta_ablation": ["scenario=fluid_pour", "ablation=delta_small,none", "seed=0"],
    "ablations": ["scenario=fluid_pour", "ablation=none,no_momentum", "seed=0"],
    "tradeoff": ["dynamics.graph.delta_scale=1.0", "scale.grid_resolution_factor=0.5", "scenario.fps_ratio=0.05",
                 "dynamics.network.steps=1,2"],
}


def test_every_experiment_file_has_a_two_job_cut():
    assert set(TWO_JOBS) == {p.stem for p in (ROOT / "conf" / "experiment").glob("*.yaml")}


def compose_with_hydra(overrides: list[str]):
    """The config with its ``hydra:`` node (sweep folder, launcher), which
    ``intphys.shared.compose.compose_config`` leaves out."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose(config_name="config", overrides=overrides, return_hydra_config=True)


@pytest.mark.parametrize("experiment", sorted(TWO_JOBS))
def test_an_experiment_file_overrides_the_main_config(experiment):
    """Its sweep folder is multirun/<experiment>/ (the README's collect commands), not the
    main config's multirun/<scene>/, and its own settings win over config.yaml's."""
    cfg = compose_with_hydra([f"experiment={experiment}"])
    assert cfg.hydra.sweep.dir.startswith(f"multirun/{experiment}/"), cfg.hydra.sweep.dir
    if experiment == "tradeoff":
        assert list(cfg.eval.stiff_cases) == []     # the sweep times the rollouts, not the stiff cases


@pytest.fixture(scope="module")
def sweep_cache(tmp_path_factory) -> Path:
    """One data cache for the sweeps of this module (their jobs reuse each other's data)."""
    return tmp_path_factory.mktemp("sweep_cache")


@pytest.mark.slow
@pytest.mark.parametrize("experiment", sorted(TWO_JOBS))
def test_a_two_job_multirun_of_each_experiment_runs_and_collects(experiment, sweep_cache, tmp_path, capsys):
    sweep = tmp_path / "sweep"
    args = [sys.executable, str(ROOT / "run.py"), "-m", f"experiment={experiment}", *FAST, *TWO_JOBS[experiment],
            f"paths.cache_dir={sweep_cache}", f"hydra.sweep.dir={sweep}"]
    r = subprocess.run(args, capture_output=True, text=True, cwd=tmp_path, timeout=900)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "Launching 2 jobs locally" in r.stdout + r.stderr
    for job in ("0", "1"):
        metrics = json.loads((sweep / job / "eval" / "metrics.json").read_text())
        assert metrics["methods"]["learned"]["test"]["episodes"] >= 1
    collect([str(sweep)])
    table = (sweep / "table.md").read_text().splitlines()
    assert len(table) >= 2 + 2, table                  # at least the two jobs' learned rows
    if experiment == "delta_ablation":                 # error against run time: the jobs' models timed again
        from benchmarks import bench_rollouts

        bench_rollouts.main([str(sweep), "--episodes", "1", "--repeats", "1"])
        rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| sweep/")]
        assert len(rows) == 2 and "ablation=delta_small" in rows[0] and "ablation=none" in rows[1]
        assert all(" seed=0 |" in row for row in rows)
        assert rows[0].endswith("| 1.00 |") and float(rows[1].split(" | ")[4]) > 0


# The README's two launchers and the plugin class each must resolve to (installed by setup).
LAUNCHERS = {
    "local": "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher",
    "slurm": "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher",
}


@pytest.mark.parametrize("launcher", sorted(LAUNCHERS))
def test_the_readme_launchers_compose_with_an_experiment_and_their_plugins_import(launcher):
    cfg = compose_with_hydra(["experiment=paper_table", f"hydra/launcher={launcher}"])
    target = cfg.hydra.launcher._target_
    assert target == LAUNCHERS[launcher]
    module, name = target.rsplit(".", 1)
    assert hasattr(importlib.import_module(module), name), target
    if launcher == "slurm":
        assert cfg.hydra.launcher.gpus_per_node == 1 and cfg.hydra.launcher.timeout_min > 0
    else:
        assert cfg.hydra.launcher.n_jobs == 2


@pytest.mark.slow
def test_a_two_job_multirun_through_the_joblib_launcher_runs_in_parallel_and_generates_once(tmp_path):
    """Two seeds of one dataset side by side (hydra/launcher=local): both jobs finish, and
    the dataset's lock lets one of them generate while the other reuses its episodes."""
    args = [sys.executable, str(ROOT / "run.py"), "-m", "hydra/launcher=local", "stage=generate", "scale=tiny",
            "generate.engine=analytic", "logger=none", "debug=fast", "seed=0,1",
            f"paths.cache_dir={tmp_path / 'cache'}", f"hydra.sweep.dir={tmp_path / 'sweep'}"]
    r = subprocess.run(args, capture_output=True, text=True, cwd=tmp_path, timeout=600)
    out = r.stdout + r.stderr
    assert r.returncode == 0, out[-3000:]
    assert "Joblib.Parallel(n_jobs=2" in out and "is launching 2 jobs" in out
    assert {p.name for p in (tmp_path / "sweep").iterdir() if p.is_dir()} >= {"0", "1"}
    # The generate stage's summary line, once per dataset and job
    counts = [(int(g), int(r)) for g, r in re.findall(r"episodes generated (\d+), reused (\d+)", out)]
    assert len(counts) == 4, out[-3000:]        # 2 jobs x (train/val/test dataset, extrapolate dataset)
    generated, reused = (sum(c) for c in zip(*counts))
    assert generated == reused > 0              # every episode made once, by one job, and reused by the other
