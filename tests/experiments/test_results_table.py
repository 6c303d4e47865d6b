"""experiments/results_table.py: rows named after each run's model, copy-last once per start."""

from __future__ import annotations

import json

from experiments.results_table import main, rows


def _metrics(model: str, source: str, chamfer: float) -> dict:
    split = {"episodes": 2, "chamfer_mean": chamfer, "late_chamfer_mean": chamfer * 2,
             "motion_ratio": {"fluid": 0.8}, "quantities": {"poured_fraction": {"last_abs_error": 0.1}}}
    copy = {**split, "chamfer_mean": 0.05, "motion_ratio": {"fluid": 0.0}}
    return {"scenario": "fluid_pour", "model": model, "source": source,
            "methods": {"learned": {"test": split}, "copy_last": {"test": copy}}}


def test_rows_name_the_model_and_the_copy_last_start():
    names = [r["method"] for r in rows(_metrics("gt_particles", "particles", 0.01))]
    assert names == ["gt_particles", "copy_last (particle start)"]
    names = [r["method"] for r in rows(_metrics("learned", "inferred", 0.03))]
    assert names == ["learned", "copy_last (inferred start)"]


def test_table_of_two_runs(tmp_path, capsys):
    for name, m in (("a", _metrics("learned", "inferred", 0.03)), ("b", _metrics("gt_particles", "particles", 0.01))):
        (tmp_path / name / "eval").mkdir(parents=True)
        (tmp_path / name / "eval" / "metrics.json").write_text(json.dumps(m))
    main([str(tmp_path / "a"), str(tmp_path / "b")])
    out = capsys.readouterr().out
    assert "| fluid_pour | learned | test | 0.0300 | 0.0600 | fluid 0.80 | poured_fraction 0.100 |" in out
    assert "| fluid_pour | gt_particles | test | 0.0100 |" in out
    assert out.count("copy_last (") == 2


def test_training_curves_plot_every_run(tmp_path):
    from experiments.training_curves import main as curves_main
    from experiments.training_curves import read_curve

    for name, ratios in (("a", [0.1, 0.6, 0.9]), ("b", [0.0, -0.1, 0.05])):
        (tmp_path / name).mkdir()
        rows = ["epoch,step,train_time_s,motion_ratio,late_chamfer"]
        rows += [f"{i},{10 * i},{30.0 * (i + 1)},{r},{0.2 - 0.05 * i}" for i, r in enumerate(ratios)]
        (tmp_path / name / "curve.csv").write_text("\n".join(rows) + "\n")
    assert read_curve(tmp_path / "a" / "curve.csv")["motion_ratio"] == [0.1, 0.6, 0.9]
    out = tmp_path / "c.png"
    curves_main([f"oracle={tmp_path / 'a'}", f"inferred={tmp_path / 'b'}", "--out", str(out)])
    assert out.stat().st_size > 1000


def test_rollout_strip_picks_first_and_last_frames(tmp_path):
    import imageio.v3 as iio
    import numpy as np

    from experiments.rollout_strip import main as strip_main
    from experiments.rollout_strip import strip

    frames = np.stack([np.full((10, 20, 3), 10 * t, np.uint8) for t in range(7)])
    out = strip(frames, 3, 0.5)
    assert out.shape == (15, 10, 3)
    assert out[0, 0, 0] == 0 and out[5, 0, 0] == 30 and out[-1, 0, 0] == 60
    gif, png = tmp_path / "r.gif", tmp_path / "r.png"
    iio.imwrite(gif, frames, duration=100, loop=0)
    strip_main([str(gif), str(png), "--frames", "2", "--scale", "1.0"])
    assert iio.imread(png).shape[:2] == (20, 20)
