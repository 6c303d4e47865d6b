"""Saved rollouts: written once, read back with plain h5py and with ``read_rollouts``."""

import h5py
import numpy as np
import pytest

from intphys.evaluate.rollout_files import read_rollouts, write_rollouts


def test_rollouts_round_trip_through_plain_h5py(tmp_path):
    rng = np.random.default_rng(0)
    learned = (rng.random((5, 7, 3)).astype(np.float32), np.array([1, 1, 2, 2, 2, 1, 1], np.uint8))
    copy = (np.repeat(learned[0][:1], 5, axis=0), learned[1])
    path = write_rollouts(tmp_path / "rollouts" / "test" / "env1_0001.h5", "env1_0001", "test",
                          {"learned": learned, "copy_last": copy})
    assert path.exists() and not list(path.parent.glob("*.tmp"))
    with h5py.File(path, "r") as f:
        assert set(f) == {"learned", "copy_last"}
        g = f["learned"]
        assert g["points"].dtype == np.float32 and g["points"].shape == (5, 7, 3)
        np.testing.assert_array_equal(g["points"][()], learned[0])
        np.testing.assert_array_equal(g["class_id"][()], learned[1])
        assert dict(g.attrs) == {"method": "learned", "episode": "env1_0001", "split": "test", "start_frame": 0}
    back = read_rollouts(path)
    np.testing.assert_array_equal(back["copy_last"].points, copy[0])
    assert (back["copy_last"].method, back["copy_last"].split, back["copy_last"].start_frame) == ("copy_last", "test", 0)


def test_bad_rollout_shapes_are_refused(tmp_path):
    with pytest.raises(ValueError, match=r"\(H, N, 3\)"):
        write_rollouts(tmp_path / "x.h5", "e", "test", {"learned": (np.zeros((5, 3)), np.zeros(5))})
    with pytest.raises(ValueError, match="class_id"):
        write_rollouts(tmp_path / "x.h5", "e", "test", {"learned": (np.zeros((2, 5, 3)), np.zeros(4))})
