"""Figures of the evaluation: the error-against-run-time scatter's labels stay readable."""

import numpy as np

from intphys.evaluate import plots


def _points(n: int) -> list[dict]:
    return [{"label": f"dynamics.network.steps={i}", "time_s": 0.01 * (i + 1), "error": 0.05 + 0.001 * i}
            for i in range(n)]


def test_few_points_carry_their_labels_on_a_narrow_figure(tmp_path):
    img = plots.error_vs_runtime(_points(plots.KEYED_ABOVE), "t", tmp_path / "few.png")
    assert img.shape == (400, 600, 3) and img.dtype == np.uint8 and (tmp_path / "few.png").exists()


def test_many_points_are_numbered_with_a_key_beside_the_axes(tmp_path):
    """Past ``KEYED_ABOVE`` points the figure widens for the key; its right-hand part
    holds the key's text (dark pixels), which the narrow figure has no room for."""
    img = plots.error_vs_runtime(_points(plots.KEYED_ABOVE + 4), "t", tmp_path / "many.png",
                                 reference=("copy-last", 0.07))
    assert img.shape == (400, 1200, 3)
    key_strip = img[:, 640:, :]
    assert (key_strip.min(axis=2) < 100).sum() > 500     # the key's ten lines of text
