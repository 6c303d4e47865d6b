"""`python run.py` end to end at tiny scale: every stage, from the command line, with
real data from the physics engine. Checkpoints, TensorBoard events, the report."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def run_cli(args, cwd, timeout=1200):
    return subprocess.run([sys.executable, str(ROOT / "run.py"), *args], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)


@pytest.mark.slow
def test_stage_all_at_tiny_scale(tmp_path, genesis_cache):
    out = tmp_path / "run"
    r = run_cli(["scale=tiny", f"paths.cache_dir={genesis_cache / 'cache'}", f"hydra.run.dir={out}",
                 "eval.bf16_rollouts=true"], tmp_path)     # the bfloat16 row on every CPU
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "rollout Chamfer" in r.stdout and "report:" in r.stdout
    metrics = json.loads((out / "eval" / "metrics.json").read_text())
    for split in ("test", "extrapolate"):
        for method in ("learned", "learned_bf16", "copy_last"):
            assert metrics["methods"][method][split]["episodes"] >= 1
            assert metrics["methods"][method][split]["chamfer_mean"] > 0
    t = metrics["timings"]
    assert t["dynamics_per_step_s"] > 0 and t["engine_per_frame_s"] > 0 and t["speedup_vs_engine"] > 0
    assert t["dynamics_per_step_bf16_s"] > 0 and "learned bf16" in r.stdout
    v = metrics["validation"]           # the training probe's curve, read back
    assert v["epochs"] >= 1 and v["late_chamfer"] > 0 and v["copy_last_late_chamfer"] > 0
    cases = {r["case"]: r for r in metrics["stability"]}
    assert set(cases) >= {"long_horizon", "dense_cloud", "sparse_cloud", "extrapolate"}
    assert all(r["finite"] for r in cases.values()), cases
    assert (out / "eval" / "report.md").read_text().startswith("# Evaluation: fluid_pour")
    assert (out / "eval" / "metrics.csv").exists() and (out / "eval" / "error_vs_runtime.png").exists()
    assert list((out / "eval").glob("rollout_test_*.gif"))
    events = list((out / "tensorboard").rglob("events.out.tfevents.*"))
    stages = {p.relative_to(out / "tensorboard").parts[0] for p in events}
    assert {"perception", "dynamics", "evaluate"} <= stages, stages
    ckpts = list((genesis_cache / "cache").rglob("*.ckpt"))
    assert any("perception" in str(p) for p in ckpts) and any("dynamics" in str(p) for p in ckpts)
    # A second run reuses every cached stage.
    r2 = run_cli(["scale=tiny", f"paths.cache_dir={genesis_cache / 'cache'}", f"hydra.run.dir={tmp_path / 'again'}",
                  "eval.stiff_cases=[]"], tmp_path)
    assert r2.returncode == 0, r2.stderr[-3000:]
    assert "episodes generated 0," in r2.stdout
    # The cache moved (another disk): the summaries name their checkpoints by the old
    # absolute path, and the evaluation finds them beside the summaries.
    moved = genesis_cache / "moved"
    (genesis_cache / "cache").rename(moved)
    try:
        r3 = run_cli(["stage=evaluate", "scale=tiny", f"paths.cache_dir={moved}",
                      f"hydra.run.dir={tmp_path / 'moved_run'}", "eval.stiff_cases=[]"], tmp_path)
    finally:
        moved.rename(genesis_cache / "cache")
    assert r3.returncode == 0, r3.stdout[-2000:] + r3.stderr[-3000:]
    assert json.loads((tmp_path / "moved_run" / "eval" / "metrics.json").read_text())["dynamics_checkpoint"] \
        .startswith(str(moved))


def test_a_stage_without_its_inputs_says_which_command_makes_them(tmp_path):
    r = run_cli(["stage=dynamics", "scale=tiny", f"paths.cache_dir={tmp_path / 'empty'}", "seed=1",
                 f"hydra.run.dir={tmp_path / 'run'}"], tmp_path, timeout=300)
    assert r.returncode == 3
    # The run's own overrides come with it (the seed picks the model, the cache where it
    # goes); its run folder does not.
    assert (f"python run.py stage=generate scenario=fluid_pour scale=tiny paths.cache_dir={tmp_path / 'empty'} "
            "seed=1\n") in r.stderr


def test_generate_from_the_command_line_prints_where_the_data_is(tmp_path):
    r = run_cli(["stage=generate", "scale=tiny", "scenario=granular_push", "generate.engine=analytic",
                 f"paths.cache_dir={tmp_path / 'c'}", f"hydra.run.dir={tmp_path / 'run'}"], tmp_path, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert f"dataset: {tmp_path / 'c'}" in r.stdout and "episodes generated 10" in r.stdout
