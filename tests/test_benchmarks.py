"""Each benchmark's ``--quick`` smoke run prints its table (the numbers are not checked:
benchmarks are not tests; this keeps their code paths working)."""

from __future__ import annotations

import pytest

from benchmarks import bench_dynamics, bench_generate, bench_points


@pytest.mark.parametrize("bench, header", [
    (bench_dynamics, "| nodes | edges | avg neighbours | graph (ms) | step (ms) |"),
    (bench_generate, "| scene | scale | particles | substeps |"),
    (bench_points, "| scale | scene | grid | images | field |"),
], ids=["dynamics", "generate", "points"])
def test_quick_run_prints_the_table(bench, header, capsys):
    bench.main(["--quick"])
    out = capsys.readouterr().out
    assert header in out
    table = [line for line in out.splitlines() if line.startswith("| ") and "---" not in line]
    assert len(table) >= 2, out        # the header and at least one measured row
