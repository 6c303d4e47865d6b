"""experiments/pile_settling.py: the settled pile's shape on hand-placed clouds."""

from __future__ import annotations

import numpy as np
import pytest

from experiments.pile_settling import COLUMNS, pile_stats, table

SIZE = 0.01   # grain size, metres


def lattice(nx: int, ny: int, nz: int, spacing: float = SIZE) -> np.ndarray:
    """Grains on a cubic lattice resting on the table (the lowest layer at z = spacing / 2)."""
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1).reshape(-1, 3)
    return (g * spacing + [0.0, 0.0, spacing / 2]).astype(np.float64)


def test_a_packed_block_has_its_height_and_width_and_no_clumps():
    block = lattice(10, 10, 5)
    s = pile_stats(block, SIZE)
    assert s["nearest_over_size"] == pytest.approx(1.0)
    assert s["clumped"] == 0.0
    assert s["height_m"] == pytest.approx(0.045, abs=1e-9)          # the top layer's centres, z = 4.5 cm
    assert s["mean_height_m"] == pytest.approx(0.025)
    assert s["footprint_m"] == pytest.approx(0.09)   # each outer column holds 10 % of the grains: 0 to 9 cm


def test_columns_collapsed_onto_each_other_are_all_clumped():
    """Each column of a 10 x 10 x 5 block squashed into 1 mm: the failure seen at the
    table's default friction, when each column of grains became one point."""
    block = lattice(10, 10, 5)
    block[:, 2] = 0.001 * (block[:, 2] / SIZE)
    s = pile_stats(block, SIZE)
    assert s["clumped"] == 1.0
    assert s["nearest_over_size"] == pytest.approx(0.1)
    assert s["height_m"] < 0.005


def test_a_sheet_spread_on_its_base_is_wide_and_low():
    sheet = lattice(30, 30, 1, spacing=SIZE)
    mound = lattice(10, 10, 9)
    sheet_s, mound_s = pile_stats(sheet, SIZE), pile_stats(mound, SIZE)
    assert sheet_s["footprint_m"] > 2.5 * mound_s["footprint_m"]
    assert sheet_s["height_m"] < mound_s["height_m"] / 10


def test_the_table_has_one_row_per_friction_with_every_column():
    rows = [(0.1, pile_stats(lattice(4, 4, 1), SIZE), 6.2), (0.5, pile_stats(lattice(3, 3, 3), SIZE), 7.0)]
    text = table(rows).splitlines()
    assert text[0] == "| " + " | ".join(COLUMNS) + " |"
    assert len(text) == 2 + len(rows)
    assert text[2].startswith("| 0.1 | 0.5 | 0.50 |") and text[2].endswith("| 0% | 6 |")
    assert text[3].startswith("| 0.5 | 2.5 | 1.50 |")
